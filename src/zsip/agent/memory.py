"""Memory M_t = {S_0 ... S_{t-1}}, S_t = {s_t, o_t, õ_t, x_t}: what each step saw, thought, did and what came of it.

Rendered into the paper's memory template (``prompts/memory.txt``) with the
earlier images, each captioned: the wrist image before the step (o_t), the
annotated image its action was chosen on (õ_t), the fixed camera's image
when an object was lifted, and the robot's configuration (x_t) in the text.
Images dominate a paid VLM's cost, so :class:`MemoryConfig` can send every
earlier step's images (the paper), only the last ``k`` steps', leave out the
annotated ones, or send small thumbnails.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from importlib import resources

import numpy as np
from PIL import Image


def prompt(name: str) -> str:
    """A prompt template of ``agent/prompts/`` by file name without ``.txt`` (``{views}`` filled in)."""
    folder = resources.files("zsip.agent").joinpath("prompts")
    text = folder.joinpath(f"{name}.txt").read_text()
    return text.replace("{views}", folder.joinpath("views.txt").read_text()) if "{views}" in text else text


@dataclass
class StepState:
    """S_t: the scene summary and thought, the images, the action and its outcome, the robot's configuration."""

    t: int
    summary: str
    thought: str
    target: str | None
    action: str | None  # push / grasp / lift / observe, or None when the step answered
    action_detail: str = ""  # "push P3 -> D3", "grasp P2, place [3.5; 1.0]", ...
    analysis: str = ""
    outcome: str = ""
    executed: bool = False
    image: np.ndarray | None = None  # o_t, cam1
    annotated: np.ndarray | None = None  # õ_t
    cam2: np.ndarray | None = None
    joints: tuple[float, ...] = ()


@dataclass
class MemoryConfig:
    """Which earlier images go to the VLM: every step's (``last_k`` None, the paper) or the last ``last_k`` steps'."""

    last_k: int | None = None
    annotated: bool = True  # also resend the annotated image each action was chosen on (the paper's õ_t)
    thumbnail_px: int | None = None  # longest side of a thumbnail; None sends full images


@dataclass
class Memory:
    config: MemoryConfig = field(default_factory=MemoryConfig)
    steps: list[StepState] = field(default_factory=list)

    def append(self, state: StepState) -> None:
        self.steps.append(state)

    def __len__(self) -> int:
        return len(self.steps)

    def text(self, time_step: int) -> str:
        """The memory block for ``time_step`` (empty at t = 0, as in the paper)."""
        if not self.steps:
            return ""
        step_tpl = prompt("memory_step")
        history = "".join(
            step_tpl.format(previous_step=s.t, action=s.action_detail or s.action or "none",
                            analysis=s.analysis or "-", thought=s.thought or "-", target=s.target or "none",
                            outcome=s.outcome or "-", robot=_robot_state(s))
            for s in self.steps
        )
        n = len(self.pictures())
        note = (f"the images of the previous time steps ({n}, oldest first, each captioned)" if n else
                "no images of the previous time steps")
        if self.config.last_k is not None and len(self.shown()) < len(self.steps):
            note += f"; only the last {len(self.shown())} steps' images are resent"
        return prompt("memory").format(time_step=time_step, history=history, images_note=note + ".")

    def shown(self) -> list[StepState]:
        """The steps whose images are resent, oldest first, per the config."""
        k = self.config.last_k
        return self.steps if k is None else (self.steps[-k:] if k > 0 else [])

    def pictures(self) -> list[tuple[str, np.ndarray]]:
        """(caption, image) of every earlier image to resend, oldest first."""
        out = []
        for s in self.shown():
            what = f"the {s.action}" if s.action else "the answer"
            if s.image is not None:
                out.append((f"Step {s.t}, wrist image before {what}:", s.image))
            if self.config.annotated and s.annotated is not None:
                out.append((f"Step {s.t}, the annotated image {what} was chosen on:", s.annotated))
            if s.cam2 is not None:
                out.append((f"Step {s.t}, the fixed camera's image of the lifted object's underside:", s.cam2))
        if self.config.thumbnail_px:
            out = [(c, _thumb(i, self.config.thumbnail_px)) for c, i in out]
        return out

    def images(self) -> list[np.ndarray]:
        return [img for _, img in self.pictures()]

    def failures(self) -> list[str]:
        return [s.outcome for s in self.steps if s.action and not s.executed]


def _thumb(img: np.ndarray, side: int) -> np.ndarray:
    pil = Image.fromarray(img)
    pil.thumbnail((side, side))
    return np.asarray(pil)


def _robot_state(s: StepState) -> str:
    return "joints [" + ", ".join(f"{q:.2f}" for q in s.joints) + "] rad" if s.joints else "-"

"""The policy a_t = pi(M_t, x_t, z_t, õ_t): one handler per action, each drawing its question and mapping the answer.

A :class:`Policy` is a table of :class:`ActionHandler` by action kind; a
method (ZS-IP, MOKA-style, PIVOT-style) is a different table over the same
:class:`PlanStep`. A handler has one job: build the typed question of its
action from the step (the target's mask, the Enhanced Observation, the
prompt), put it to the model through :func:`~zsip.agent.questions.ask` and
return the :class:`PlannedAction`. ZS-IP's handlers:

* push — push lines on the target; each line means a 3-D push at the
  target's push height (:func:`zsip.perception.to3d.push_to_3d`).
* grasp — keypoints on the target (each a grasp point and yaw,
  :func:`zsip.perception.to3d.grasp_to_3d`) and the 5x5 grid for the place.
* lift — keypoints; the same grasp, then the robot shows the underside to cam2.
* observe — the 3-D cube; a choice maps to a camera pose through the grid.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from zsip.agent.memory import Memory, prompt
from zsip.agent.questions import Decision, GraspQuestion, LiftQuestion, ObserveQuestion, Picture, PushQuestion, ask
from zsip.agent.questions.base import Asked, Question
from zsip.agent.questions.zsip import keypoint_options, push_options, user_content
from zsip.errors import ZsipError
from zsip.perception.enhanced import annotate
from zsip.perception.segment import Segmenter
from zsip.perception.to3d import grasp_to_3d, push_to_3d
from zsip.sim.world import FIRST_OBJECT_LABEL
from zsip.types import Action, Frame, Observation


class PolicyError(ZsipError):
    """The action could not be prepared (target not visible, marker out of view, ...); told to the VLM."""


@dataclass
class PolicyConfig:
    both_directions: bool = False  # offer each push line both ways
    push_m: float = 0.10
    clearance_m: float = 0.03
    max_reasks: int = 2
    inward_m: float = 0.015
    seed: int = 0  # seeds a method's own sampling (PIVOT's candidates): the episode's seed


@dataclass
class PlannedAction:
    """What a handler decided: the robot action, memory's words for it, the images drawn and the exchange."""

    kind: str
    action: Action
    detail: str  # what memory says of it: "push P3 -> D3"
    choice: Any
    eo: dict[str, np.ndarray] = field(default_factory=dict)  # annotated images sent
    prompt: str = ""
    replies: list[str] = field(default_factory=list)
    reasks: int = 0
    target_label: str | None = None
    questions: list[Question] = field(default_factory=list)  # every question asked for it, in order

    @classmethod
    def answered(cls, kind: str, question: Question, asked: Asked[Decision], eo: dict[str, np.ndarray],
                 target: str | None = None) -> PlannedAction:
        d = asked.answer
        return cls(kind, d.action, d.detail, d.choice, eo, question.system, asked.replies, asked.reasks, target,
                   [question])


def find_target(segmenter: Segmenter, frame: Frame, descriptor: str | None) -> tuple[np.ndarray, str]:
    """The mask and label of the object the analyser named, or a :class:`PolicyError` saying why not."""
    if not descriptor:
        raise PolicyError("no target object was named")
    try:
        best = segmenter.segment(frame, descriptor)[0]
    except ZsipError as exc:
        raise PolicyError(f"the target {descriptor!r} could not be found: {exc}") from exc
    if not best.mask.any():
        raise PolicyError(f"the target {descriptor!r} is not visible")
    return best.mask, best.label


@dataclass
class PlanStep:
    """Everything a handler works from at step ``t``: the model, the segmenter, the analysis, the observation."""

    vlm: Any
    segmenter: Segmenter
    config: PolicyConfig
    analysis: Any  # the analyser's reply
    obs: Observation
    memory: Memory | None
    query: str
    t: int
    rng: np.random.Generator = field(default_factory=np.random.default_rng)  # the policy's, seeded per episode

    @property
    def frame(self) -> Frame:
        return self.obs.cam1

    def target(self) -> tuple[np.ndarray, str]:
        return find_target(self.segmenter, self.frame, self.analysis.target_object)

    def header(self) -> str:
        """The text before the images: the query, the time step, the analyser's reasoning, the memory."""
        a = self.analysis
        text = [f"Task / question: {self.query}", f"Current time step: {self.t}",
                f"Target Object: {a.target_object or '-'}",
                f"Perception Analyser's thought: {a.thought or '-'}",
                f"Analysis of action: {a.analysis_of_action or '-'}"]
        mem = self.memory.text(self.t) if self.memory is not None else ""
        return "\n".join([*text, mem] if mem else text)

    def content(self, *pictures: Picture) -> tuple:
        """The header, the earlier images (oldest first), then ``pictures`` and the held object's cam2 image."""
        earlier = self.memory.images() if self.memory is not None else []
        cam2 = self.obs.cam2
        return user_content(self.header(),
                            *(Picture(f"Wrist image of an earlier time step ({k + 1} of {len(earlier)}):", im)
                              for k, im in enumerate(earlier)),
                            *pictures,
                            Picture("Image of the grasped object's bottom surface (cam2):",
                                    None if cam2 is None else cam2.rgb))

    def ask(self, question: Question) -> Asked:
        return ask(self.vlm, question, self.config.max_reasks)


class ActionHandler(ABC):
    """One action of a method: build its question, ask it, return the planned action."""

    kind: ClassVar[str]

    @abstractmethod
    def plan(self, step: PlanStep) -> PlannedAction:
        """The planned action for ``step`` (a :class:`PolicyError` when it cannot be prepared)."""


class QuestionHandler(ActionHandler):
    """An action decided by one question: :meth:`question` draws it, the answer's decision is the action."""

    @abstractmethod
    def question(self, step: PlanStep) -> tuple[Question, dict[str, np.ndarray], str | None]:
        """The question, the annotated images to record (by name) and the target's label."""

    def plan(self, step: PlanStep) -> PlannedAction:
        q, images, label = self.question(step)
        return PlannedAction.answered(self.kind, q, step.ask(q), images, label)


class Policy:
    """A method's handlers by action kind, over a VLM and a segmenter."""

    handlers: ClassVar[tuple[type[ActionHandler], ...]] = ()
    name: ClassVar[str] = "ZS-IP"

    def __init__(self, vlm, segmenter: Segmenter, config: PolicyConfig | None = None):
        self.vlm, self.segmenter = vlm, segmenter
        self.config = config or PolicyConfig()
        self._handlers = {h.kind: h() for h in (self.handlers or ZSIP_HANDLERS)}
        self.rng = np.random.default_rng(self.config.seed)

    def plan(self, kind: str, analysis, obs: Observation, memory: Memory | None, query: str, t: int) -> PlannedAction:
        handler = self._handlers.get(kind)
        if handler is None:
            raise PolicyError(f"{self.name} offers no {kind!r} action (it offers {', '.join(self._handlers)})")
        return handler.plan(PlanStep(self.vlm, self.segmenter, self.config, analysis, obs, memory, query, t, self.rng))


# ------------------------------------------------------------------ ZS-IP's handlers
class PushHandler(QuestionHandler):
    kind = "push"

    def question(self, step: PlanStep):
        frame, cfg = step.frame, step.config
        mask, label = step.target()
        others = (frame.seg >= FIRST_OBJECT_LABEL) & ~mask if frame.seg is not None else None
        eo = annotate(frame.rgb, "push", mask=mask, camera=frame.camera, depth=frame.depth,
                      both_directions=cfg.both_directions, push_m=cfg.push_m, clearance_m=cfg.clearance_m,
                      obstacles=others)
        pushes = [push_to_3d(ln.start, ln.end, frame, mask, label) for ln in eo.pushlines]
        content = step.content(Picture("RGB image:", frame.rgb), Picture("Push lines image:", eo.image))
        lines = push_options(eo.pushlines, pushes, picture_index(content, eo.image))
        system = prompt("push").replace("{options}", ", ".join(o.id for o in lines))
        return PushQuestion(system, content, frame, label, lines), {"push": eo.image}, label


class LiftHandler(QuestionHandler):
    kind = "lift"

    def keypoints(self, step: PlanStep):
        frame = step.frame
        mask, label = step.target()
        eo = annotate(frame.rgb, "grasp", mask=mask)
        grasps = [grasp_to_3d(kp.xy, kp.kind, frame, mask, step.config.inward_m) for kp in eo.keypoints]
        return eo, label, grasps

    def question(self, step: PlanStep):
        frame = step.frame
        eo, label, grasps = self.keypoints(step)
        content = step.content(Picture("RGB image:", frame.rgb), Picture("Keypoints image:", eo.image))
        opts = keypoint_options(eo.keypoints, grasps, picture_index(content, eo.image))
        system = prompt("lift").replace("{options}", ", ".join(o.id for o in opts))
        return LiftQuestion(system, content, frame, label, opts), {"keypoints": eo.image}, label


class GraspHandler(LiftHandler):
    kind = "grasp"

    def question(self, step: PlanStep):
        frame = step.frame
        eo, label, grasps = self.keypoints(step)
        try:
            grid_eo = annotate(frame.rgb, "grid", mask=eo.mask, camera=frame.camera)
        except ValueError as exc:
            raise PolicyError(f"cannot draw the place grid: {exc}") from exc
        content = step.content(Picture("RGB image:", frame.rgb), Picture("Keypoints image:", eo.image),
                               Picture("2D grid image:", grid_eo.image))
        opts = keypoint_options(eo.keypoints, grasps, picture_index(content, eo.image))
        system = prompt("grasp").replace("{options}", ", ".join(o.id for o in opts))
        q = GraspQuestion(system, content, frame, label, opts, grid=grid_eo.grid)
        return q, {"keypoints": eo.image, "grid": grid_eo.image}, label


class ObserveHandler(QuestionHandler):
    kind = "observe"

    def question(self, step: PlanStep):
        frame = step.frame
        try:
            eo = annotate(frame.rgb, "cube", camera=frame.camera)
        except ValueError as exc:
            raise PolicyError(f"cannot draw the observe cube: {exc}") from exc
        content = step.content(Picture("RGB image:", frame.rgb), Picture("3D cube image:", eo.image))
        return ObserveQuestion(prompt("observe"), content, frame, eo.cube), {"cube": eo.image}, None


ZSIP_HANDLERS: tuple[type[ActionHandler], ...] = (PushHandler, GraspHandler, LiftHandler, ObserveHandler)


def picture_index(content: tuple, image: np.ndarray) -> int:
    """The index, among the content's pictures, of the picture showing ``image``."""
    pictures = [p for p in content if isinstance(p, Picture)]
    return next(i for i, p in enumerate(pictures) if p.rgb is image)

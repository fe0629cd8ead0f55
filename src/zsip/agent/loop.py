"""The ZS-IP loop: observe -> analyse -> (Enhanced Observation -> policy -> execute) until stop or max_steps.

:class:`Agent` drives any :class:`~zsip.robot.base.Robot` with any VLM and
segmenter — the same code for the simulator and a real arm. After a push,
grasp or lift the robot returns home before the next observation (the
paper's images are taken from home); after a camera move it stays, and the
next image is the new view. A failed action (unreachable, nothing grasped,
a target that could not be found) is recorded in memory as its outcome and
the loop goes on; a VLM whose replies never parse ends the episode with
status ``vlm_error``.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from zsip.agent.analyser import analyse, analyser_system_prompt
from zsip.agent.memory import Memory, MemoryConfig, StepState
from zsip.agent.outcome import describe_outcome, target_box
from zsip.agent.parsing import ACTIONS
from zsip.agent.policy import PlannedAction, Policy, PolicyConfig, PolicyError
from zsip.perception.zoom import union, zoom
from zsip.robot.base import MotionResult, Robot
from zsip.types import EpisodeOutcome, Frame, Observation, StepRecord
from zsip.vlm.errors import VLMError

log = logging.getLogger(__name__)


@dataclass
class AgentConfig:
    max_steps: int = 5
    actions: tuple[str, ...] = ACTIONS  # a method may restrict them (zsip-push, zsip-observe, ...)
    memory: MemoryConfig = field(default_factory=MemoryConfig)
    policy: PolicyConfig = field(default_factory=PolicyConfig)
    max_reasks: int = 2
    use_memory: bool = True
    zoom_analyser: bool = True  # after an action, the analyser also sees a zoomed view of the region it uncovered  # False: every step is asked afresh (MOKA-style methods keep no memory)
    #: builds the policy: ``make_policy(vlm, segmenter, config)``; the ZS-IP policy by default
    make_policy: Callable | None = None
    #: in-context examples put before the query in the analyser's prompt: text and images (numpy RGB)
    examples: list = field(default_factory=list)


@dataclass
class AgentResult(EpisodeOutcome):
    """The loop's outcome (status ``resolved``, ``max_steps`` or ``vlm_error``) with its memory."""

    memory: Memory | None = None


def _action_dict(planned: PlannedAction) -> dict:
    """The step record of a planned action: kind, memory's words, the target, the reply's choice, the 3-D action."""
    return {**planned.action.to_dict(), "kind": planned.kind, "detail": planned.detail,
            "target": planned.target_label, "choice": planned.choice}


class Agent:
    """One ZS-IP episode at a time over a robot, a VLM and a segmenter.

    ``save_image(name, rgb) -> str`` stores an image and returns its file name
    (the episode writer); ``on_step(record)`` is told of each finished step.
    """

    def __init__(self, robot: Robot, vlm, segmenter, config: AgentConfig | None = None,
                 save_image: Callable[[str, np.ndarray], str] | None = None,
                 on_step: Callable[[StepRecord], None] | None = None):
        self.robot, self.vlm, self.segmenter = robot, vlm, segmenter
        self.config = config or AgentConfig()
        make = self.config.make_policy or Policy
        self.policy = make(vlm, segmenter, self.config.policy)
        self.save_image = save_image or (lambda name, rgb: "")
        self.on_step = on_step or (lambda rec: None)

    def _vlm_error(self, rec: StepRecord, role: str, exc: VLMError, records, memory, last_end) -> AgentResult:
        """A reply that never parsed ends the episode, recorded with what the VLM said."""
        rec.outcome = f"the {role}'s reply could not be used: {exc}"
        rec.replies[role] = list(getattr(exc, "replies", None) or [])
        self._finish(rec, records)
        return AgentResult("vlm_error", None, records, last_end, str(exc), memory=memory)

    def run(self, query: str) -> AgentResult:
        cfg = self.config
        memory = Memory(cfg.memory)
        records: list[StepRecord] = []
        cam2: Frame | None = None
        last_end = None
        seen: Observation | None = None  # the view after the last action, taken for its outcome
        uncovered = None  # (what, box) of the region the last action uncovered, for the analyser's zoom
        detail = cfg.policy.zoom or cfg.zoom_analyser
        for t in range(cfg.max_steps):
            obs = seen or self.robot.observe(detail=detail)
            obs = Observation(obs.cam1, cam2, obs.joints, obs.detail)
            seen = None
            rec = StepRecord(t=t)
            rec.images["cam1"] = self.save_image(f"t{t}_cam1", obs.cam1.rgb)
            if cam2 is not None:
                rec.images["cam2"] = self.save_image(f"t{t}_cam2", cam2.rgb)
            rec.prompts["analyser"] = analyser_system_prompt(cfg.actions)
            try:
                zoomed = self._zoom(obs, uncovered) if cfg.zoom_analyser else None
                if zoomed is not None:
                    rec.images["zoom"] = self.save_image(f"t{t}_zoom", zoomed[1].rgb)
                asked = analyse(self.vlm, query, obs, memory, t, cfg.actions, cfg.max_reasks, examples=cfg.examples,
                                zoom=zoomed)
            except VLMError as exc:
                return self._vlm_error(rec, "analyser", exc, records, memory, last_end)
            z = asked.answer
            rec.images_sent += asked.images_sent
            rec.analysis = z.model_dump()
            rec.replies["analyser"] = asked.replies
            if z.output == "stop":
                rec.outcome = f"answered: {z.answer}"
                memory.append(StepState(t, z.thought, z.thought, z.target_object, None, image=obs.cam1.rgb))
                self._finish(rec, records)
                return AgentResult("resolved", z.answer, records, last_end, memory=memory)
            state = StepState(t, z.thought, z.thought, z.target_object, z.action, analysis=z.analysis_of_action,
                              image=obs.cam1.rgb, joints=obs.joints)
            try:
                planned = self.policy.plan(z.action, z, obs, memory if cfg.use_memory else None, query, t)
            except PolicyError as exc:
                state.outcome = rec.outcome = f"{z.action} on {z.target_object!r} could not be prepared: {exc}"
                cam2 = None
                self._finish(rec, records, memory if cfg.use_memory else None, state)
                continue
            except VLMError as exc:
                return self._vlm_error(rec, "policy", exc, records, memory, last_end)
            result = self._execute(t, planned, rec, state)
            seen = self.robot.observe(detail=detail)
            uncovered = self._uncovered(planned, result, obs, seen, z.target_object)
            rec.outcome = state.outcome = describe_outcome(
                planned.kind, planned.detail, result, self.segmenter, obs.cam1, seen.cam1,
                z.target_object, z.objects) + state.outcome
            last_end = result.end_point if result.end_point is not None else last_end
            cam2 = result.cam2
            self._finish(rec, records, memory if cfg.use_memory else None, state)
        return AgentResult("max_steps", None, records, last_end, memory=memory)

    def _execute(self, t: int, planned: PlannedAction, rec: StepRecord, state: StepState) -> MotionResult:
        """Run the planned action on the robot; record it; back home after anything but a camera move."""
        rec.prompts["policy"] = planned.prompt
        rec.replies["policy"] = planned.replies
        rec.images_sent += planned.images_sent
        rec.action = _action_dict(planned)
        for name, img in planned.eo.items():
            rec.images[f"eo_{name}"] = self.save_image(f"t{t}_eo_{name}", img)
        state.action_detail, state.annotated = planned.detail, next(iter(planned.eo.values()), None)
        result = planned.action.run(self.robot)
        rec.executed = state.executed = result.ok
        state.outcome = ""  # what follows the outcome's description (a failed return home)
        if result.cam2 is not None:
            state.cam2 = result.cam2.rgb
            rec.images["cam2_held"] = self.save_image(f"t{t}_cam2_held", result.cam2.rgb)
        if planned.kind != "observe":
            home = self.robot.home()
            if not home.ok:
                state.outcome += f"; returning home failed: {home.reason}"
        return result

    def _uncovered(self, planned: PlannedAction, result: MotionResult, before: Observation, after: Observation,
                   target: str | None):
        """(words, box) of where the target was and is, after a push, grasp or lift that ran; where the camera was
        aimed (the image centre) after a camera move; else None."""
        if not result.ok:
            return None
        if planned.kind == "observe":
            h, w = after.cam1.rgb.shape[:2]
            return "where the camera was aimed", (w / 3, h / 3, 2 * w / 3, 2 * h / 3)
        if not target:
            return None
        box = union(target_box(self.segmenter, before.cam1, target), target_box(self.segmenter, after.cam1, target))
        return None if box is None else (f"where the {target} was", box)

    @staticmethod
    def _zoom(obs: Observation, uncovered):
        if uncovered is None or obs.detail is None:
            return None
        return uncovered[0], zoom(obs.detail, obs.cam1, uncovered[1])

    def _finish(self, rec: StepRecord, records: list[StepRecord], memory: Memory | None = None,
                state: StepState | None = None) -> None:
        if memory is not None and state is not None:
            memory.append(state)
        records.append(rec)
        self.on_step(rec)

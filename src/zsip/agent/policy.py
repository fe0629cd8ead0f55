"""The policy a_t = pi(M_t, x_t, z_t, õ_t): one handler per action, each drawing its question and mapping the answer.

A :class:`Policy` is a table of :class:`ActionHandler` by action kind; a
method (ZS-IP, MOKA-style, PIVOT-style) is a different table over the same
:class:`PlanStep`. A handler has one job: build the typed question of its
action from the step (the target's mask, the Enhanced Observation, the
prompt), put it to the model through :func:`~zsip.agent.questions.ask` and
return the :class:`PlannedAction`. ZS-IP's handlers:

* push — push lines on the target; each line means a 3-D push at the
  target's push height (:func:`zsip.perception.to3d.push_to_3d`), and runs
  towards the side with fewer other objects (:meth:`PlanStep.obstacles`:
  depth above the table and the segmenter's masks of the objects the analyser
  listed, never the simulator's segmentation).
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
from zsip.perception.keypoints import grasp_keypoints
from zsip.perception.obstacles import listed_masks, obstacle_mask
from zsip.perception.overlay import draw_keypoints, draw_pushlines
from zsip.perception.segment import Segmenter
from zsip.perception.to3d import UngraspableError, UnpushableError, keypoint_grasps, push_plans
from zsip.perception.zoom import ZoomedView, region_box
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
    zoom: bool = True  # zoomed views of the target, from the camera's native image (the paper's zoom)
    small_px: int = 120  # a target smaller than this (longest side, full view) gets its marks on the zoomed view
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
    images_sent: int = 0  # images in every request made for it

    @classmethod
    def answered(cls, kind: str, question: Question, asked: Asked[Decision], eo: dict[str, np.ndarray],
                 target: str | None = None) -> PlannedAction:
        d = asked.answer
        return cls(kind, d.action, d.detail, d.choice, eo, question.system, asked.replies, asked.reasks, target,
                   [question], asked.images_sent)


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

    def obstacles(self, mask: np.ndarray, label: str | None = None, listed: bool = True,
                  frame: Frame | None = None) -> np.ndarray:
        """The other objects in view (:func:`zsip.perception.obstacles.obstacle_mask`), the target's ``mask`` out.

        Depth above the table plane, and with ``listed`` the segmenter's masks of
        the objects the analyser listed: what a real RGB-D camera and a
        text-prompted segmenter give, the same for every method.
        """
        frame = frame or self.frame
        names = (getattr(self.analysis, "objects", None) or []) if listed else []
        also = listed_masks(self.segmenter, frame, names, mask, label) if names else []
        return obstacle_mask(frame, mask, also=also)

    def zoomed(self, mask: np.ndarray) -> tuple[ZoomedView | None, bool]:
        """The target's zoomed view (None when zoom is off or no native image), and whether its marks go there.

        A target smaller than ``config.small_px`` in the full view gets its push
        lines or keypoints drawn on the zoomed view (the paper's zoom for
        precise choices); a larger one keeps them on the full view, with the
        zoomed view shown beside it. The marks are computed on the full view
        either way, so the options and their meanings do not depend on zoom.
        """
        box = region_box(mask)
        if not self.config.zoom or self.obs.detail is None or box is None:
            return None, False
        small = max(box[2] - box[0], box[3] - box[1]) < self.config.small_px
        return ZoomedView(self.obs.detail, self.frame, box), small

    def header(self) -> str:
        """The text before the images: the query, the time step, the analyser's reasoning, the memory."""
        a = self.analysis
        text = [f"Task / question: {self.query}", f"Current time step: {self.t}",
                f"Target Object: {a.target_object or '-'}",
                f"Perception Analyser's thought: {a.thought or '-'}",
                f"Analysis of action: {a.analysis_of_action or '-'}"]
        mem = self.memory.text(self.t) if self.memory is not None else ""
        return "\n".join([*text, mem] if mem else text)

    def content(self, *pictures: Picture | str) -> tuple:
        """The header, the earlier images (oldest first), then ``pictures`` and the held object's cam2 image."""
        earlier = self.memory.pictures() if self.memory is not None else []
        cam2 = self.obs.cam2
        return user_content(self.header(), *(Picture(caption, im) for caption, im in earlier), *pictures,
                            Picture("Optional RGB Image, the bottom surface of the grasped object (fixed camera):",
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
        others = step.obstacles(mask, label)  # depth above the table + the analyser's objects, never frame.seg
        eo = annotate(frame.rgb, "push", mask=mask, camera=frame.camera, depth=frame.depth,
                      both_directions=cfg.both_directions, push_m=cfg.push_m, clearance_m=cfg.clearance_m,
                      obstacles=others)
        try:  # only lines the pusher can start, P moved along its line where it could not come down (to3d)
            planned = push_plans(eo.pushlines, frame, mask, label)
        except UnpushableError as exc:
            raise PolicyError(f"the {step.analysis.target_object} cannot be pushed: {exc}") from exc
        if [ln for ln, _ in planned] != eo.pushlines:
            eo.pushlines = [ln for ln, _ in planned]
            eo.image = draw_pushlines(frame.rgb, eo.pushlines, mask)
        pushes = [p for _, p in planned]
        view, small = step.zoomed(mask)
        drawn = [view.pushline(ln) for ln in eo.pushlines] if small else eo.pushlines
        image = draw_pushlines(view.frame.rgb, drawn, view.mask(mask)) if small else eo.image
        content = step.content(Picture("RGB Image:", frame.rgb), _beside(view, small),
                               Picture(_caption("Push Lines Image", small), image))
        lines = push_options(drawn, pushes, picture_index(content, image))
        system = prompt("push").replace("{options}", ", ".join(o.id for o in lines))
        return PushQuestion(system, content, frame, label, lines), _images("push", image, view, small), label


class LiftHandler(QuestionHandler):
    """Keypoints on the target; each means a grasp point and yaw (:func:`~zsip.perception.to3d.grasp_to_3d`)."""

    kind = "lift"
    question_type: ClassVar[type[LiftQuestion]] = LiftQuestion

    def extra(self, step: PlanStep, mask: np.ndarray) -> tuple[dict[str, Picture], dict]:
        """More pictures after the keypoints image, and the question's extra fields (the grasp's place grid)."""
        return {}, {}

    def question(self, step: PlanStep):
        frame = step.frame
        mask, label = step.target()
        try:  # only keypoints the fingers can close on, each drawn where its grasp is (to3d.keypoint_grasps)
            planned = keypoint_grasps(grasp_keypoints(mask), frame, mask, step.config.inward_m)
        except UngraspableError as exc:
            raise PolicyError(f"the {step.analysis.target_object} cannot be grasped: {exc}") from exc
        eo = annotate(frame.rgb, "grasp", mask=mask, keypoints=[kp for kp, _ in planned])
        grasps = [(g.point, g.yaw) for _, g in planned]
        pictures, fields = self.extra(step, mask)
        view, small = step.zoomed(mask)
        drawn = [view.keypoint(kp) for kp in eo.keypoints] if small else eo.keypoints
        image = draw_keypoints(view.frame.rgb, drawn, view.mask(mask)) if small else eo.image
        content = step.content(Picture("RGB Image:", frame.rgb), _beside(view, small),
                               Picture(_caption("Keypoints Image", small), image), *pictures.values())
        opts = keypoint_options(drawn, grasps, picture_index(content, image))
        system = prompt(self.kind).replace("{options}", ", ".join(o.id for o in opts))
        images = {**_images("keypoints", image, view, small), **{name: p.rgb for name, p in pictures.items()}}
        return self.question_type(system, content, frame, label, opts, **fields), images, label


class GraspHandler(LiftHandler):
    """The lift's keypoints, and the marker-anchored 5x5 grid for the place."""

    kind = "grasp"
    question_type = GraspQuestion

    def extra(self, step: PlanStep, mask: np.ndarray):
        try:
            grid_eo = annotate(step.frame.rgb, "grid", mask=mask, camera=step.frame.camera)
        except ValueError as exc:
            raise PolicyError(f"cannot draw the place grid: {exc}") from exc
        return {"grid": Picture("2D Grid Cube Image:", grid_eo.image)}, {"grid": grid_eo.grid}


class ObserveHandler(QuestionHandler):
    kind = "observe"

    def question(self, step: PlanStep):
        frame = step.frame
        try:
            eo = annotate(frame.rgb, "cube", camera=frame.camera)
        except ValueError as exc:
            raise PolicyError(f"cannot draw the observe cube: {exc}") from exc
        content = step.content(state_history(step.memory), Picture("RGB Image:", frame.rgb),
                               Picture("3D Cube Image:", eo.image))
        return ObserveQuestion(prompt("observe"), content, frame, eo.cube), {"cube": eo.image}, None


def _caption(name: str, small: bool) -> str:
    return f"{name} (zoomed on the target, the camera's full detail):" if small else f"{name}:"


def _beside(view: ZoomedView | None, small: bool) -> Picture | None:
    """The zoomed view shown beside marks drawn on the full view."""
    return Picture("Zoomed view of the target (the camera's full detail):", view.frame.rgb) if view and not small \
        else None


def _images(name: str, image: np.ndarray, view: ZoomedView | None, small: bool) -> dict[str, np.ndarray]:
    return {name: image, **({"zoom": view.frame.rgb} if view is not None and not small else {})}


def state_history(memory: Memory | None) -> str:
    """The observe prompt's "State History": every camera pose chosen so far, in cube coordinates."""
    moves = [f"step {s.t}: {s.action_detail}" for s in (memory.steps if memory else []) if s.action == "observe"]
    return "State History: " + ("; ".join(moves) if moves else "the camera is at the home pose; no camera move yet")


ZSIP_HANDLERS: tuple[type[ActionHandler], ...] = (PushHandler, GraspHandler, LiftHandler, ObserveHandler)


def picture_index(content: tuple, image: np.ndarray) -> int:
    """The index, among the content's pictures, of the picture showing ``image``."""
    pictures = [p for p in content if isinstance(p, Picture)]
    return next(i for i, p in enumerate(pictures) if p.rgb is image)

"""Plain data shared by every layer (sim, robot, perception, agent, eval).

Conventions, fixed here once:

* Positions are metres in the robot **base frame** (the Panda's ``link0``):
  +x away from the robot across the table, +y to the robot's left, +z up.
* Quaternions are MuJoCo's ``(w, x, y, z)``.
* Camera poses ``T_base_cam`` are 4x4 transforms of the **OpenCV optical
  frame** (x right, y down, z forward along the optical axis), so that
  ``K @ (T_base_cam^-1 @ p)`` projects a base-frame point to pixels.
* Pixel coordinates are ``(x, y)`` floats with the centre of the top-left
  pixel at ``(0, 0)``.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any, ClassVar

import numpy as np

#: a point or vector in the base frame (m)
Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class Pose:
    """A rigid pose: position (m) and unit quaternion (w, x, y, z)."""

    pos: tuple[float, float, float]
    quat: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)

    def matrix(self) -> np.ndarray:
        """The 4x4 homogeneous transform of this pose (the quaternion need not be unit length)."""
        from scipy.spatial.transform import Rotation  # the package's one SO(3) implementation (zsip.sim.poses)

        out = np.eye(4)
        out[:3, :3] = Rotation.from_quat(np.asarray(self.quat, float), scalar_first=True).as_matrix()
        out[:3, 3] = self.pos
        return out

    def to_dict(self) -> dict[str, list[float]]:
        return {"pos": [float(v) for v in self.pos], "quat": [float(v) for v in self.quat]}


@dataclass(frozen=True)
class CameraInfo:
    """Pinhole intrinsics and the camera's pose in the base frame (OpenCV optical frame)."""

    name: str
    width: int
    height: int
    K: np.ndarray  # 3x3
    T_base_cam: np.ndarray  # 4x4

    @property
    def fovy_deg(self) -> float:
        return float(np.degrees(2 * np.arctan2(self.height / 2, self.K[1, 1])))

    def project(self, points_base: np.ndarray) -> np.ndarray:
        """Project Nx3 base-frame points to Nx2 pixels (points behind the camera give NaN)."""
        pts = np.atleast_2d(np.asarray(points_base, dtype=float))
        R, t = self.T_base_cam[:3, :3], self.T_base_cam[:3, 3]
        T_cam_base = np.eye(4)
        T_cam_base[:3, :3] = R.T
        T_cam_base[:3, 3] = -R.T @ t
        pc = pts @ T_cam_base[:3, :3].T + T_cam_base[:3, 3]
        with np.errstate(divide="ignore", invalid="ignore"):
            uv = (pc @ self.K.T)[:, :2] / pc[:, 2:3]
        uv[pc[:, 2] <= 0] = np.nan
        return uv

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "width": self.width,
            "height": self.height,
            "K": self.K.tolist(),
            "T_base_cam": self.T_base_cam.tolist(),
            "fovy_deg": self.fovy_deg,
        }


@dataclass
class Frame:
    """One camera image set: RGB, depth (m, along the optical axis), segmentation and camera.

    ``seg`` holds an integer per pixel indexing ``labels`` (``labels[0]`` is
    ``"background"``); text faces are their own labels, e.g. ``"eraser/text"``.
    ``depth`` is ``None`` for an RGB-only camera (cam2).

    ``seg`` and ``state`` are privileged (the simulator's truth, never shown to
    a model): ``state`` is the snapshot of the simulator at the instant the
    frame was rendered (``World.snapshot()``), so that the frame can be judged
    later at the state it shows (``World.restored(state)``); None off the simulator.

    Only ``Segmenter`` implementations (``zsip.perception.segment``,
    ``zsip.perception.grounded_sam``) and the privileged side (the oracle, the
    tasks and their visibility test, the ``expert`` method, the simulator) may
    read ``seg``, ``labels`` or :meth:`mask`. A method (``zsip.agent``,
    ``zsip.baselines``) and the rest of ``zsip.perception`` work from what a
    real RGB-D camera and a text-prompted segmenter give: ``rgb``, ``depth``,
    ``camera`` and the segmenter's masks (free table:
    ``zsip.perception.obstacles``). ``tests/test_privileged.py`` enforces it.
    """

    rgb: np.ndarray  # HxWx3 uint8
    depth: np.ndarray | None  # HxW float32 metres
    seg: np.ndarray  # HxW int32
    labels: list[str]
    camera: CameraInfo
    state: object | None = None

    def mask(self, label: str) -> np.ndarray:
        """Boolean mask of the pixels showing ``label``."""
        if label not in self.labels:
            return np.zeros(self.seg.shape, dtype=bool)
        return self.seg == self.labels.index(label)


@dataclass
class Observation:
    """What the agent sees at one step: the wrist frame, and cam2 when something is held up to it.

    ``detail`` is the same wrist view at the camera's native resolution (a
    real RGB-D camera's colour stream; the simulator renders it at
    ``WorldConfig.detail_scale`` times cam1's size), taken only when asked:
    zoomed views are cropped from it, so they show real detail, not
    upscaled pixels.
    """

    cam1: Frame
    cam2: Frame | None = None
    joints: tuple[float, ...] = ()
    detail: Frame | None = None


# ----------------------------------------------------------------- actions
# The one action vocabulary of the package: what the policy of every method
# plans, what a task's expert annotation is made of, and what the robot runs.
# Each action runs itself on a robot (``action.run(robot)``: one small method
# per type, the executor) and writes itself for records (``to_dict()``).
# ``robot`` is anything with the primitives of ``zsip.robot.base.Robot``;
# ``run`` returns that primitive's ``MotionResult``.

def _jsonable(value: Any) -> Any:
    """Tuples of numbers as lists of floats, numpy scalars as floats, a Pose as its dict."""
    if isinstance(value, Pose):
        return value.to_dict()
    if isinstance(value, tuple):
        return [float(v) for v in value]
    if isinstance(value, (float, np.floating)):
        return float(value)
    return value


class _Action:
    """What every action shares: ``kind`` and ``to_dict``."""

    kind: ClassVar[str]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: ``kind`` and every field (positions as lists, a pose as ``{pos, quat}``)."""
        return {"kind": self.kind, **{f.name: _jsonable(getattr(self, f.name)) for f in fields(self)}}


def _resolved(action: Any) -> None:
    if action.grasp is None or action.yaw is None:
        raise ValueError(f"{action.kind} of {action.object!r} has no grasp point or yaw yet: "
                         "resolve it against the world first (zsip.tasks.base.resolve)")


@dataclass(frozen=True)
class Push(_Action):
    """Straight push from ``start`` (pre-contact P) to ``end`` (post-contact D), base frame.

    ``object`` names what is pushed where that is known (an expert annotation).
    """

    start: Vec3
    end: Vec3
    object: str | None = None
    kind: ClassVar[str] = "push"

    def run(self, robot: Any) -> Any:
        return robot.push(self.start, self.end)


@dataclass(frozen=True)
class PickPlace(_Action):
    """Top-down grasp at ``grasp`` with the fingers' closing axis at ``yaw`` (rad about +z), place at ``place``.

    ``place`` is where the object's bottom centre is put down. ``grasp``/``yaw``
    None mean "at ``object``'s centre where it is when this step runs" (an
    expert step after another that moved it): privileged, filled from the
    world by ``zsip.tasks.base.resolve`` before it runs.
    """

    grasp: Vec3 | None
    yaw: float | None
    place: Vec3
    object: str | None = None
    kind: ClassVar[str] = "grasp"

    def run(self, robot: Any) -> Any:
        _resolved(self)
        return robot.pick_and_place(self.grasp, self.yaw, self.place)


@dataclass(frozen=True)
class Lift(_Action):
    """Top-down grasp at ``grasp`` with yaw ``yaw``, hold the object's underside up to cam2, put it back.

    ``grasp``/``yaw`` None: as for :class:`PickPlace`.
    """

    grasp: Vec3 | None
    yaw: float | None
    object: str | None = None
    kind: ClassVar[str] = "lift"

    def run(self, robot: Any) -> Any:
        _resolved(self)
        return robot.lift_to_camera(self.grasp, self.yaw)


@dataclass(frozen=True)
class MoveCamera(_Action):
    """Move the wrist camera to ``pose`` (the OpenCV optical frame of cam1, base frame).

    ``look_at`` is the point the camera was aimed at, where that is known.
    """

    pose: Pose
    look_at: Vec3 | None = None
    kind: ClassVar[str] = "observe"

    def run(self, robot: Any) -> Any:
        return robot.move_camera(self.pose, look_at=self.look_at)


Action = Push | PickPlace | Lift | MoveCamera


@dataclass
class StepRecord:
    """One step of an episode: what was seen, asked, chosen and what happened."""

    t: int
    analysis: dict[str, Any] = field(default_factory=dict)
    action: dict[str, Any] | None = None
    executed: bool = False
    outcome: str = ""
    images: dict[str, str] = field(default_factory=dict)
    prompts: dict[str, str] = field(default_factory=dict)  # system prompts sent, by role (analyser, policy)
    replies: dict[str, list[str]] = field(default_factory=dict)  # raw VLM replies, re-asks included
    images_sent: int = 0  # images in every request of the step, re-asks included (what drives a paid model's cost)


@dataclass
class EpisodeOutcome:
    """What one run of a method returns, before judging: the same for the agent loop and the expert.

    ``status`` is ``resolved``, ``max_steps``, ``vlm_error``, ``robot_error``,
    ``goal_not_visible``, ...; ``last_end_point`` is where the last action's
    work ended (what PE and OSR measure); ``visibility`` is the expert's own
    verdict on the goal (``Visibility.to_dict()``), None where there is none.
    """

    status: str
    answer: str | None
    steps: list[StepRecord]
    last_end_point: Vec3 | None
    error: str | None = None
    visibility: dict[str, Any] | None = None


@dataclass
class Episode:
    """A whole episode as written to ``episode.json``."""

    task: str
    query: str
    method: str
    vlm: str
    seed: int
    expected: str
    success: bool = False
    answer: str | None = None
    status: str = "running"
    steps: list[StepRecord] = field(default_factory=list)
    metrics: dict[str, Any] = field(default_factory=dict)
    #: the verdict that decided ``success``: correct, wrong or ambiguous (ambiguous is not a success)
    verdict: str | None = None
    grader: str | None = None  # which grader decided: rules, state, or model:SPEC (``--judge``)
    verdict_reason: str | None = None
    #: every grader's verdict side by side (``rules`` or ``state``; ``model`` when a model judge ran)
    verdicts: dict[str, Any] = field(default_factory=dict)

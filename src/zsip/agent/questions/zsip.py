"""The ZS-IP questions: the Perception Analyser's, push lines, keypoints (+ the place grid), the observe cube."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

from zsip.agent.parsing import AnalyserReply, GraspChoice, LiftChoice, ObserveChoice, PushChoice
from zsip.agent.questions.base import FreeField, Option, Picture, Question
from zsip.perception.grid import CubeChoice, ObserveCube, TableGrid
from zsip.perception.to3d import surface_point
from zsip.types import Action, Frame, Lift, MoveCamera, PickPlace, Push

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class Decision:
    """The typed answer of an action question: the robot action, memory's words for it, the reply's choice."""

    action: Action
    detail: str
    choice: dict


@dataclass(frozen=True)
class GraspAt:
    """What a keypoint means: a top-down grasp with its TCP at ``point`` and the closing axis at ``yaw``."""

    point: Vec3
    yaw: float


# ------------------------------------------------------------------ the analyser
@dataclass(frozen=True)
class AnalyserQuestion(Question[AnalyserReply]):
    """Is the query answered, and if not, which object to act on and how (one of ``actions``)."""

    kind: ClassVar[str] = "analyser"
    reply_model: ClassVar = AnalyserReply
    query: str
    actions: tuple[str, ...]
    cam2: Frame | None = None  # the held object's underside, when the last step lifted one
    zoom: Frame | None = None  # the zoomed view of the region the last action uncovered, when there is one

    def options(self) -> dict[str, tuple[Option, ...]]:
        return {"action": tuple(Option(a, a, f"the {a} action") for a in self.actions)}

    def free_fields(self) -> dict[str, FreeField]:
        return {"answer": FreeField("string", "the answer to the question (with Output: stop)"),
                "target_object": FreeField("string", "colour and name of the object to act on (with Output: go)")}

    def resolve(self, reply: AnalyserReply) -> AnalyserReply:
        return reply


# ------------------------------------------------------------------ push lines
@dataclass(frozen=True)
class PushQuestion(Question[Decision]):
    """Which push line: each option is a straight push in the base frame."""

    kind: ClassVar[str] = "push"
    reply_model: ClassVar = PushChoice
    target: str | None
    lines: tuple[Option, ...]  # meaning: Push

    def options(self):
        return {"push_line": self.lines}

    def resolve(self, reply: PushChoice) -> Decision:
        line = self.option("push_line", reply.push_line)
        n = line.id[1:]
        return Decision(line.meaning, f"push {n}: P{n} -> D{n}", reply.model_dump())


# ------------------------------------------------------------------ keypoints (+ grid) for grasp and lift
@dataclass(frozen=True)
class LiftQuestion(Question[Decision]):
    """Which keypoint to grasp the target at (each option a :class:`GraspAt`), to hold its underside up to cam2."""

    kind: ClassVar[str] = "lift"
    reply_model: ClassVar = LiftChoice
    target: str | None
    keypoints: tuple[Option, ...]

    def options(self):
        return {"keypoint": self.keypoints}

    def resolve(self, reply) -> Decision:
        kp = self.option("keypoint", reply.keypoint)
        return Decision(Lift(kp.meaning.point, kp.meaning.yaw, self.target), f"lift at {kp.id}", reply.model_dump())


@dataclass(frozen=True)
class GraspQuestion(LiftQuestion):
    """A keypoint to grasp, and where on the marker-anchored grid to put the object down.

    A place [x; y] is a point of the grid (0 to ``cells`` each); its height is
    the surface seen there (:func:`~zsip.perception.to3d.surface_point`).
    """

    kind: ClassVar[str] = "grasp"
    reply_model: ClassVar = GraspChoice
    grid: TableGrid = None  # type: ignore[assignment]

    def free_fields(self) -> dict[str, FreeField]:
        n = float(self.grid.spec.cells)
        return {"place": FreeField("number", f"[x; y] on the grid, each 0 to {n:g}, one decimal", 0.0, n)}

    def check(self, reply) -> list[str]:
        gx, gy = reply.place
        if self.grid.contains(gx, gy):
            return []
        return [f"place [{gx}; {gy}] is outside the grid: x and y must each be 0 to {self.grid.spec.cells}"]

    def place_point(self, gx: float, gy: float) -> Vec3:
        """The base-frame point of grid location [gx; gy] on the surface seen there."""
        p = self.grid.to_base(gx, gy)
        z = surface_point(self.frame, self.grid.to_pixel(gx, gy))[2] if self.frame is not None else 0.0
        return (float(p[0]), float(p[1]), float(z))

    def resolve(self, reply) -> Decision:
        kp = self.option("keypoint", reply.keypoint)
        gx, gy = reply.place
        action = PickPlace(kp.meaning.point, kp.meaning.yaw, self.place_point(gx, gy), self.target)
        return Decision(action, f"grasp {kp.id}, place {TableGrid.label(gx, gy)}", reply.model_dump())


# ------------------------------------------------------------------ the observe cube
@dataclass(frozen=True)
class ObserveQuestion(Question[Decision]):
    """Where to move the wrist camera: a vertex of the 3-D cube (grid units), its layer and a roll."""

    kind: ClassVar[str] = "observe"
    reply_model: ClassVar = ObserveChoice
    cube: ObserveCube

    def free_fields(self) -> dict[str, FreeField]:
        n = float(self.cube.grid.spec.cells)
        return {"vertex_x": FreeField("number", f"0 to {n:g}, one decimal", 0.0, n),
                "vertex_y": FreeField("number", f"0 to {n:g}, one decimal", 0.0, n),
                "vertex_z": FreeField("integer", "layer: 0 table (blue), 1 at 10 cm (black), 2 at 20 cm (green)", 0, 2),
                "orient_x": FreeField("integer", "view: 0 straight down, 1 tilted 35 deg towards the robot's side, 2 tilted 35 deg towards the far side", 0, 2)}

    def pose(self, vertex_x: float, vertex_y: float, vertex_z: int, orient_x: int):
        """The cam1 pose a choice means (the world meaning of every point of this question's space)."""
        return self.cube.camera_pose(CubeChoice(vertex_x, vertex_y, vertex_z, orient_x))

    def resolve(self, reply: ObserveChoice) -> Decision:
        c = reply
        detail = f"observe [{c.vertex_x:.1f}; {c.vertex_y:.1f}] layer {c.vertex_z} orient {c.orient_x}"
        look = self.cube.look_at(CubeChoice(c.vertex_x, c.vertex_y, c.vertex_z, c.orient_x))
        action = MoveCamera(self.pose(c.vertex_x, c.vertex_y, c.vertex_z, c.orient_x),
                            look_at=tuple(float(v) for v in look))
        return Decision(action, detail, c.model_dump())


def push_options(lines, pushes: list[Push], image: int) -> tuple[Option, ...]:
    """Push-line options: id ``PN``, the 3-D push, the P mark on picture ``image``."""
    return tuple(Option(f"P{ln.index}", push, f"push line {ln.index} ({ln.kind}, {ln.axis} axis): P{ln.index} to "
                        f"D{ln.index}", image, tuple(ln.start)) for ln, push in zip(lines, pushes))


def keypoint_options(keypoints, grasps: list[tuple[Vec3, float]], image: int) -> tuple[Option, ...]:
    return tuple(Option(f"P{kp.index}", GraspAt(g, yaw), f"keypoint {kp.index} ({kp.kind})", image, tuple(kp.xy))
                 for kp, (g, yaw) in zip(keypoints, grasps))


def user_content(*parts: Any) -> tuple:
    """Content parts without the empty ones (a memory block at t = 0, a missing cam2 image)."""
    return tuple(p for p in parts if p is not None and not (isinstance(p, str) and not p)
                 and not (isinstance(p, Picture) and p.rgb is None))



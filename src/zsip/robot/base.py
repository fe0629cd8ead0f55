"""What any robot offers the agent: the four interaction modes, observation, and honest failure.

A real-robot adapter implements :class:`Robot` too; the simulator's is
:class:`zsip.robot.mujoco_robot.MujocoRobot`. Every primitive returns a
:class:`MotionResult`: an unreachable pose, a planning time-out or a grasp
that closed on nothing is a result with ``ok=False`` and a reason the agent
can tell the VLM, never an exception that ends the episode.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum
from typing import Protocol, runtime_checkable

import numpy as np

from zsip.types import Frame, Observation, Pose


class Failure(str, Enum):
    OUT_OF_BOUNDS = "out_of_bounds"  # a target outside the workspace or below the minimum hand height
    UNREACHABLE = "unreachable"  # no inverse-kinematics solution
    PLANNING_FAILED = "planning_failed"  # no collision-free path found in the time allowed
    COLLISION = "collision"  # a straight-line motion would hit the table or the set-up
    GRASP_FAILED = "grasp_failed"  # the fingers closed on nothing, or the object slipped out
    BLOCKED = "blocked"  # the arm was stopped by contact: ``MotionResult.touched`` names what it ran into
    EXECUTION_FAILED = "execution_failed"  # the arm did not reach where it was sent, touching nothing


@dataclass
class MotionResult:
    """Outcome of one primitive.

    ``path_length_m`` is the distance the TCP travelled during it (the paper's
    TL sums these); ``end_point`` is where the primitive's work ended — the
    push's end, the release point, the object at cam2's hold point, the camera
    — which the PE and OSR metrics measure against the task's goal point.

    A failure always has its ``failure`` cause and a ``reason`` in words;
    ``touched`` names what the robot was in contact with when it failed (an
    object's name, ``table``, or a fixed part of the set-up), from contact
    data in simulation — a real-robot adapter reports its force/torque limit
    reflexes the same way (the contact it stopped on).
    """

    ok: bool
    action: str
    failure: Failure | None = None
    reason: str = ""
    path_length_m: float = 0.0
    duration_s: float = 0.0
    end_point: tuple[float, float, float] | None = None
    cam2: Frame | None = None
    details: dict = field(default_factory=dict)
    touched: tuple[str, ...] = ()  # the objects the robot was in contact with when it failed (none on success)

    def describe(self) -> str:
        """One line for the agent's memory ("push P3 was unreachable: ...")."""
        if self.ok:
            return f"{self.action} done ({self.path_length_m:.2f} m travelled)"
        return f"{self.action} failed ({self.failure.value}): {self.reason}"


@dataclass(frozen=True)
class SafetyLimits:
    """Where the TCP may be sent, and how fast the arm may move (Franka limits scaled down)."""

    x: tuple[float, float] = (0.15, 0.85)
    y: tuple[float, float] = (-0.55, 0.55)
    z: tuple[float, float] = (0.0, 0.80)
    min_tcp_height: float = 0.012  # TCP above the table: the fingertips end 9 mm below it
    #: a grasp (and a put-down) may go lower: the fingertips 0.5 mm above the table, which they may touch
    #: (a 1 cm brick or a 2.5 cm eraser is gripped from its foot)
    min_grasp_tcp_height: float = 0.0095
    velocity_scale: float = 0.35
    acceleration_scale: float = 0.3
    clearance: float = 0.004  # free-space paths keep this far from everything but a held object

    def check(self, p, min_height: float | None = None) -> str | None:
        """Why ``p`` is not an allowed TCP target (``min_height`` instead of :attr:`min_tcp_height`), or None."""
        p = np.asarray(p, float)
        floor = self.min_tcp_height if min_height is None else min_height
        for axis, value, (lo, hi) in zip("xyz", p, (self.x, self.y, self.z)):
            if not lo <= value <= hi:
                return f"{axis} = {value:.3f} m is outside the workspace [{lo}, {hi}]"
        if p[2] < floor - 1e-9:
            return f"TCP height {p[2]:.3f} m is below the minimum {floor} m above the table"
        return None


@runtime_checkable
class Robot(Protocol):
    """The interface the agent drives; positions are base-frame metres, yaw is the fingers' closing axis."""

    def observe(self, with_cam2: bool = False, detail: bool = False) -> Observation:
        """The wrist view now (and cam2's; with ``detail``, also the wrist camera at its native resolution)."""
        ...

    def home(self) -> MotionResult: ...

    def move_camera(self, pose: Pose, look_at=None) -> MotionResult:
        """The wrist camera at ``pose``, or as near as the arm can while its axis passes through ``look_at``."""
        ...

    def push(self, start, end, via=()) -> MotionResult:
        """Closed fingers from ``start`` (through each ``via`` point) to ``end``, at ``start``'s height."""
        ...

    def pick_and_place(self, grasp, yaw: float, place) -> MotionResult: ...

    def lift_to_camera(self, grasp, yaw: float) -> MotionResult: ...

    @property
    def ee_position(self) -> tuple[float, float, float]: ...

    @property
    def path_length(self) -> float: ...

"""Safety a lab can trust: every command is checked before it is sent, and a refusal says which limit and by how much.

:class:`SafetyGuard` checks, before anything moves:

* the target is well formed — finite numbers of the right shape, a rotation
  that is a rotation, joints within the Panda's limits ("nothing moves on a
  malformed target");
* every point the TCP passes (the target of a straight line, each sampled
  point of a planned joint path) lies inside the **workspace box** and above
  the **table-height floor** (``SafetyLimits``: x, y, z ranges, the minimum TCP
  height above the table; a grasp may go down to ``min_grasp_tcp_height``).
  A joint path that starts outside the box (an arm parked elsewhere) is
  allowed to come in: only the part after it first enters is held to the box;
  the floor holds everywhere;
* speeds and forces: a straight line's TCP speed against ``max_tcp_speed``, a
  joint path's velocity scale against ``max_joint_speed_fraction`` (of the
  Panda's joint velocity limits), the contact force a motion may build up
  before it is stopped against ``max_contact_force``, the gripper's force
  against ``max_grasp_force``.

A refusal raises :class:`Refusal` (a :class:`~zsip.errors.ZsipError`) carrying
``limit``, ``value``, ``bound`` and ``excess``; the robot adapters turn it into
a failed :class:`~zsip.robot.base.MotionResult` (``OUT_OF_BOUNDS``) so the agent
can tell the model, and nothing is sent.

The defaults are conservative: 10 cm/s for straight lines, 20 % of the joint
velocity limits, 25 N of contact force before a motion stops, 40 N of grip.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from zsip.errors import ZsipError
from zsip.robot.base import SafetyLimits
from zsip.robot.kinematics import ARM_LOWER, ARM_UPPER


@dataclass(frozen=True)
class MotionLimits:
    """How fast and how hard the real arm may move (checked on every command)."""

    max_tcp_speed: float = 0.10  # m/s, straight-line (Cartesian) motions
    max_joint_speed_fraction: float = 0.20  # of the Panda's joint velocity limits, planned joint motions
    max_contact_force: float = 25.0  # N: a motion is stopped when the external force at the hand exceeds this
    max_grasp_force: float = 40.0  # N (the Franka Hand holds 70 N continuously)
    guard_force: float = 6.0  # N: a guarded descent stops at this contact force

    def __post_init__(self):
        for name in ("max_tcp_speed", "max_joint_speed_fraction", "max_contact_force", "max_grasp_force",
                     "guard_force"):
            v = getattr(self, name)
            if not np.isfinite(v) or v <= 0:
                raise ZsipError(f"MotionLimits.{name} must be a positive number, got {v}")
        if self.max_joint_speed_fraction > 1.0:
            raise ZsipError(f"MotionLimits.max_joint_speed_fraction is a fraction of the joint limits (at most 1), "
                            f"got {self.max_joint_speed_fraction}")


class Refusal(ZsipError):
    """A command that was not sent: ``limit`` (its name), ``value`` (what was asked), ``bound``, ``excess``."""

    def __init__(self, what: str, limit: str, value: float, bound: float, unit: str = "", detail: str = ""):
        self.what, self.limit, self.value, self.bound = what, limit, float(value), float(bound)
        self.excess = abs(self.value - self.bound)
        u = f" {unit}" if unit else ""
        msg = (f"refused {what}: {limit} {self.value:.3f}{u} is beyond {self.bound:.3f}{u} "
               f"by {self.excess:.3f}{u}")
        super().__init__(msg + (f" ({detail})" if detail else ""))

    def to_dict(self) -> dict:
        return {"what": self.what, "limit": self.limit, "value": self.value, "bound": self.bound,
                "excess": round(self.excess, 6)}


class MalformedTarget(Refusal):
    """A target that is not a target (NaN, wrong shape, not a rotation): nothing is sent."""

    def __init__(self, what: str, why: str):
        ZsipError.__init__(self, f"refused {what}: malformed target: {why}")
        self.what, self.limit, self.value, self.bound, self.excess = what, "well-formed target", float("nan"), 0.0, 0.0


class SafetyGuard:
    """The checks of the module's docstring over a workspace box (``SafetyLimits``) and ``MotionLimits``.

    ``table_z`` is the table top's height in the base frame (0 when the
    robot stands on the table, as in the twin).
    """

    def __init__(self, box: SafetyLimits | None = None, motion: MotionLimits | None = None, table_z: float = 0.0):
        self.box = box or SafetyLimits()
        self.motion = motion or MotionLimits()
        self.table_z = float(table_z)

    # ------------------------------------------------------------ well-formed
    @staticmethod
    def vector(p, what: str, n: int = 3) -> np.ndarray:
        try:
            v = np.asarray(p, float).reshape(-1)
        except (TypeError, ValueError):
            raise MalformedTarget(what, f"{p!r} is not a list of numbers") from None
        if v.shape != (n,):
            raise MalformedTarget(what, f"expected {n} numbers, got {v.size}")
        if not np.isfinite(v).all():
            raise MalformedTarget(what, f"{v.tolist()} has a non-finite value")
        return v

    @staticmethod
    def transform(T, what: str) -> np.ndarray:
        try:
            T = np.asarray(T, float)
        except (TypeError, ValueError):
            raise MalformedTarget(what, "the pose is not a matrix of numbers") from None
        if T.shape != (4, 4) or not np.isfinite(T).all():
            raise MalformedTarget(what, f"the pose must be a finite 4x4 matrix (shape {T.shape})")
        R = T[:3, :3]
        err = float(np.abs(R.T @ R - np.eye(3)).max())
        if err > 1e-3 or np.linalg.det(R) < 0:
            raise MalformedTarget(what, f"its orientation is not a rotation (orthonormality error {err:.1e})")
        return T

    def joints(self, q, what: str) -> np.ndarray:
        q = self.vector(q, what, 7)
        for i, (v, lo, hi) in enumerate(zip(q, ARM_LOWER, ARM_UPPER)):
            if v < lo:
                raise Refusal(what, f"joint {i + 1}", v, lo, "rad", "below its lower limit")
            if v > hi:
                raise Refusal(what, f"joint {i + 1}", v, hi, "rad", "above its upper limit")
        return q

    # ------------------------------------------------------------ where
    def point(self, p, what: str, min_height: float | None = None) -> np.ndarray:
        """``p`` inside the box and above the floor, or a :class:`Refusal` naming the axis and the excess."""
        p = self.vector(p, what)
        for axis, value, (lo, hi) in zip("xyz", p, (self.box.x, self.box.y, self.box.z)):
            if value < lo:
                raise Refusal(what, f"{axis}", value, lo, "m", "outside the workspace box")
            if value > hi:
                raise Refusal(what, f"{axis}", value, hi, "m", "outside the workspace box")
        self.floor(p, what, min_height)
        return p

    def floor(self, p, what: str, min_height: float | None = None) -> None:
        h = self.box.min_tcp_height if min_height is None else min_height
        if p[2] < self.table_z + h - 1e-9:
            raise Refusal(what, "TCP height", p[2] - self.table_z, h, "m", "below the table-height floor")

    def path(self, points, what: str, min_height: float | None = None) -> None:
        """Every TCP point of a path (Nx3) above the floor, and inside the box from where it first enters it."""
        pts = np.asarray(points, float).reshape(-1, 3)
        if not np.isfinite(pts).all():
            raise MalformedTarget(what, "the path has non-finite points")
        entered = False
        for p in pts:
            self.floor(p, what, min_height)
            inside = all(lo <= v <= hi for v, (lo, hi) in zip(p, (self.box.x, self.box.y, self.box.z)))
            entered = entered or inside
            if entered and not inside:
                self.point(p, what, min_height)  # raises with the axis and the excess
        if not entered:
            self.point(pts[-1], what, min_height)

    # ------------------------------------------------------------ how fast, how hard
    def _at_most(self, value: float, limit: float, what: str, quantity: str, unit: str, words: str) -> float:
        """``value`` when it is a positive number within ``limit``; otherwise the refusal that says which and by how much."""
        if not np.isfinite(value) or value <= 0:
            raise MalformedTarget(what, f"{quantity} {value} is not a positive number")
        if value > limit + 1e-12:
            raise Refusal(what, quantity, value, limit, unit, words)
        return float(value)

    def tcp_speed(self, v: float, what: str) -> float:
        return self._at_most(v, self.motion.max_tcp_speed, what, "TCP speed", "m/s", "above the speed limit")

    def joint_speed(self, fraction: float, what: str) -> float:
        return self._at_most(fraction, self.motion.max_joint_speed_fraction, what, "joint velocity scale", "",
                             "of the joint velocity limits, above the speed limit")

    def contact_force(self, f: float, what: str) -> float:
        return self._at_most(f, self.motion.max_contact_force, what, "contact force", "N", "above the force limit")

    def grasp_force(self, f: float, what: str) -> float:
        return self._at_most(f, self.motion.max_grasp_force, what, "grasp force", "N", "above the force limit")

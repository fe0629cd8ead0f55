"""Inverse kinematics (mink) and the hand orientations the primitives use.

Frames: the TCP site sits between the fingertip pads; its z axis points out
of the hand along the fingers and its y axis is the fingers' closing axis.
A top-down grasp with yaw ``psi`` has z = -z_base and y = (cos psi, sin psi, 0).
Camera poses are OpenCV optical frames (z forward, y down); the cam1 site is
MuJoCo's camera frame (z backward, y up), so the two differ by
``zsip.sim.poses.CV_TO_MJ``. The camera poses the primitives are sent to
(``look_at_pose``, ``observe_pose``) are made in :mod:`zsip.sim.poses`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from zsip.extras import require
from zsip.sim.world import HOME_JOINTS, panda_model

ARM_LOWER = np.array([-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973])
ARM_UPPER = np.array([2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973])


def top_down(yaw: float) -> np.ndarray:
    """Rotation of the TCP pointing straight down with its closing axis at ``yaw``."""
    y = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    z = np.array([0.0, 0.0, -1.0])
    return np.column_stack([np.cross(y, z), y, z])


def closest_equivalent_yaw(yaw: float) -> float:
    """The closing axis is symmetric: pick yaw or yaw + pi, whichever lies in [-pi/2, pi/2] (nearest home)."""
    return float((yaw + np.pi / 2) % np.pi - np.pi / 2)


def pose_matrix(pos, R) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = pos
    return T


@dataclass
class IKResult:
    q: np.ndarray
    ok: bool
    position_error: float
    angle_error_deg: float


class PandaIK:
    """mink differential IK on the Panda alone, for the TCP site or the cam1 site."""

    def __init__(self, position_tolerance: float = 5e-4, angle_tolerance_deg: float = 0.3, max_iterations: int = 300):
        self._mink = require("mink")
        self.model = panda_model()
        self.config = self._mink.Configuration(self.model)
        self.position_tolerance = position_tolerance
        self.angle_tolerance = np.radians(angle_tolerance_deg)
        self.max_iterations = max_iterations
        self._tasks = {
            site: self._mink.FrameTask(f"{site}", "site", position_cost=1.0, orientation_cost=0.5, lm_damping=1e-3)
            for site in ("tcp", "cam1_site")
        }
        self._posture = self._mink.PostureTask(self.model, cost=1e-3)
        self._limits = [self._mink.ConfigurationLimit(self.model, min_distance_from_limits=0.005)]
        self.config.update(self._q9(HOME_JOINTS))
        self._posture.set_target_from_configuration(self.config)

    def _q9(self, arm) -> np.ndarray:
        q = np.zeros(self.model.nq)
        q[:7] = arm
        q[7:9] = 0.02  # mid-range: the fingers are not part of the IK
        return q

    def fk(self, q, site: str = "tcp") -> np.ndarray:
        """The 4x4 base-frame pose of ``site`` at arm joints ``q``."""
        self.config.update(self._q9(q))
        return self.config.get_transform_frame_to_world(site, "site").as_matrix()

    def solve(self, T_target: np.ndarray, seed_q, site: str = "tcp", restarts: tuple = ()) -> IKResult:
        """Arm joints putting ``site`` at ``T_target`` (4x4, base frame), starting from ``seed_q``.

        Tries each of ``restarts`` as a further seed when the first does not converge.
        """
        mink = self._mink
        task = self._tasks[site]
        task.set_target(mink.SE3.from_matrix(np.asarray(T_target, float)))
        best = None
        for seed in (seed_q, *restarts):
            self.config.update(self._q9(seed))
            for _ in range(self.max_iterations):
                err = task.compute_error(self.config)
                if np.linalg.norm(err[:3]) < self.position_tolerance and np.linalg.norm(err[3:]) < self.angle_tolerance:
                    break
                try:
                    v = mink.solve_ik(self.config, [task, self._posture], 0.05, "daqp", damping=1e-4,
                                      limits=self._limits)
                except mink.NoSolutionFound:
                    break
                self.config.integrate_inplace(v, 0.05)
            err = task.compute_error(self.config)
            res = IKResult(self.config.q[:7].copy(), False, float(np.linalg.norm(err[:3])),
                           float(np.degrees(np.linalg.norm(err[3:]))))
            res.ok = res.position_error < 2 * self.position_tolerance and res.angle_error_deg < 2 * np.degrees(
                self.angle_tolerance)
            res.ok = res.ok and bool(np.all(res.q > ARM_LOWER + 0.004) and np.all(res.q < ARM_UPPER - 0.004))
            if res.ok:
                return res
            if best is None or res.position_error < best.position_error:
                best = res
        return best

"""The digital twin: the MuJoCo table with the Panda at the measured joint state, and a backend that runs in it.

Every motion of :class:`~zsip.robot.franka.FrankaRobot` is planned against a
twin (:func:`make_twin`: the table, the marker and cam2's post — what is
fixed in the lab; the objects on the table are not in it, as a real lab's
twin would not know them) before it is sent. With ``--dry-run`` the commands
go to a :class:`TwinBackend` instead of the arm: the same command stream
executed by the simulated Panda's servos in a MuJoCo world (the empty twin,
or a task's scene for a rehearsal in simulation), so the episode record is
written exactly as on the robot.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from zsip.robot.base import Failure
from zsip.robot.planner import time_parameterise
from zsip.sim.world import HOME_FINGER, HOME_JOINTS, World


def make_twin(joints=None) -> World:
    """An empty lab table (table, marker, cam2 post) with the arm at ``joints`` (default: home)."""
    world = World([])
    world.set_arm(HOME_JOINTS if joints is None else joints, HOME_FINGER)
    return world


class MotionError(Exception):
    """A command the arm (or the twin) did not complete: ``failure``, ``reason``, ``touched``.

    Not a :class:`~zsip.errors.ZsipError`: the robot adapter turns it into a failed
    :class:`~zsip.robot.base.MotionResult`; it never leaves the adapter.
    """

    def __init__(self, failure: Failure, reason: str, touched: tuple[str, ...] = ()):
        super().__init__(reason)
        self.failure, self.reason, self.touched = failure, reason, tuple(touched)


@dataclass(frozen=True)
class LineCommand:
    """A straight TCP line: the target pose (what the arm is sent) and its IK samples (what the twin runs).

    ``stop_force``: the motion stops when the external force at the hand
    passes it (N); ``guard``: that stop is the goal (a guarded descent onto a
    surface), not a failure.
    """

    T_target: np.ndarray
    joints: np.ndarray  # N x 7, from the start
    length_m: float
    speed: float
    stop_force: float | None = None
    guard: bool = False


@dataclass(frozen=True)
class LineOutcome:
    stopped: bool = False  # the force condition ended it early
    force: float = 0.0  # the force that stopped it (N), where known


@dataclass(frozen=True)
class GraspOutcome:
    width: float  # opening between the fingers after closing (m)
    ok: bool  # the gripper reports it finished the grasp command


class TwinBackend:
    """Runs commands on a MuJoCo world with the simulated Panda's servos (``--dry-run``).

    Forces are the contact forces between the robot (and what it holds) and
    anything else, from MuJoCo's contact solver.
    """

    kind = "twin"

    def __init__(self, world: World, acceleration_fraction: float = 0.3):
        from zsip.robot.mujoco_robot import MujocoRobot  # the servo loop and gripper of the simulated Panda

        self.world = world
        self.sim = MujocoRobot(world)
        self.acceleration_fraction = acceleration_fraction
        self.commands: list[dict] = []  # what was sent, for the record and the tests

    def joints(self) -> np.ndarray:
        return self.world.arm_joints

    def gripper_width(self) -> float:
        return float(self.world.data.qpos[self.world.finger_qadr].sum())

    def move_joints(self, path: np.ndarray, velocity_fraction: float) -> None:
        self.commands.append({"kind": "joints", "n": len(path), "velocity_fraction": velocity_fraction})
        refs = time_parameterise(np.asarray(path, float), self.world.model.opt.timestep, velocity_fraction,
                                 min(self.acceleration_fraction, 1.0))
        err = self.sim._follow(refs)
        if err > 0.02:
            failure, reason = self.sim._stopped(f"the arm stopped {err:.3f} rad from its goal")
            raise MotionError(failure, reason, tuple(t for _, t in self.sim.contacts_now()))

    def _force(self) -> float:
        """Sum of the normal contact forces between the robot (or what it holds) and anything else (N)."""
        m, d = self.world.model, self.world.data
        robot = self.sim._robot_bodies
        held = m.body(self.sim.held).id if self.sim.held is not None else -1
        f6 = np.zeros(6)
        total = 0.0
        for i in range(d.ncon):
            c = d.contact[i]
            b1, b2 = int(m.geom_bodyid[c.geom1]), int(m.geom_bodyid[c.geom2])
            mover1, mover2 = b1 in robot or b1 == held, b2 in robot or b2 == held
            if mover1 != mover2:
                mujoco.mj_contactForce(m, d, i, f6)
                total += abs(float(f6[0]))
        return total

    def move_line(self, line: LineCommand) -> LineOutcome:
        self.commands.append({"kind": "line", "target": line.T_target[:3, 3].tolist(), "speed": line.speed,
                              "stop_force": line.stop_force, "guard": line.guard})
        q = np.asarray(line.joints, float)
        dt = self.world.model.opt.timestep
        n = max(1, len(q) - 1)
        seg_steps = max(1, int(round(line.length_m / n / line.speed / dt)))
        refs = np.array([a + (b - a) * k / seg_steps for a, b in zip(q[:-1], q[1:]) for k in range(1, seg_steps + 1)]
                        or [q[-1]])
        fired = {"stopped": False, "force": 0.0}
        recent: list[float] = []

        def stop() -> bool:
            if line.stop_force is None:
                return False
            if line.guard:
                touching = any(t != self.sim.held for p, t in self.sim.contacts_now()
                               if p.startswith("held") or p.endswith("finger"))
                if touching:
                    fired["stopped"], fired["force"] = True, self._force()
                return touching
            recent.append(self._force())
            del recent[:-3]
            if len(recent) == 3 and min(recent) > line.stop_force:  # three checks in a row: sustained, not a spike
                fired["stopped"], fired["force"] = True, min(recent)
                return True
            return False

        err = self.sim._follow(refs, settle_s=0.3, stop=stop)
        if fired["stopped"]:
            return LineOutcome(True, fired["force"])
        if err > 0.02:
            failure, reason = self.sim._stopped(f"the arm was stopped {err:.3f} rad short of the line's end")
            raise MotionError(failure, reason, tuple(t for _, t in self.sim.contacts_now()))
        return LineOutcome(False)

    def gripper_open(self, width: float | None = None) -> None:
        self.commands.append({"kind": "gripper_open"})
        self.sim._gripper(close=False)
        self.sim.held = None

    def gripper_grasp(self, force: float, speed: float) -> GraspOutcome:
        self.commands.append({"kind": "gripper_grasp", "force": force, "speed": speed})
        width = self.sim._gripper(close=True)
        self.sim.held = self.sim._held_body()
        return GraspOutcome(width, True)

    def gripper_close(self) -> None:
        self.commands.append({"kind": "gripper_close"})
        self.sim._gripper(close=True)

    def stop(self) -> None:
        self.world.data.ctrl[:7] = self.world.arm_joints

    def recover(self) -> None:
        pass

    def close(self) -> None:
        pass

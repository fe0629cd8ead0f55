"""Free-space motion: OMPL (RRTConnect) in the Panda's joint space, checked against MuJoCo's collision detection.

A state is valid when no robot geom comes within ``clearance`` of the table,
the set-up or any object — except the object in the hand, which moves with
the hand (its pose follows the TCP in every checked state) and may touch the
fingers. Paths are shortcut by OMPL's simplifier and then densely re-checked
at the validity resolution, and finally time-parameterised by :mod:`ruckig`
within scaled Franka joint velocity, acceleration and jerk limits.
"""

from __future__ import annotations

import threading
import time
import zlib
from dataclasses import dataclass

import mujoco
import numpy as np

from zsip.extras import require
from zsip.robot.kinematics import ARM_LOWER, ARM_UPPER

# Franka Emika Panda joint limits (datasheet)
VEL_LIMITS = np.array([2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61])
ACC_LIMITS = np.array([15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0])
JERK_LIMITS = np.array([7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0])


@dataclass
class Plan:
    ok: bool
    waypoints: np.ndarray  # N x 7 joint positions
    reason: str = ""
    planning_s: float = 0.0
    contacts: tuple = ()  # (geom, geom, distance) of a start or goal in collision: what it would touch


class CollisionChecker:
    """Collision queries on the world's model with a private state (the live simulation's state is never touched).

    During a query the robot geoms carry a collision margin of ``clearance``,
    so MuJoCo reports near misses as contacts with a positive distance; a
    query then keeps those closer than the clearance it asks for. The margins
    are the live model's own again as the query returns: the checker shares
    the model (a copy would hold a second set of the arm's meshes, 40 MB an
    in-flight episode), and queries run on the thread that steps it.
    """

    def __init__(self, model: mujoco.MjModel, arm_qadr: np.ndarray, clearance: float):
        # the live model itself, not a copy (40 MB an episode: the arm's meshes): the clearance margins are
        # put on it only for the instant of a query (:meth:`contacts`), on the thread that also steps it
        self.model = model
        m = self.model
        self.data = mujoco.MjData(m)
        self._margin = np.zeros(m.ngeom)  # the margins a query uses
        self._live = np.zeros(m.ngeom)  # the live model's, kept aside during a query
        self.arm_qadr = arm_qadr
        self.clearance = clearance
        names = [m.body(b).name for b in range(m.nbody)]
        self.robot_geom = np.array([names[b].startswith("panda/") for b in m.geom_bodyid])
        self.finger_geom = np.array([names[b] in ("panda/left_finger", "panda/right_finger", "panda/hand")
                                     for b in m.geom_bodyid])
        self.movable_object = np.array([m.body_jntnum[b] > 0 for b in m.geom_bodyid]) & ~self.robot_geom
        self.hand_body = m.body("panda/hand").id
        self.held: tuple[int, int, np.ndarray] | None = None  # (body id, qpos adr, T_hand_obj)
        self.held_geom = np.zeros(m.ngeom, bool)
        self._set_margins()
        self.checks = 0

    def _set_margins(self) -> None:
        self._margin[:] = 0.0
        self._margin[self.robot_geom | self.held_geom] = max(self.clearance, 0.0)

    def sync(self, qpos: np.ndarray) -> None:
        """Take the live world's configuration (objects where they are now)."""
        self.data.qpos[:] = qpos
        self.data.qvel[:] = 0.0

    def hold(self, body: str | None, T_hand_obj: np.ndarray | None = None) -> None:
        """Declare the object in the hand (moved with the hand in each checked state) or none."""
        if body is None:
            self.held = None
            self.held_geom[:] = False
        else:
            bid = self.model.body(body).id
            jnt = self.model.body_jntadr[bid]
            self.held = (bid, int(self.model.jnt_qposadr[jnt]), np.asarray(T_hand_obj, float))
            self.held_geom = self.model.geom_bodyid == bid
        self._set_margins()

    def contacts(self, q, static_only: bool = False, clearance: float | None = None) -> list[tuple[str, str, float]]:
        """Robot (and held-object) contacts closer than ``clearance`` at arm joints ``q``: (geom, geom, distance).

        ``static_only`` ignores movable objects (a push or a grasp is meant to touch them).
        """
        m, d = self.model, self.data
        clearance = self.clearance if clearance is None else clearance
        d.qpos[self.arm_qadr] = q
        mujoco.mj_kinematics(m, d)
        if self.held is not None:
            bid, adr, T = self.held
            T_obj = np.eye(4)
            T_obj[:3, :3] = d.xmat[self.hand_body].reshape(3, 3)
            T_obj[:3, 3] = d.xpos[self.hand_body]
            T_obj = T_obj @ T
            quat = np.zeros(4)  # MuJoCo's own conversion: this runs per checked state, ~100x cheaper than scipy's
            mujoco.mju_mat2Quat(quat, T_obj[:3, :3].ravel())
            d.qpos[adr : adr + 3] = T_obj[:3, 3]
            d.qpos[adr + 3 : adr + 7] = quat
            mujoco.mj_kinematics(m, d)
        np.copyto(self._live, m.geom_margin)  # no allocation: a plan makes thousands of queries
        m.geom_margin[:] = self._margin
        try:
            mujoco.mj_collision(m, d)
        finally:  # the live simulation steps with its own margins
            m.geom_margin[:] = self._live
        self.checks += 1
        if d.ncon == 0:
            return []
        g = d.contact.geom[: d.ncon]
        dist = d.contact.dist[: d.ncon]
        g1, g2 = g[:, 0], g[:, 1]
        mover = self.robot_geom | self.held_geom
        bad = (mover[g1] | mover[g2]) & (dist < clearance)
        held_finger = (self.held_geom[g1] & self.finger_geom[g2]) | (self.held_geom[g2] & self.finger_geom[g1])
        self_touch = self.robot_geom[g1] & self.robot_geom[g2] & (dist > -1e-4)  # fingers meeting, grazing links
        bad &= ~held_finger & ~self_touch
        if static_only:
            other = np.where(mover[g1], g2, g1)
            bad &= ~self.movable_object[other]
        return [(self._name(int(a)), self._name(int(b)), float(x)) for a, b, x in zip(g1[bad], g2[bad], dist[bad])]

    def _name(self, geom: int) -> str:
        """A geom's name, or its body's where it has none (Menagerie's link meshes are unnamed)."""
        m = self.model
        return m.geom(geom).name or m.body(int(m.geom_bodyid[geom])).name

    def valid(self, q) -> bool:
        return not self.contacts(q)


class JointPlanner:
    """RRTConnect in joint space with MuJoCo collision checking; returns simplified, re-checked waypoints."""

    def __init__(self, checker: CollisionChecker, resolution: float = 0.001, timeout_s: float = 2.0):
        self.checker = checker
        self.resolution = resolution
        self.timeout_s = timeout_s
        require("ompl")  # a missing OMPL names the extra to install
        from ompl import base as ob
        from ompl import geometric as og
        from ompl import util as ou

        ou.setLogLevel(ou.LogLevel.LOG_NONE)  # failures are reported as results, not log lines
        _seed_ompl(ou)
        self.ob, self.og, self._ou = ob, og, ou
        space = ob.RealVectorStateSpace(7)
        bounds = ob.RealVectorBounds(7)
        for i in range(7):
            bounds.setLow(i, float(ARM_LOWER[i] + 0.002))  # IK keeps 5 mrad from the limits
            bounds.setHigh(i, float(ARM_UPPER[i] - 0.002))
        space.setBounds(bounds)
        self.space = space

    def _state(self, q):
        s = self.space.allocState()
        for i in range(7):
            s[i] = float(q[i])
        return s

    def plan(self, q_start, q_goal) -> Plan:
        t0 = time.perf_counter()
        checker = self.checker
        start_hits = checker.contacts(q_start, clearance=0.0)
        if start_hits:
            return Plan(False, np.empty((0, 7)), "the start configuration is in collision: " + _names(start_hits),
                        contacts=tuple(start_hits))
        goal_hits = checker.contacts(q_goal)
        if goal_hits:
            return Plan(False, np.empty((0, 7)), "the goal configuration is in collision: " + _names(goal_hits),
                        contacts=tuple(goal_hits))
        if self._segment_free(q_start, q_goal):
            return Plan(True, np.array([q_start, q_goal]), planning_s=time.perf_counter() - t0)
        with _OMPL_LOCK:  # OMPL's seed stream is the process's: one planning problem at a time draws from it
            return self._sample_path(q_start, q_goal, t0)

    def _sample_path(self, q_start, q_goal, t0: float) -> Plan:
        checker = self.checker
        _seed_problem(self._ou, q_start, q_goal)
        ss = self.og.SimpleSetup(self.space)
        start_free = not checker.contacts(q_start)

        def valid(state) -> bool:
            q = [state[i] for i in range(7)]
            if not start_free and np.abs(np.subtract(q, q_start)).max() < 0.05:
                return not checker.contacts(q, clearance=0.0)  # leaving a tight start (next to an object)
            return checker.valid(q)

        ss.setStateValidityChecker(valid)
        si = ss.getSpaceInformation()
        si.setStateValidityCheckingResolution(self.resolution)
        ss.setStartAndGoalStates(self._state(q_start), self._state(q_goal))
        ss.setPlanner(self.og.RRTConnect(si))
        solved = ss.solve(self.timeout_s)
        if not solved or not ss.haveExactSolutionPath():
            return Plan(False, np.empty((0, 7)), f"no collision-free path found within {self.timeout_s:.1f} s",
                        time.perf_counter() - t0)
        ss.simplifySolution(0.5)
        path = ss.getSolutionPath()
        pts = np.array([[path.getState(k)[i] for i in range(7)] for k in range(path.getStateCount())])
        pts[0], pts[-1] = q_start, q_goal
        return Plan(True, pts, planning_s=time.perf_counter() - t0)

    def _segment_free(self, a, b) -> bool:
        span = np.linalg.norm(ARM_UPPER - ARM_LOWER)
        n = max(2, int(np.ceil(np.linalg.norm(np.subtract(b, a)) / (self.resolution * span))))
        for s in np.linspace(0.0, 1.0, n):
            if not self.checker.valid(np.asarray(a) + s * (np.asarray(b) - np.asarray(a))):
                return False
        return True


_SEEDED = False


def _seed_ompl(ou, seed: int = 20261214) -> None:
    """Seed OMPL's random stream once per process, before its first planner exists (each problem then
    reseeds it from itself: :func:`_seed_problem`)."""
    global _SEEDED
    if not _SEEDED:
        ou.RNG.setSeed(seed)
        _SEEDED = True


#: held while a problem is seeded and sampled: episodes in flight on several threads plan one at a time
_OMPL_LOCK = threading.Lock()


def _seed_problem(ou, q_start, q_goal) -> None:
    """Seed OMPL's stream from the problem itself, so its path is the same whatever was planned before it
    in this process (an in-flight sibling's problems, a worker's earlier episodes): a rerun of an episode,
    alone or beside others, samples the same paths. Every random stream of the planner (its sampler, the
    path simplifier) is drawn from that seed under :data:`_OMPL_LOCK`."""
    key = np.round(np.concatenate([np.asarray(q_start, float), np.asarray(q_goal, float)]), 6).tobytes()
    ou.RNG.setSeed(zlib.crc32(key) % 2_000_000_000 + 1)  # OMPL takes no 0


def _names(contacts) -> str:
    pairs = sorted({f"{a or 'geom'} / {b or 'geom'}" for a, b, _ in contacts})
    return ", ".join(pairs[:3])


def time_parameterise(waypoints: np.ndarray, dt: float, velocity_scale: float, acceleration_scale: float):
    """Joint references every ``dt`` s through ``waypoints`` (stopping at each), within the scaled limits.

    Each segment is a time-optimal, jerk-limited, synchronised ruckig
    trajectory from rest to rest, so a straight joint-space segment stays
    (nearly) straight and every limit holds.
    """
    ruckig = require("ruckig")
    otg = ruckig.Ruckig(7)
    inp = ruckig.InputParameter(7)
    inp.max_velocity = list(VEL_LIMITS * velocity_scale)
    inp.max_acceleration = list(ACC_LIMITS * acceleration_scale)
    inp.max_jerk = list(JERK_LIMITS * acceleration_scale)
    inp.synchronization = ruckig.Synchronization.Phase
    out = [np.asarray(waypoints[0], float)]
    for a, b in zip(waypoints[:-1], waypoints[1:]):
        if np.allclose(a, b, atol=1e-6):
            continue
        inp.current_position, inp.current_velocity, inp.current_acceleration = list(a), [0.0] * 7, [0.0] * 7
        inp.target_position, inp.target_velocity, inp.target_acceleration = list(b), [0.0] * 7, [0.0] * 7
        traj = ruckig.Trajectory(7)
        result = otg.calculate(inp, traj)
        if result not in (ruckig.Result.Working, ruckig.Result.Finished):
            inp.synchronization = ruckig.Synchronization.Time  # phase sync can be infeasible; time sync is not
            otg.calculate(inp, traj)
            inp.synchronization = ruckig.Synchronization.Phase
        for t in np.arange(dt, traj.duration + dt / 2, dt):
            out.append(np.asarray(traj.at_time(min(t, traj.duration))[0]))
    return np.array(out)

"""A real Franka Panda behind the :class:`~zsip.robot.base.Robot` protocol, through ``franky-control`` (libfranka).

Every primitive is the simulated Panda's sequence (:mod:`zsip.robot.mujoco_robot`),
built from three kinds of command:

* **joint paths** — planned with OMPL in the digital twin (:mod:`zsip.robot.twin`:
  the MuJoCo table with the arm at the *measured* joint state) and sent as a
  franky ``JointWaypointMotion`` (rest to rest at each waypoint, at
  ``joint_speed_fraction`` of the joint velocity limits);
* **straight lines** — pushes, approaches, retreats, guarded descents: the
  line is IK-sampled every 5 mm in the twin (reach, wrist flips, contact with
  the table and the set-up) and sent as one franky ``CartesianMotion`` to the
  end pose (ruckig in Cartesian space: a straight line at the commanded
  speed), with a reaction that stops it when the external force at the hand
  passes a threshold (a guarded descent stops on touching; a push stops,
  and fails as ``BLOCKED``, when the object will not move);
* **gripper** commands — ``move`` to open, ``grasp`` with a speed and a
  force; a grasp counts when the fingers stop more than ``min_grasp_width``
  apart (closing on nothing brings them together), and again after lifting
  (a slipped object lets them close).

Before a command is sent, :class:`~zsip.robot.safety.SafetyGuard` checks it
(workspace box, table-height floor, speed and force limits, well-formed
targets): a refusal is a failed result (``OUT_OF_BOUNDS``) naming the limit
and the excess, and nothing moves. The first command waits for the
operator's confirmation (``confirm``; ``--yes`` skips it). ``Ctrl-C`` during a
motion stops the arm (``robot.stop()`` / ``gripper.stop()``) before the
``KeyboardInterrupt`` goes on.

libfranka's errors become the package's typed failures
(:func:`failure_from_exception`): a collision reflex (``cartesian_reflex``,
``joint_reflex``) is ``BLOCKED``, a virtual wall or joint limit is
``OUT_OF_BOUNDS``, self-collision avoidance is ``COLLISION``, the rest
``EXECUTION_FAILED``; after a reflex the robot's automatic error recovery is
called so the next command can run. A lost network connection raises
:class:`FrankaConnectionError` (nothing further could work).

Frames: the zsip base frame is the robot's (``link0``), and the TCP is
libfranka's default end-effector frame with the Franka Hand (the flange
turned -45 degrees about z, 10.34 cm out), which is the twin's ``panda/tcp``
site (checked against the Panda's published DH parameters by the tests).
Keep Desk's end-effector settings at the Franka Hand's defaults.
"""

from __future__ import annotations

import logging
import re
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import mujoco
import numpy as np

from zsip.errors import ZsipError
from zsip.extras import require
from zsip.robot.base import Failure, MotionResult, SafetyLimits
from zsip.robot.kinematics import PandaIK, closest_equivalent_yaw, pose_matrix, top_down
from zsip.robot.mujoco_robot import (APPROACH, LINE_STEP, MOVE_SPEED, PLACE_SPEED, PUSH_SPEED, aim_point,
                                     camera_candidates)
from zsip.robot.planner import CollisionChecker, JointPlanner
from zsip.robot.safety import MotionLimits, Refusal, SafetyGuard
from zsip.robot.twin import GraspOutcome, LineCommand, LineOutcome, MotionError, make_twin
from zsip.sim.poses import axis_angle, rotation_between
from zsip.sim.world import CAM2_HOLD_POINT, CAM2_POS, HOME_JOINTS, World
from zsip.types import Observation, Pose

log = logging.getLogger(__name__)

#: the Panda's Cartesian translation velocity limit (m/s): franky's relative dynamics factor scales it
FRANKA_MAX_TCP_SPEED = 1.7
#: the Franka Hand's largest opening (m)
HAND_MAX_WIDTH = 0.08


class FrankaConnectionError(ZsipError):
    """The robot cannot be reached, or the connection was lost (libfranka's ``NetworkException``)."""


class NotEnabled(ZsipError):
    """The operator did not confirm the first motion: nothing moved."""


# ------------------------------------------------------------------ libfranka errors -> typed failures
#: libfranka error names (``franka::Errors``) -> the failure they are
ERROR_FAILURES: dict[str, Failure] = {
    "cartesian_reflex": Failure.BLOCKED,
    "joint_reflex": Failure.BLOCKED,
    "force_control_safety_violation": Failure.BLOCKED,
    "tau_j_range_violation": Failure.BLOCKED,
    "self_collision_avoidance_violation": Failure.COLLISION,
    "cartesian_position_limits_violation": Failure.OUT_OF_BOUNDS,
    "joint_position_limits_violation": Failure.OUT_OF_BOUNDS,
    "joint_motion_generator_position_limits_violation": Failure.OUT_OF_BOUNDS,
    "cartesian_motion_generator_joint_position_limits_violation": Failure.OUT_OF_BOUNDS,
    "cartesian_motion_generator_elbow_limit_violation": Failure.UNREACHABLE,
    "cartesian_motion_generator_start_elbow_invalid": Failure.UNREACHABLE,
    "cartesian_spline_motion_generator_violation": Failure.UNREACHABLE,
    "joint_via_motion_generator_planning_joint_limit_violation": Failure.UNREACHABLE,
}
#: what each kind of stop means, in words the model is told
ERROR_WORDS = {
    Failure.BLOCKED: "the arm's collision reflex stopped it: it pressed against something harder than the force limit",
    Failure.COLLISION: "the robot's self-collision avoidance stopped the motion",
    Failure.OUT_OF_BOUNDS: "the motion ran into a joint limit or one of the robot's virtual walls",
    Failure.UNREACHABLE: "the robot's motion generator could not follow the path within its joint limits",
    Failure.EXECUTION_FAILED: "the robot aborted the motion",
}
_NAMES = re.compile(r"\b([a-z]+(?:_[a-z0-9]+)+)\b")


def failure_from_exception(exc: BaseException) -> tuple[Failure, str, tuple[str, ...]]:
    """(failure, reason, touched) of a libfranka / franky exception, by the error names in its message.

    A ``ControlException``'s message lists the ``franka::Errors`` that were
    set (``motion aborted by reflex! ["cartesian_reflex"]``); the worst named
    one decides (a reflex before a limit before the rest). A gripper error is
    ``GRASP_FAILED``; anything unnamed is ``EXECUTION_FAILED``.
    """
    text = str(exc)
    kind = type(exc).__name__
    if kind == "GripperException":
        return Failure.GRASP_FAILED, f"the gripper reported an error: {text}", ()
    names = [n for n in _NAMES.findall(text) if n in ERROR_FAILURES]
    order = (Failure.BLOCKED, Failure.COLLISION, Failure.OUT_OF_BOUNDS, Failure.UNREACHABLE)
    failure = next((f for f in order if any(ERROR_FAILURES[n] is f for n in names)), Failure.EXECUTION_FAILED)
    said = ", ".join(names) if names else text.strip().splitlines()[0] if text.strip() else kind
    reason = f"{ERROR_WORDS[failure]} (libfranka: {said})"
    touched = ("an unseen obstacle",) if failure is Failure.BLOCKED else ()
    return failure, reason, touched


# ------------------------------------------------------------------ franky commands, built without a robot
def dynamics(franky, velocity: float, acceleration: float | None = None):
    """A franky ``RelativeDynamicsFactor`` (velocity, acceleration, jerk all in (0, 1])."""
    v = float(np.clip(velocity, 1e-4, 1.0))
    a = float(np.clip(acceleration if acceleration is not None else v, 1e-4, 1.0))
    return franky.RelativeDynamicsFactor(v, a, a)


def joint_motion(path, velocity_fraction: float, franky=None):
    """A ``JointWaypointMotion`` through the path's waypoints after its start (rest to rest at each)."""
    franky = franky or require("franky")
    path = np.asarray(path, float)
    points = path[1:] if len(path) > 1 else path
    return franky.JointWaypointMotion([franky.JointWaypoint(np.asarray(q, float)) for q in points],
                                      relative_dynamics_factor=dynamics(franky, velocity_fraction))


def line_motion(T_target: np.ndarray, speed: float, stop_force: float | None = None, franky=None):
    """A straight ``CartesianMotion`` to the absolute pose ``T_target`` at ``speed`` (m/s); with ``stop_force``
    a reaction stops it when the external force at the hand passes that many newtons.

    Returns ``(motion, fired)``: ``fired`` is a list the reaction appends to when it stops the motion.
    """
    franky = franky or require("franky")
    factor = dynamics(franky, speed / FRANKA_MAX_TCP_SPEED, min(1.0, 2 * speed / FRANKA_MAX_TCP_SPEED))
    motion = franky.CartesianMotion(franky.Affine(np.asarray(T_target, float)), franky.ReferenceType.Absolute,
                                    relative_dynamics_factor=factor)
    fired: list[float] = []
    if stop_force is not None:
        M = franky.Measure
        force = (M.FORCE_X ** 2 + M.FORCE_Y ** 2 + M.FORCE_Z ** 2) > float(stop_force) ** 2
        reaction = franky.CartesianPoseReaction(force, franky.CartesianStopMotion())
        reaction.register_callback(lambda *args: fired.append(float(stop_force)))
        motion.add_reaction(reaction)
    return motion, fired


# ------------------------------------------------------------------ backends
class Backend(Protocol):
    """What :class:`FrankaRobot` sends commands to: the arm through franky, or the twin (``--dry-run``)."""

    kind: str

    def joints(self) -> np.ndarray: ...

    def gripper_width(self) -> float: ...

    def move_joints(self, path: np.ndarray, velocity_fraction: float) -> None: ...

    def move_line(self, line: LineCommand) -> LineOutcome: ...

    def gripper_open(self, width: float | None = None) -> None: ...

    def gripper_close(self) -> None: ...

    def gripper_grasp(self, force: float, speed: float) -> GraspOutcome: ...

    def stop(self) -> None: ...

    def close(self) -> None: ...


class FrankyBackend:
    """The real arm and hand through franky (libfranka inside the wheel).

    ``robot``/``gripper`` may be given (already connected objects with
    franky's interface); otherwise they are connected to ``ip``. The robot's
    own collision reflexes are set from ``limits`` (``max_contact_force``
    plus a margin: the reactions stop motions first, the reflex is the backstop).
    """

    kind = "franky"

    def __init__(self, ip: str | None = None, limits: MotionLimits | None = None, *, robot=None, gripper=None,
                 poll_s: float = 0.05, gripper_speed: float = 0.05):
        self.franky = franky = require("franky")
        self.limits = limits or MotionLimits()
        self.poll_s, self.gripper_speed = poll_s, gripper_speed
        self.ip = ip
        try:
            self.robot = robot if robot is not None else franky.Robot(ip)
            self.gripper = gripper if gripper is not None else franky.Gripper(ip)
        except franky.NetworkException as exc:
            raise FrankaConnectionError(f"cannot reach the Franka at {ip}: {exc} (is FCI enabled in Desk, the "
                                        "brakes open, and this computer on the robot's network?)") from exc
        except franky.IncompatibleVersionException as exc:
            raise FrankaConnectionError(f"the Franka at {ip} runs a system version this libfranka cannot talk to: "
                                        f"{exc}") from exc
        if robot is None:
            backstop = self.limits.max_contact_force + 15.0
            self.robot.set_collision_behavior([25.0] * 7, [backstop] * 6)  # joint torques (Nm), wrench (N, Nm)
            self.robot.relative_dynamics_factor = 1.0  # every motion carries its own (checked) factor
            self.robot.recover_from_errors()

    # ------------------------------------------------------------ state
    def joints(self) -> np.ndarray:
        return np.asarray(self.robot.current_joint_positions, float)

    def gripper_width(self) -> float:
        return float(self.gripper.width)

    # ------------------------------------------------------------ running a motion
    def _run(self, motion) -> None:
        """Send ``motion`` and wait for it; Ctrl-C stops the arm; libfranka's errors become :class:`MotionError`."""
        franky = self.franky
        try:
            self.robot.move(motion, asynchronous=True)
            while not self.robot.join_motion(self.poll_s):
                pass
        except KeyboardInterrupt:
            self.stop()
            raise
        except franky.NetworkException as exc:
            raise FrankaConnectionError(f"lost the connection to the Franka at {self.ip}: {exc}") from exc
        except (franky.ControlException, franky.CommandException, franky.Exception) as exc:
            failure, reason, touched = failure_from_exception(exc)
            self.recover()
            raise MotionError(failure, reason, touched) from exc

    def _wait(self, future, what: str) -> bool:
        try:
            while not future.wait(self.poll_s):
                pass
            return bool(future.get())
        except KeyboardInterrupt:
            self.gripper.stop()
            raise
        except Exception as exc:  # GripperException, CommandException
            if type(exc).__name__ == "NetworkException":
                raise FrankaConnectionError(f"lost the connection to the Franka Hand at {self.ip}: {exc}") from exc
            failure, reason, touched = failure_from_exception(exc)
            raise MotionError(failure, f"{what}: {reason}", touched) from exc

    def move_joints(self, path: np.ndarray, velocity_fraction: float) -> None:
        self._run(joint_motion(path, velocity_fraction, self.franky))

    def move_line(self, line: LineCommand) -> LineOutcome:
        motion, fired = line_motion(line.T_target, line.speed, line.stop_force, self.franky)
        self._run(motion)
        return LineOutcome(bool(fired), fired[0] if fired else 0.0)

    def gripper_open(self, width: float | None = None) -> None:
        self._wait(self.gripper.move_async(HAND_MAX_WIDTH if width is None else width, self.gripper_speed),
                   "opening the gripper")

    def gripper_close(self) -> None:
        self._wait(self.gripper.move_async(0.0, self.gripper_speed), "closing the gripper")

    def gripper_grasp(self, force: float, speed: float) -> GraspOutcome:
        # an unknown width: any stop between 0 and the full opening completes the command; the width tells
        ok = self._wait(self.gripper.grasp_async(0.0, speed, force, 0.005, HAND_MAX_WIDTH), "grasping")
        return GraspOutcome(self.gripper_width(), ok)

    def stop(self) -> None:
        try:
            self.robot.stop()
        finally:
            log.warning("Franka stopped (Ctrl-C)")

    def recover(self) -> None:
        try:
            self.robot.recover_from_errors()
        except Exception as exc:  # the next command reports what is still wrong
            log.warning("automatic error recovery failed: %s", exc)

    def close(self) -> None:
        pass


# ------------------------------------------------------------------ the robot
@dataclass
class FrankaConfig:
    """How the real arm moves (each speed and force is checked against :class:`MotionLimits` before it is sent)."""

    home_joints: tuple[float, ...] = HOME_JOINTS
    joint_speed_fraction: float = 0.15
    push_speed: float = PUSH_SPEED
    move_speed: float = MOVE_SPEED
    place_speed: float = PLACE_SPEED
    push_force: float = 20.0  # N at which a push is stopped (the object will not move)
    grasp_force: float = 20.0  # N
    grasp_speed: float = 0.05  # m/s of the fingers
    min_grasp_width: float = 0.002  # m: fingers closer than this closed on nothing
    cam2_hold_point: tuple[float, float, float] = CAM2_HOLD_POINT  # where a lifted object is shown to cam2
    cam2_position: tuple[float, float, float] = CAM2_POS  # cam2's optical centre (from its calibration)
    planning_timeout_s: float = 2.0
    path_sample_rad: float = 0.05  # joint paths are checked every this far (largest joint step)


def _fmt(p) -> str:
    return "(" + ", ".join(f"{v:.3f}" for v in p) + ")"


@dataclass
class _Step:
    """One primitive being run: its bookkeeping."""

    action: str
    t0: float = field(default_factory=time.monotonic)
    s0: float = 0.0


class FrankaRobot:
    """A :class:`~zsip.robot.base.Robot` on a Franka Panda (or, with a :class:`~zsip.robot.twin.TwinBackend`, its twin).

    Args:
        backend: a :class:`FrankyBackend` (the arm) or a :class:`~zsip.robot.twin.TwinBackend` (dry run).
        camera: the wrist camera (a :class:`~zsip.perception.camera.Camera`: ``capture()``, ``capture_detail()``).
        cam2: the fixed camera lifted objects are shown to, or None.
        T_tcp_cam: the wrist camera's mount (hand-eye calibration); default: the twin's cam1 mount.
        twin: the planning twin (default: :func:`~zsip.robot.twin.make_twin`).
        confirm: asked once before the first command is sent (``confirm(message) -> bool``); None: no question.
    """

    def __init__(self, backend: Backend, camera=None, cam2=None, *, T_tcp_cam: np.ndarray | None = None,
                 config: FrankaConfig | None = None, limits: SafetyLimits | None = None,
                 motion_limits: MotionLimits | None = None, twin: World | None = None,
                 confirm: Callable[[str], bool] | None = None, name: str = "franka"):
        self.backend, self.camera, self.cam2 = backend, camera, cam2
        self.config = config or FrankaConfig()
        self.limits = limits or SafetyLimits()
        self.guard = SafetyGuard(self.limits, motion_limits or MotionLimits())
        self.twin = twin or make_twin(backend.joints())
        self.model = self.twin.model
        self._fk = mujoco.MjData(self.model)
        self._tcp = self.model.site("panda/tcp").id
        self.ik = PandaIK()
        self.checker = CollisionChecker(self.model, self.twin.arm_qadr, self.limits.clearance)
        self.planner = JointPlanner(self.checker, timeout_s=self.config.planning_timeout_s)
        self.T_tcp_cam = self._twin_mount() if T_tcp_cam is None else np.asarray(T_tcp_cam, float)
        self.confirm = confirm
        self.enabled = confirm is None
        self.name = name
        self._path = 0.0
        self.held = False
        self.log: list[dict] = []  # every command sent (kind, the checked target), for the episode record
        self._sync()

    # ------------------------------------------------------------ state
    def _sync(self) -> np.ndarray:
        """The twin at the measured joint state."""
        q = np.asarray(self.backend.joints(), float)
        self.twin.set_arm(q)
        return q

    def _twin_mount(self) -> np.ndarray:
        return np.linalg.inv(self.tcp_pose_at(self.twin.arm_joints)) @ self.twin.camera_info("cam1").T_base_cam

    def tcp_pose_at(self, q) -> np.ndarray:
        """The TCP's base-frame pose at arm joints ``q`` (the twin's forward kinematics)."""
        d = self._fk
        d.qpos[self.twin.arm_qadr] = q
        mujoco.mj_kinematics(self.model, d)
        return pose_matrix(d.site_xpos[self._tcp].copy(), d.site_xmat[self._tcp].reshape(3, 3).copy())

    def tcp_pose(self) -> np.ndarray:
        """The TCP's pose now (measured joints, twin kinematics)."""
        return self.tcp_pose_at(self.backend.joints())

    @property
    def ee_position(self) -> tuple[float, float, float]:
        return tuple(float(v) for v in self.tcp_pose()[:3, 3])

    @property
    def path_length(self) -> float:
        """Metres the TCP travelled along the commands sent (the paper's TL)."""
        return self._path

    def observe(self, with_cam2: bool = False, detail: bool = False) -> Observation:
        q = self._sync()
        if self.camera is None:
            raise ZsipError("this Franka has no wrist camera: give one (--camera realsense:SERIAL)")
        cam2 = self.cam2.capture() if with_cam2 and self.cam2 is not None else None
        return Observation(self.camera.capture(), cam2, tuple(float(v) for v in q),
                           self.camera.capture_detail() if detail else None)

    # ------------------------------------------------------------ sending, checked
    def _enable(self, what: str) -> None:
        if self.enabled:
            return
        msg = (f"The robot ({self.name}, {self.backend.kind}) is about to make its first motion: {what}. "
               "Keep the external enabling / emergency-stop device in hand. Move?")
        if not self.confirm(msg):
            raise NotEnabled("the first motion was not confirmed; nothing moved (pass --yes to skip the question)")
        self.enabled = True

    def _sample(self, path: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Joint samples along a path (largest joint step ``path_sample_rad``) and their TCP positions."""
        qs = [path[0]]
        for a, b in zip(path[:-1], path[1:]):
            n = max(1, int(np.ceil(np.abs(b - a).max() / self.config.path_sample_rad)))
            qs += [a + (b - a) * k / n for k in range(1, n + 1)]
        qs = np.array(qs)
        return qs, np.array([self.tcp_pose_at(q)[:3, 3] for q in qs])

    def _send_joints(self, path: np.ndarray, what: str, min_height: float | None = None) -> None:
        path = np.asarray(path, float)
        for q in path:
            self.guard.joints(q, what)
        frac = self.guard.joint_speed(self.config.joint_speed_fraction, what)
        _, pts = self._sample(path)
        self.guard.path(pts, what, min_height)
        self._enable(f"{what} (a joint path of {len(path)} waypoints at {frac:.0%} of the joint speed limits)")
        self.log.append({"kind": "joints", "what": what, "waypoints": len(path), "velocity_fraction": frac})
        self.backend.move_joints(path, frac)
        self._path += float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())

    def _gripper(self, kind: str, *args):
        """A gripper command (``open``, ``close``, ``grasp``), confirmed like any first motion and logged."""
        if kind == "grasp":
            self.guard.grasp_force(args[0], "grasp")
        self._enable(f"gripper {kind}")
        self.log.append({"kind": f"gripper_{kind}", **({"force": args[0], "speed": args[1]} if args else {})})
        return getattr(self.backend, f"gripper_{kind}")(*args)

    def _send_line(self, line: LineCommand, what: str, min_height: float | None = None) -> LineOutcome:
        self.guard.transform(line.T_target, what)
        self.guard.tcp_speed(line.speed, what)
        if line.stop_force is not None:
            self.guard.contact_force(line.stop_force, what)
        pts = np.array([self.tcp_pose_at(q)[:3, 3] for q in line.joints])
        self.guard.path(pts, what, min_height)
        self._enable(f"{what} (a straight line of {line.length_m * 100:.0f} cm at {line.speed * 100:.0f} cm/s)")
        self.log.append({"kind": "line", "what": what, "target": line.T_target[:3, 3].round(4).tolist(),
                         "speed": line.speed, "stop_force": line.stop_force, "guard": line.guard})
        start = self.tcp_pose()[:3, 3]
        out = self.backend.move_line(line)
        self._path += float(np.linalg.norm(self.tcp_pose()[:3, 3] - start))
        return out

    # ------------------------------------------------------------ planning in the twin
    def _ik(self, T: np.ndarray, seed=None):
        return self.ik.solve(T, self.twin.arm_joints if seed is None else seed, restarts=(HOME_JOINTS,))

    def _goto(self, q_goal, what: str) -> None:
        """Plan (OMPL, in the twin at the measured state) and send a free-space motion to joints ``q_goal``."""
        q = self._sync()
        q_goal = self.guard.joints(q_goal, what)
        if np.abs(q - q_goal).max() < 1e-3:
            return
        self.checker.sync(self.twin.data.qpos)
        plan = self.planner.plan(q, q_goal)
        if not plan.ok:
            raise MotionError(Failure.PLANNING_FAILED, plan.reason)
        self._send_joints(plan.waypoints, what)

    def _goto_pose(self, pos, R, what: str) -> None:
        self.guard.point(pos, what)
        res = self._ik(pose_matrix(pos, R))
        if not res.ok:
            raise MotionError(Failure.UNREACHABLE, f"no joint solution puts the hand at {_fmt(pos)} (best "
                              f"{res.position_error * 1000:.0f} mm, {res.angle_error_deg:.0f} deg off)")
        self._goto(res.q, what)

    def _line(self, p_to, R, speed: float, what: str, stop_force: float | None = None, guard: bool = False,
              min_height: float | None = None) -> LineOutcome:
        """A straight TCP line from where it is to ``p_to`` (orientation ``R``), IK-checked every 5 mm in the twin."""
        q = self._sync()
        p_to = self.guard.vector(p_to, what)
        self.guard.point(p_to, what, min_height)
        p_from = self.tcp_pose_at(q)[:3, 3]
        dist = float(np.linalg.norm(p_to - p_from))
        n = max(1, int(np.ceil(dist / LINE_STEP)))
        joints = [q]
        self.checker.sync(self.twin.data.qpos)
        for s in np.linspace(0, 1, n + 1)[1:]:
            p = p_from + s * (p_to - p_from)
            res = self.ik.solve(pose_matrix(p, R), joints[-1])
            if not res.ok:
                raise MotionError(Failure.UNREACHABLE, f"the straight line to {_fmt(p_to)} leaves the arm's reach "
                                  f"at {_fmt(p)}")
            if np.abs(res.q - joints[-1]).max() > 0.3:
                raise MotionError(Failure.UNREACHABLE, f"the straight line to {_fmt(p_to)} needs a wrist flip at "
                                  f"{_fmt(p)}")
            hits = self.checker.contacts(res.q, static_only=True, clearance=-0.0005)
            if hits:
                raise MotionError(Failure.COLLISION, f"the straight line to {_fmt(p_to)} would hit "
                                  f"{hits[0][1] or hits[0][0]}", (hits[0][1] or hits[0][0],))
            joints.append(res.q)
        return self._send_line(LineCommand(pose_matrix(p_to, R), np.array(joints), dist, speed, stop_force, guard),
                               what, min_height)

    # ------------------------------------------------------------ running a primitive
    def _run(self, action: str, body: Callable[[_Step], dict | None]) -> MotionResult:
        """Run ``body``; a refusal, a twin-planning failure or an arm error becomes a failed result."""
        step = _Step(action, s0=self._path)
        try:
            extra = body(step) or {}
        except Refusal as exc:
            return self._result(step, Failure.OUT_OF_BOUNDS, str(exc), details={"refused": exc.to_dict()})
        except MotionError as exc:
            self._after_failure()
            return self._result(step, exc.failure, exc.reason, touched=exc.touched)
        return self._result(step, **extra)

    def _after_failure(self) -> None:
        """After a failed command: come up clear of what was touched, if the hand is low (best effort, checked)."""
        try:
            T = self.tcp_pose()
            if T[2, 3] < APPROACH:
                self._line(T[:3, 3] + [0, 0, APPROACH / 2], T[:3, :3], self.config.move_speed, "retreat")
        except (Refusal, MotionError) as exc:
            log.warning("could not retreat after a failure: %s", exc)

    def _result(self, step: _Step, failure: Failure | None = None, reason: str = "", *, touched=(), end_point=None,
                cam2=None, details=None) -> MotionResult:
        return MotionResult(ok=failure is None, action=step.action, failure=failure, reason=reason,
                            path_length_m=self._path - step.s0, duration_s=time.monotonic() - step.t0,
                            end_point=end_point, cam2=cam2, details=details or {}, touched=tuple(touched))

    # ------------------------------------------------------------ primitives
    def home(self) -> MotionResult:
        def body(step):
            if not self.held:
                self._gripper("open")
            T = self.tcp_pose()
            if T[2, 3] < APPROACH:
                self._line(T[:3, 3] + [0, 0, APPROACH], T[:3, :3], self.config.move_speed, "home (coming up first)")
            self._goto(np.asarray(self.config.home_joints, float), "home")
            return {"end_point": self.ee_position}

        return self._run("home", body)

    def move_tcp(self, position, yaw: float = 0.0) -> MotionResult:
        """Planned free-space motion of the TCP to ``position``, pointing down, closing axis at ``yaw``."""
        def body(step):
            self._goto_pose(self.guard.vector(position, "move_tcp"), top_down(closest_equivalent_yaw(yaw)), "move_tcp")
            return {"end_point": self.ee_position}

        return self._run("move_tcp", body)

    def move_line(self, position, speed: float | None = None) -> MotionResult:
        """Straight-line TCP motion to ``position`` keeping the current orientation, at ``speed`` (checked)."""
        def body(step):
            self._line(position, self.tcp_pose()[:3, :3], self.config.move_speed if speed is None else speed,
                       "move_line")
            return {"end_point": self.ee_position}

        return self._run("move_line", body)

    def move_camera(self, pose: Pose, look_at=None) -> MotionResult:
        """Put the wrist camera's optical frame at ``pose`` (through ``T_tcp_cam``), sliding along its axis or leaning
        the view towards the vertical about the aimed point (``look_at``) where the pose itself is out of reach
        (as :meth:`zsip.robot.mujoco_robot.MujocoRobot.move_camera`)."""
        def body(step):
            T = self.guard.transform(pose.matrix(), "move_camera")
            aim = aim_point(T) if look_at is None else self.guard.vector(look_at, "move_camera look_at")
            first: MotionError | Refusal | None = None
            for tilt, slide, pos, R_cv in camera_candidates(T, aim):
                Tc = T.copy()
                Tc[:3, :3], Tc[:3, 3] = R_cv, pos
                T_tcp = Tc @ np.linalg.inv(self.T_tcp_cam)
                try:
                    if Tc[2, 3] < 0.10:
                        raise Refusal("move_camera", "camera height", Tc[2, 3], 0.10, "m", "below the camera's floor")
                    self.guard.point(Tc[:3, 3], "move_camera (camera position)")
                    self._goto_pose(T_tcp[:3, 3], T_tcp[:3, :3], "move_camera")
                except (MotionError, Refusal) as exc:
                    first = first or exc
                    if isinstance(exc, MotionError) and exc.failure not in (Failure.UNREACHABLE,):
                        raise
                    continue
                got = self.tcp_pose() @ self.T_tcp_cam
                return {"end_point": tuple(float(v) for v in got[:3, 3]), "details": {"slid_m": round(float(slide), 3),
                                                                             "tilt_deg": round(float(tilt), 1)}}
            raise first

        return self._run("move_camera", body)

    def push(self, start, end, via=()) -> MotionResult:
        """Closed fingers from ``start`` (through each ``via`` point) to ``end`` in straight lines at ``start``'s
        height (stopped at ``push_force``)."""
        cfg = self.config

        def body(step):
            s = self.guard.vector(start, "push start")
            e = self.guard.vector(end, "push end")
            e = np.array([e[0], e[1], s[2]])
            mids = [np.array([*self.guard.vector(p, "push via")[:2], s[2]]) for p in via]
            self.guard.point(s, "push start")
            for m in mids:
                self.guard.point(m, "push via")
            self.guard.point(e, "push end")
            legs = [(b - a)[:2] for a, b in zip([s, *mids], [*mids, e])]
            length = sum(float(np.linalg.norm(v)) for v in legs)
            if length < 0.01:
                raise Refusal("push", "push length", length, 0.01, "m", "shorter than 1 cm")
            d = next((v for v in reversed(legs) if np.linalg.norm(v) >= 1e-3), legs[-1])
            R = top_down(closest_equivalent_yaw(np.arctan2(d[1], d[0]) + np.pi / 2))
            self._gripper("close")
            self._goto_pose(s + [0, 0, APPROACH], R, "push approach")
            down = self._line(s, R, cfg.move_speed, "push descent", stop_force=self.guard.motion.guard_force,
                              guard=True)
            if down.stopped:
                raise MotionError(Failure.BLOCKED, f"the fingers touched something on the way down to {_fmt(s)}, "
                                  f"before the push began ({down.force:.0f} N)", ("something below the start",))
            for m in mids:
                across = self._line(m, R, cfg.push_speed, "push", stop_force=cfg.push_force)
                if across.stopped:
                    break
            else:
                across = self._line(e, R, cfg.push_speed, "push", stop_force=cfg.push_force)
            end_point = self.ee_position
            if across.stopped:
                raise MotionError(Failure.BLOCKED, f"the push was stopped at {_fmt(end_point)}: the contact force "
                                  f"passed {cfg.push_force:.0f} N (the object would not move)", ("the pushed object",))
            self._line(e + [0, 0, APPROACH], R, cfg.move_speed, "push retreat")
            return {"end_point": end_point}

        return self._run("push", body)

    def _grasp(self, grasp, yaw: float, what: str) -> tuple[np.ndarray, float]:
        """Open, approach, descend (guarded), grasp, check, lift and check again; returns (hand rotation, grasp z)."""
        cfg = self.config
        floor = self.limits.min_grasp_tcp_height
        g = self.guard.vector(grasp, f"{what} grasp point")
        g[2] = max(g[2], floor)
        self.guard.point(g, f"{what} grasp point", min_height=floor)
        self.guard.grasp_force(cfg.grasp_force, what)
        R = top_down(closest_equivalent_yaw(float(yaw)))
        self._gripper("open")
        self._goto_pose(g + [0, 0, APPROACH], R, f"{what} approach")
        down = self._line(g, R, cfg.move_speed, f"{what} descent", stop_force=self.guard.motion.guard_force,
                          guard=True, min_height=floor)
        at = self.tcp_pose()[:3, 3]
        if down.stopped and at[2] > g[2] + 0.01:
            self._line(g + [0, 0, APPROACH], R, cfg.move_speed, f"{what} retreat")
            raise MotionError(Failure.BLOCKED, f"the fingers were stopped {100 * (at[2] - g[2]):.0f} cm above the "
                              f"grasp point {_fmt(g)} ({down.force:.0f} N)", ("something above the grasp point",))
        got = self._gripper("grasp", cfg.grasp_force, cfg.grasp_speed)
        if got.width < cfg.min_grasp_width:
            self._gripper("open")
            self._line(g + [0, 0, APPROACH], R, cfg.move_speed, f"{what} retreat")
            raise MotionError(Failure.GRASP_FAILED, f"the fingers closed on nothing at {_fmt(g)} "
                              f"({got.width * 1000:.1f} mm apart)")
        self.held = True
        self._line(g + [0, 0, APPROACH], R, cfg.move_speed, f"{what} lift")
        if self.backend.gripper_width() < cfg.min_grasp_width:
            self.held = False
            self._gripper("open")
            raise MotionError(Failure.GRASP_FAILED, "the object slipped out of the fingers while lifting")
        return R, float(g[2])

    def _put_down(self, xy, surface_z: float, R, z_grasp: float, what: str) -> None:
        """Guarded descent at ``xy`` until what the hand holds touches a surface (or the grasp floor), then release."""
        cfg = self.config
        floor = max(surface_z, 0.0) + self.limits.min_grasp_tcp_height
        here = self.tcp_pose()[:3, 3]
        near = np.array([xy[0], xy[1], max(surface_z + z_grasp + 0.015, floor)])
        touched = False
        if here[2] > near[2] + 0.002:
            touched = self._line(near, R, cfg.move_speed, f"{what} descent", stop_force=self.guard.motion.guard_force,
                                 guard=True, min_height=floor).stopped
        if not touched:
            self._line(np.array([xy[0], xy[1], floor]), R, cfg.place_speed, f"{what} set-down",
                       stop_force=self.guard.motion.guard_force, guard=True, min_height=floor)
        self._gripper("open")
        self.held = False
        self._line(self.tcp_pose()[:3, 3] + [0, 0, APPROACH], R, cfg.move_speed, f"{what} retreat")

    def pick_and_place(self, grasp, yaw: float, place) -> MotionResult:
        def body(step):
            p = self.guard.vector(place, "place point")
            R, z_grasp = self._grasp(grasp, yaw, "pick")
            hover = p + [0, 0, z_grasp + APPROACH]
            try:
                self.guard.point(hover, "place hover")
                self.guard.point(p + [0, 0, self.limits.min_grasp_tcp_height], "place point",
                                 min_height=self.limits.min_grasp_tcp_height)
                self._goto_pose(hover, R, "carry")
            except (Refusal, MotionError):
                self._put_down(self.tcp_pose()[:2, 3], 0.0, R, z_grasp, "put back")
                raise
            self._put_down(p[:2], p[2], R, z_grasp, "place")
            return {"end_point": self.ee_position}

        return self._run("pick_and_place", body)

    def lift_to_camera(self, grasp, yaw: float) -> MotionResult:
        """Grasp, turn the face that was down towards cam2 at its hold point, take cam2's image, put it back."""
        cfg = self.config

        def body(step):
            if self.cam2 is None:
                raise MotionError(Failure.EXECUTION_FAILED, "no cam2 is configured (give --cam2 realsense:SERIAL "
                                  "or cameras.cam2 in lab.yaml), so there is nothing to show the object to")
            R, z_grasp = self._grasp(grasp, yaw, "lift")
            spot = self.tcp_pose()[:3, 3]
            d = np.subtract(cfg.cam2_position, cfg.cam2_hold_point)
            d /= np.linalg.norm(d)
            R_turn = rotation_between(np.array([0.0, 0.0, -1.0]), d)
            err: Exception | None = None
            for flip in (0.0, np.pi):  # face upright first; upside down if the wrist cannot
                try:
                    self._goto_pose(np.asarray(cfg.cam2_hold_point, float), axis_angle(d, flip) @ R_turn @ R,
                                    "hold up to cam2")
                    err = None
                    break
                except (MotionError, Refusal) as exc:
                    err = exc
            cam2 = None
            if err is None:
                time.sleep(0.3 if self.backend.kind == "franky" else 0.0)  # let it hang still for the picture
                cam2 = self.cam2.capture()
            self._goto_pose(spot, R, "back from cam2")
            self._put_down(spot[:2], 0.0, R, z_grasp, "put back")
            if err is not None:
                raise err
            return {"end_point": tuple(float(v) for v in cfg.cam2_hold_point), "cam2": cam2}

        return self._run("lift_to_camera", body)

    def close(self) -> None:
        for cam in (self.camera, self.cam2):
            if cam is not None:
                cam.close()
        self.backend.close()

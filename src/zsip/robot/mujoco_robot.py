"""The simulated Panda doing what the real one does: planned motions, straight pushes, real grasps.

Nothing is teleported or welded: the arm moves only through its position
servos following time-parameterised joint references, objects move only
through contact and friction, and a grasp holds only if the fingers squeeze
it. The primitives:

* ``move_camera(pose, look_at)`` — IK on the cam1 frame, a planned free-space
  motion; where the pose is out of reach, the camera slides along its axis
  or leans towards the vertical about the point it looks at.
* ``push(start, end)`` — fingers closed, planned to 8 cm above ``start``,
  straight down (guarded: where the fingers land on an object the camera did
  not see there, they come up and down again further back along the line),
  a straight line to ``end`` at constant height (IK every 5 mm, the role
  Pilz LIN plays in the paper), straight up.
* ``pick_and_place(grasp, yaw, place)`` — top-down grasp (approach, close,
  check that something is between the fingers, lift and check it came up
  without turning in the fingers),
  planned transfer with the object in hand, a guarded descent (straight down
  until the object touches the surface, as a real arm's contact reflex
  stops it), release, retreat. A grasp may go as low as
  ``SafetyLimits.min_grasp_tcp_height`` (the fingertips 0.5 mm above the
  table, which they may touch), so thin objects are gripped from their foot;
  the put-down needs no knowledge of where the object's bottom is.
* ``lift_to_camera(grasp, yaw)`` — the same grasp, then the object is carried
  to cam2's hold point with the face that was down turned towards cam2; the
  image is taken while it is held; the object is then put back where it was
  (the same guarded descent).

Every free-space motion is planned with OMPL against MuJoCo collision
checking; every straight motion is checked against the table and set-up,
and starts from a posture from which IK can follow it (by the base, where
the folded arm's joints 1 and 3 line up, a large joint step that keeps the
hand on the line is a posture change, taken slowly, not a wrist flip).
A failure names its cause (``Failure``) and, where the arm was stopped by
contact, what it ran into (``MotionResult.touched``, from the contact data:
``BLOCKED``); a camera move also checks that the optical axis passes within
2 cm of where the pose aims it.
"""

from __future__ import annotations

from collections.abc import Callable

import mujoco
import numpy as np

from zsip.robot.base import Failure, MotionResult, SafetyLimits
from zsip.robot.kinematics import PandaIK, closest_equivalent_yaw, pose_matrix, top_down
from zsip.robot.planner import CollisionChecker, JointPlanner, time_parameterise
from zsip.sim.poses import CV_TO_MJ, angle_between, axis_angle, rotation_between
from zsip.sim.world import CAM2_HOLD_POINT, CAM2_POS, HOME_JOINTS, World
from zsip.types import Observation, Pose

APPROACH = 0.08  # height of approach and retreat above a push or grasp point (m)
#: by the base the folded arm cannot hold the hand that high: the approach heights tried, highest first (a grasp
#: needs LIFT_CHECK and more)
APPROACHES = (APPROACH, 0.05, 0.03)
LINE_STEP = 0.005  # IK waypoint spacing on straight lines (m)
PUSH_SPEED = 0.05  # m/s
MOVE_SPEED = 0.10  # m/s for approach and retreat lines
PLACE_SPEED = 0.04  # m/s for the last, guarded centimetres of a put-down
LIFT_CHECK = 0.04  # an object counts as lifted once it has risen this far (m)
#: a grasp fails when the object turns this far in the fingers as it is lifted (its weight held off its middle; a wrist
#: F/T sensor sees the torque): to be put down where it was meant to go (the sweep: up to 24 degrees it still was),
#: to be shown to cam2 (up to 41 degrees it still was; a mug by its handle turns 55 and more, and falls)
TURN_MAX_DEG = {"place": 30.0, "show": 45.0}
AXIS_MISS_M = 0.02  # a camera move fails when its optical axis passes further than this from its aim
#: where a camera pose is out of reach, the camera slides along its optical axis by these (m, + nearer the scene)
CAMERA_SLIDES_M = (0.0, 0.10, 0.20, -0.10)
CAMERA_MIN_RANGE_M = 0.20  # never slid nearer than this to what it looks at (a RealSense's near range)
#: where no slide reaches, the view leans towards the vertical about its aimed point: these fractions of its tilt
CAMERA_TILTS = (1.0, 0.75, 0.5, 0.25, 0.0)
#: a large joint step on a straight line is a posture change, not a wrist flip, where the hand stays this near the line
ON_LINE_M = 0.004
ON_LINE_DEG = 1.5
#: where the closed fingers land on an object on their way down to a push's start (P was on unseen ground: beyond
#: the image's edge, where the target runs on out of view, or under an overhang), they come up and down again this
#: much further back along the line, up to PUSH_BACKOFFS times (3 cm: as far as perception slides P back)
PUSH_BACKOFF_M = 0.01
PUSH_BACKOFFS = 3
LANDED_M = 0.002  # a guarded descent stopped higher than this above its goal landed on something
JOINT_SPEED = 2.175  # rad/s, the Panda's slowest joint limit; straight lines keep under it x velocity_scale
#: further postures the straight lines are traced back from, at their far end (:meth:`MujocoRobot._approach`)
_POSTURE_SEEDS = (HOME_JOINTS, (0.0, -0.6, 0.0, -2.9, 0.0, 2.4, 0.785))


class MujocoRobot:
    """A :class:`~zsip.robot.base.Robot` on a :class:`~zsip.sim.world.World`.

    ``on_step`` (optional) is called every physics step with the world, e.g.
    to record an animation.
    """

    def __init__(self, world: World, limits: SafetyLimits | None = None, planning_timeout_s: float = 2.0,
                 on_step: Callable[[World], None] | None = None):
        self.world = world
        self.model, self.data = world.model, world.data
        self.limits = limits or SafetyLimits()
        self.ik = PandaIK()
        self.checker = CollisionChecker(self.model, world.arm_qadr, self.limits.clearance)
        self.planner = JointPlanner(self.checker, timeout_s=planning_timeout_s)
        self.on_step = on_step
        self._tcp = self.model.site("panda/tcp").id
        self._cam = self.model.site("panda/cam1_site").id
        self._fingers = {self.model.body("panda/left_finger").id, self.model.body("panda/right_finger").id}
        self._robot_bodies = {b for b in range(self.model.nbody) if self.model.body(b).name.startswith("panda/")}
        self._touched: tuple[str, ...] = ()  # what the first failure of the running primitive touched
        self._finger_qadr = world.finger_qadr
        self._path = 0.0
        self._last_tcp = self.data.site_xpos[self._tcp].copy()
        self.held: str | None = None
        self.planning_times: list[float] = []

    # ----------------------------------------------------------------- state
    @property
    def ee_position(self) -> tuple[float, float, float]:
        return tuple(float(v) for v in self.data.site_xpos[self._tcp])

    @property
    def path_length(self) -> float:
        """Metres the TCP has travelled since this robot was made (the paper's TL)."""
        return self._path

    def tcp_pose(self) -> np.ndarray:
        return pose_matrix(self.data.site_xpos[self._tcp], self.data.site_xmat[self._tcp].reshape(3, 3))

    def observe(self, with_cam2: bool = False, detail: bool = False) -> Observation:
        world = self.world
        return Observation(world.render("cam1"), world.render("cam2", depth=False) if with_cam2 else None,
                           tuple(float(v) for v in world.arm_joints),
                           world.render("cam1", scale=world.config.detail_scale) if detail else None)

    # ----------------------------------------------------------------- low level
    def _step(self, n: int = 1) -> None:
        for _ in range(n):
            mujoco.mj_step(self.model, self.data)
            p = self.data.site_xpos[self._tcp]
            self._path += float(np.linalg.norm(p - self._last_tcp))
            self._last_tcp = p.copy()
            if self.on_step is not None:
                self.on_step(self.world)

    def _follow(self, refs: np.ndarray, settle_s: float = 0.6, stop: Callable[[], bool] | None = None) -> float:
        """Track joint references (one per physics step), then let the servos settle; returns the final error.

        ``stop`` (checked every 4 steps) ends the motion early where the arm
        is (a guarded move); the error is then 0.
        """
        for k, q in enumerate(refs):
            self.data.ctrl[:7] = q
            self._step()
            if stop is not None and k % 4 == 3 and stop():
                self.data.ctrl[:7] = self.world.arm_joints
                self._step(int(0.05 / self.model.opt.timestep))
                return 0.0
        goal = refs[-1]
        for _ in range(int(settle_s / self.model.opt.timestep)):
            err = float(np.abs(self.world.arm_joints - goal).max())
            if err < 1e-3 and np.abs(self.data.qvel[:7]).max() < 1e-2:
                break
            self._step()
        return float(np.abs(self.world.arm_joints - goal).max())

    def _gripper(self, close: bool) -> float:
        """Open or close the fingers and wait until they stop; returns the opening between them (m)."""
        self.data.ctrl[7] = 0.0 if close else 255.0
        steps = int(0.15 / self.model.opt.timestep)
        self._step(steps)
        for _ in range(int(1.2 / self.model.opt.timestep)):
            if np.abs(self.data.qvel[self.model.jnt_dofadr[self.model.joint("panda/finger_joint1").id]]) < 1e-3:
                break
            self._step()
        return float(self.data.qpos[self._finger_qadr].sum())

    def _ik(self, T: np.ndarray, site: str = "tcp"):
        return self.ik.solve(T, self.world.arm_joints, site=site, restarts=(HOME_JOINTS,))

    def _goto(self, q_goal) -> tuple[Failure | None, str]:
        """Planned, collision-checked free-space motion to joints ``q_goal``."""
        self.checker.sync(self.data.qpos)
        plan = self.planner.plan(self.world.arm_joints, np.asarray(q_goal))
        self.planning_times.append(plan.planning_s)
        if not plan.ok:
            self._note(self._geom_things(plan.contacts))
            return Failure.PLANNING_FAILED, plan.reason
        refs = time_parameterise(plan.waypoints, self.model.opt.timestep, self.limits.velocity_scale,
                                 self.limits.acceleration_scale)
        err = self._follow(refs)
        if err > 0.02:
            return self._stopped(f"the arm stopped {err:.3f} rad from its goal")
        return None, ""

    def _goto_pose(self, pos, R, site: str = "tcp") -> tuple[Failure | None, str]:
        res = self._ik(pose_matrix(pos, R), site)
        if not res.ok:
            return Failure.UNREACHABLE, (f"no joint solution puts the {'camera' if site != 'tcp' else 'hand'} at "
                                         f"{_fmt(pos)} (best {res.position_error * 1000:.0f} mm, "
                                         f"{res.angle_error_deg:.0f} deg off)")
        return self._goto(res.q)

    def _line(self, p_to, R, speed: float, stop: Callable[[], bool] | None = None) -> tuple[Failure | None, str]:
        """Straight TCP motion from where it is to ``p_to`` with orientation ``R``: IK every 5 mm, checked.

        ``stop``: a guarded move, ended early when it returns True (see :meth:`_follow`).
        """
        p_from = self.data.site_xpos[self._tcp].copy()
        dist = float(np.linalg.norm(np.subtract(p_to, p_from)))
        n = max(1, int(np.ceil(dist / LINE_STEP)))
        q = self.world.arm_joints
        joints = [q]
        self.checker.sync(self.data.qpos)
        prev = p_from
        for s in np.linspace(0, 1, n + 1)[1:]:
            p = p_from + s * (np.asarray(p_to) - p_from)
            res = self.ik.solve(pose_matrix(p, R), q)
            if not res.ok:
                return Failure.UNREACHABLE, f"the straight line to {_fmt(p_to)} leaves the arm's reach at {_fmt(p)}"
            if not self._step_ok(q, res.q, prev, p, R):
                return Failure.UNREACHABLE, f"the straight line to {_fmt(p_to)} needs a wrist flip at {_fmt(p)}"
            hits = self.checker.contacts(res.q, static_only=True, clearance=-0.0005)
            if stop is not None and self.held is not None:  # a guarded put-down is meant to bring it onto a surface
                hits = [h for h in hits if self.held not in (self._geom_body(h[0]), self._geom_body(h[1]))]
            if hits:
                things = self._geom_things(hits)
                self._note(things)
                parts = " and ".join(sorted({n.removeprefix("panda/") for h in hits for n in h[:2]}))
                return Failure.COLLISION, (f"the straight line to {_fmt(p_to)} would hit "
                                           f"{', '.join(things) or f'the arm itself ({parts})'}")
            q, prev = res.q, p
            joints.append(q)
        # each 5 mm at ``speed``, or slower where the joints move more (a posture change about a singularity)
        dt = self.model.opt.timestep
        qdot = JOINT_SPEED * self.limits.velocity_scale
        refs = []
        for a, b in zip(joints[:-1], joints[1:]):
            steps = max(1, int(round(dist / n / speed / dt)), int(np.ceil(np.abs(b - a).max() / qdot / dt)))
            refs += [a + (b - a) * k / steps for k in range(1, steps + 1)]
        err = self._follow(np.array(refs), settle_s=0.3, stop=stop)
        if err > 0.02:
            return self._stopped(f"the arm was stopped {err:.3f} rad short on the line to {_fmt(p_to)}")
        return None, ""

    def _step_ok(self, qa, qb, pa, pb, R) -> bool:
        """Whether the joints may go from ``qa`` (TCP at ``pa``) to ``qb`` (at ``pb``) in one waypoint step.

        A small step always may. A large one (joints 1 and 3 swinging together
        where joint 2 is near zero and they line up: the folded arm near its
        base) may where the hand stays on the line meanwhile: every posture
        between the two keeps the TCP within :data:`ON_LINE_M` of the line and
        its orientation within :data:`ON_LINE_DEG` of ``R``. Otherwise it is a
        wrist flip, which would swing the hand off the line.
        """
        if np.abs(qb - qa).max() <= 0.3:
            return True
        pa, pb = np.asarray(pa, float), np.asarray(pb, float)
        u = (pb - pa) / max(float(np.linalg.norm(pb - pa)), 1e-9)
        for t in np.linspace(0, 1, 12)[1:-1]:
            T = self.ik.fk(qa + t * (qb - qa))
            e = T[:3, 3] - pa
            if np.linalg.norm(e - (e @ u) * u) > ON_LINE_M or np.degrees(angle_between(T[:3, :3], R)) > ON_LINE_DEG:
                return False
        return True

    def _trace(self, points, R, q) -> np.ndarray | None:
        """:meth:`_line`'s waypoint IK along the straight lines through ``points`` from joints ``q`` at the first.

        Returns the joints at the last point, or None where IK loses the line,
        needs a wrist flip (:meth:`_step_ok`) or would put the arm into itself
        or the set-up. Nothing moves.
        """
        self.checker.sync(self.data.qpos)
        for a, b in zip(points[:-1], points[1:]):
            a, b = np.asarray(a, float), np.asarray(b, float)
            n = max(1, int(np.ceil(np.linalg.norm(b - a) / LINE_STEP)))
            prev = a
            for s in np.linspace(0, 1, n + 1)[1:]:
                p = a + s * (b - a)
                r = self.ik.solve(pose_matrix(p, R), q)
                if not r.ok or not self._step_ok(q, r.q, prev, p, R):
                    return None
                hits = self.checker.contacts(r.q, static_only=True, clearance=-0.0005)
                if self.held is not None:  # what it holds is set down at the end: only the arm's own contacts
                    hits = [h for h in hits if self.held not in (self._geom_body(h[0]), self._geom_body(h[1]))]
                if hits:
                    return None
                q, prev = r.q, p
        return q

    def _approach(self, points, R) -> np.ndarray | None:
        """Joints at ``points[0]`` from which the straight lines through ``points`` can be followed, or None.

        The solution nearest the arm's posture first. Near the base (the arm
        folded, its elbow at its limit) that posture may be the one from which
        the way down needs a wrist flip, while another posture of the redundant
        arm at the same hand pose goes straight down: the lines are then traced
        backwards from solutions at their far end, and the posture they arrive
        at (checked forwards again) is where the arm starts.
        """
        res = self._ik(pose_matrix(points[0], R))
        if res.ok and self._trace(points, R, res.q) is not None:
            return res.q
        back = list(points)[::-1]
        for seed in _POSTURE_SEEDS:
            end = self.ik.solve(pose_matrix(back[0], R), seed)
            if not end.ok:
                continue
            q0 = self._trace(back, R, end.q)
            if q0 is not None and self._trace(points, R, q0) is not None:
                return q0
        return None

    # ----------------------------------------------------------------- contacts, for causes
    def _thing(self, body: int, geom: int) -> str:
        """What a body is called in a cause: an object's name, or the fixed geom's (``table``, ``cam2_post``)."""
        m = self.model
        root = int(m.body_rootid[body])
        if root == 0:
            return m.geom(geom).name or "the set-up"
        return m.body(root).name

    def _part(self, body: int) -> str:
        if self.held is not None and body == self.model.body(self.held).id:
            return f"held {self.held}"
        return self.model.body(body).name.removeprefix("panda/").replace("_", " ")

    def _robot_contacts(self):
        """(robot or held body, other body, the other's geom, contact) for every contact of the robot, or of
        what it holds, with anything else now."""
        m, d = self.model, self.data
        held = m.body(self.held).id if self.held is not None else -1
        for c in d.contact[: d.ncon]:
            b1, b2 = int(m.geom_bodyid[c.geom1]), int(m.geom_bodyid[c.geom2])
            mover1, mover2 = b1 in self._robot_bodies or b1 == held, b2 in self._robot_bodies or b2 == held
            if mover1 == mover2:
                continue  # robot with itself or with what it holds, or two things neither of which is the robot
            yield (b1, b2, c.geom2, c) if mover1 else (b2, b1, c.geom1, c)

    def contacts_now(self) -> list[tuple[str, str]]:
        """(robot part, thing) for every contact of the robot, or of what it holds, with anything else now."""
        out = []
        for mover, other, geom, _ in self._robot_contacts():
            pair = (self._part(mover), self._thing(other, geom))
            if pair not in out:
                out.append(pair)
        return out

    def _geom_body(self, geom: str) -> str:
        """The body of a geom named in a planner contact (which names a body where its geom has no name)."""
        try:
            return self.model.body(int(self.model.geom_bodyid[self.model.geom(geom).id])).name
        except KeyError:
            try:
                return self.model.body(geom).name
            except KeyError:
                return ""

    def _geom_things(self, contacts) -> tuple[str, ...]:
        """The things (not robot parts) named in planner contacts ``(geom, geom, distance)``."""
        out: list[str] = []
        m = self.model
        for a, b, _ in contacts:
            for name in (a, b):
                try:
                    g = m.geom(name).id
                    body = int(m.geom_bodyid[g])
                except KeyError:
                    try:  # the planner names a body where its geom has no name
                        body = m.body(name).id
                    except KeyError:
                        continue
                    g = int(m.body_geomadr[body])
                if body in self._robot_bodies:
                    continue
                thing = self._thing(body, g)
                if thing not in out:
                    out.append(thing)
        return tuple(out)

    def _note(self, things) -> None:
        if not self._touched and things:
            self._touched = tuple(things)

    def _stopped(self, what: str) -> tuple[Failure, str]:
        """The cause of an arm that did not get where it was sent: ``BLOCKED`` by what it touches, or not."""
        pairs = [(p, t) for p, t in self.contacts_now()]
        if not pairs:
            return Failure.EXECUTION_FAILED, f"{what}, touching nothing"
        self._note(dict.fromkeys(t for _, t in pairs))
        said = "; ".join(f"the {p} ran into {t}" for p, t in pairs[:3])
        return Failure.BLOCKED, f"{what}: {said}"

    def _result(self, action: str, start_path: float, t0: float, failure=None, reason="", **kw) -> MotionResult:
        touched, self._touched = (self._touched if failure is not None else ()), ()
        return MotionResult(ok=failure is None, action=action, failure=failure, reason=reason,
                            path_length_m=self._path - start_path, duration_s=self.data.time - t0,
                            touched=tuple(touched), **kw)

    def _held_body(self) -> str | None:
        """The object touching both fingers, if any."""
        m, d = self.model, self.data
        touching: dict[int, set[int]] = {}
        for c in d.contact[: d.ncon]:
            b1, b2 = int(m.geom_bodyid[c.geom1]), int(m.geom_bodyid[c.geom2])
            for finger, other in ((b1, b2), (b2, b1)):
                if finger in self._fingers and m.body_jntnum[other] > 0 and not m.body(other).name.startswith("panda/"):
                    touching.setdefault(other, set()).add(finger)
        both = [b for b, f in touching.items() if f == self._fingers]
        return m.body(both[0]).name if both else None

    def _bounds(self, *points, min_height: float | None = None) -> str | None:
        for p in points:
            why = self.limits.check(p, min_height)
            if why:
                return why
        return None

    # ----------------------------------------------------------------- primitives
    def home(self) -> MotionResult:
        """Back to the home pose (gripper opened unless holding something)."""
        t0, s0 = self.data.time, self._path
        if self.held is None:
            self._gripper(close=False)
        if np.abs(self.world.arm_joints - HOME_JOINTS).max() < 2e-3:
            return self._result("home", s0, t0, end_point=self.ee_position)
        tcp = self.data.site_xpos[self._tcp]
        if tcp[2] < APPROACH:  # come up first, so the planner starts clear of what was just touched
            self._line(tcp + [0, 0, APPROACH], self.tcp_pose()[:3, :3], MOVE_SPEED)
        failure, reason = self._goto(HOME_JOINTS)
        return self._result("home", s0, t0, failure, reason, end_point=self.ee_position)

    def move_tcp(self, position, yaw: float = 0.0) -> MotionResult:
        """Planned free-space motion of the TCP to ``position``, pointing down, closing axis at ``yaw``."""
        t0, s0 = self.data.time, self._path
        why = self._bounds(position)
        if why:
            return self._result("move_tcp", s0, t0, Failure.OUT_OF_BOUNDS, why)
        failure, reason = self._goto_pose(np.asarray(position, float), top_down(closest_equivalent_yaw(yaw)))
        return self._result("move_tcp", s0, t0, failure, reason, end_point=self.ee_position)

    def move_line(self, position, speed: float = MOVE_SPEED) -> MotionResult:
        """Straight-line TCP motion to ``position`` keeping the current orientation (checked, IK every 5 mm)."""
        t0, s0 = self.data.time, self._path
        why = self._bounds(position)
        if why:
            return self._result("move_line", s0, t0, Failure.OUT_OF_BOUNDS, why)
        failure, reason = self._line(np.asarray(position, float), self.tcp_pose()[:3, :3], speed)
        return self._result("move_line", s0, t0, failure, reason, end_point=self.ee_position)

    def move_camera(self, pose: Pose, look_at=None) -> MotionResult:
        """Put cam1's optical frame at ``pose`` (base frame), or as near it as the arm can while looking at the same point.

        The aimed point is ``look_at`` where given (a point on the pose's
        optical axis: the observe cube's vertex), else where the axis meets the
        table (0.5 m ahead for a pose looking above the horizon). Where the arm
        cannot put the camera exactly there (out of reach, outside the
        workspace, in collision), it slides the camera along its optical axis
        by :data:`CAMERA_SLIDES_M` (nearer first, never nearer the aimed point
        than :data:`CAMERA_MIN_RANGE_M`); where no slide works, it leans the
        view towards the vertical about the aimed point, by the fractions
        :data:`CAMERA_TILTS` of the pose's tilt (a view tilted 35 degrees
        across the far edge of the table stands beyond the arm's reach;
        20 degrees there does not). Either way the view stays centred on the
        aimed point (``details``: ``slid_m``, + nearer; ``tilt_deg`` as
        reached and ``tilt_asked_deg``). The camera must end within 1 cm and
        3 degrees of the pose it went for, with its optical axis within
        :data:`AXIS_MISS_M` of the aimed point.
        """
        t0, s0 = self.data.time, self._path
        T = pose.matrix()
        aim = aim_point(T) if look_at is None else np.asarray(look_at, float)
        first: tuple[Failure, str] | None = None
        target = None
        for tilt, slide, pos, R_cv in camera_candidates(T, aim):
            R = R_cv @ CV_TO_MJ
            why = self._bounds(pos)
            if not why and pos[2] < 0.10:
                why = f"camera target {pos[2]:.3f} m is below the 0.10 m minimum height"
            if why:
                first = first or (Failure.OUT_OF_BOUNDS, f"camera target: {why}")
                continue
            res = self._ik(pose_matrix(pos, R), "cam1_site")
            if not res.ok:
                first = first or (Failure.UNREACHABLE, (f"no joint solution puts the camera at {_fmt(pos)} (best "
                                                        f"{res.position_error * 1000:.0f} mm, "
                                                        f"{res.angle_error_deg:.0f} deg off)"))
                continue
            self.checker.sync(self.data.qpos)
            hits = self.checker.contacts(res.q)
            if hits:  # the arm would end in collision there (with itself or the set-up): a little nearer or further
                first = first or (Failure.PLANNING_FAILED, "the camera pose puts the arm in collision: "
                                  + ", ".join(sorted({h[0] for h in hits} | {h[1] for h in hits})[:4]))
                self._note(self._geom_things(hits))
                continue
            target = (tilt, slide, pos, R_cv, res.q)
            break
        if target is None:
            return self._result("move_camera", s0, t0, *first)
        tilt, slide, pos, R_cv, q = target
        failure, reason = self._goto(q)
        got = self.world.camera_info("cam1").T_base_cam
        if failure is None:
            dp = float(np.linalg.norm(got[:3, 3] - pos))
            da = float(np.degrees(angle_between(got[:3, :3], R_cv)))
            miss = _axis_miss(got, aim)
            if dp > 0.01 or da > 3.0 or miss > AXIS_MISS_M:
                failure, reason = self._stopped(f"the camera ended {dp * 1000:.0f} mm / {da:.1f} deg off "
                                                f"(its axis {miss * 1000:.0f} mm from where it was aimed)")
        return self._result("move_camera", s0, t0, failure, reason,
                            end_point=tuple(float(v) for v in got[:3, 3]),
                            details={"slid_m": round(float(slide), 3), "tilt_deg": round(float(tilt), 1),
                                     "tilt_asked_deg": round(_tilt_deg(T[:3, 2]), 1)})

    def push(self, start, end, via=()) -> MotionResult:
        """Closed fingers from ``start`` to ``end`` in a straight line at ``start``'s height.

        ``via``: points the fingers pass through on the way, at the same height (MOKA's pre-contact -> contact
        keypoint -> post-contact path); ``end`` may then equal ``start`` (in to the contact and back out).
        """
        t0, s0 = self.data.time, self._path
        start = np.asarray(start, float)
        end = np.array([end[0], end[1], start[2]], float)
        mids = [np.array([p[0], p[1], start[2]], float) for p in via]
        why = self._bounds(start, *mids, end)
        if why:
            return self._result("push", s0, t0, Failure.OUT_OF_BOUNDS, why)
        path = [start, *mids, end]
        legs = [(b - a)[:2] for a, b in zip(path[:-1], path[1:])]
        if sum(float(np.linalg.norm(v)) for v in legs) < 0.01:
            return self._result("push", s0, t0, Failure.OUT_OF_BOUNDS, "the push is shorter than 1 cm")
        d = next((v for v in reversed(legs) if np.linalg.norm(v) >= 1e-3), legs[-1])  # the leg that ends it
        first = next((v for v in legs if np.linalg.norm(v) >= 1e-3), legs[0])  # the leg that starts it
        back = np.array([*(-first / max(float(np.linalg.norm(first)), 1e-9)), 0.0])
        # closing axis across the push: the two closed fingers side by side make the widest pusher; the two
        # fingers are alike, so of the two ways round the one whose straight lines the wrist can follow is taken
        psi = closest_equivalent_yaw(np.arctan2(d[1], d[0]) + np.pi / 2)
        self._gripper(close=True)
        # the fingers come down at P; where they land on an object there (depth did not see it: P beyond the
        # image's edge where the target runs on out of view, or under an overhang: a tilted book's upper edge), a
        # real arm's contact reflex stops them: they come up and down again PUSH_BACKOFF_M further back
        landed_on: list[str] = []
        backed = 0.0
        for k in range(PUSH_BACKOFFS + 1):
            p0 = start + back * (k * PUSH_BACKOFF_M)
            if k and self._bounds(p0):
                break
            backed, path = k * PUSH_BACKOFF_M, [p0, *mids, end]
            R = top_down(psi)
            way = self._push_way(path, R) or self._push_way(path, top_down(psi + np.pi))
            q0, up, down = None, APPROACH, APPROACH
            if way is not None:
                R, q0, up, down = way
            failure, reason = self._goto(q0) if q0 is not None else self._goto_pose(p0 + [0, 0, down], R)
            if failure is None:
                failure, reason = self._line(p0, R, MOVE_SPEED, stop=self._landed)
            if failure is not None:
                return self._result("push", s0, t0, failure, reason)
            if self.data.site_xpos[self._tcp][2] <= p0[2] + LANDED_M:
                landed_on = []
                break  # down at the push's height
            landed_on += [t for t in self._landed(names=True) if t not in landed_on]
            self._line(p0 + [0, 0, down], R, MOVE_SPEED)  # up again
        if landed_on:
            self._note(landed_on)
            return self._result("push", s0, t0, Failure.BLOCKED,
                                f"the fingers came down on {' and '.join(landed_on)} at the push's start and at "
                                f"every place up to {backed:.2f} m back along the line")
        end_point = None
        steps = (*((p, PUSH_SPEED) for p in path[1:]), (end + [0, 0, up], MOVE_SPEED))
        for j, (target, speed) in enumerate(steps):
            failure, reason = self._line(target, R, speed)
            if failure is not None:  # leave upwards, clear of what was touched
                self._line(self.data.site_xpos[self._tcp] + [0, 0, APPROACH / 2], R, MOVE_SPEED)
                return self._result("push", s0, t0, failure, reason, end_point=end_point)
            if j == len(steps) - 2:  # the step that reaches ``end``
                end_point = self.ee_position
        return self._result("push", s0, t0, end_point=end_point,
                            details={"start_backed_m": round(backed, 3)} if backed else {})

    def _landed(self, names: bool = False):
        """Whether the arm rests on an object: touches one (not the table or the set-up) with a contact normal
        more than 30 deg above the horizontal (what a wrist F/T sensor feels as the hand set down on something;
        a finger brushing an object's side on the way down is not stopped). ``names``: which objects."""
        out: list[str] = []
        for _, other, geom, c in self._robot_contacts():
            if abs(c.frame[2]) < 0.5:  # a side brushed
                continue
            thing = self._thing(other, geom)
            if thing in self.world.objects and thing not in out:
                out.append(thing)
        return out if names else bool(out)

    def _push_way(self, path, R):
        """``(R, joints above the start, retreat height, approach height)`` for a push along ``path``, or None.

        The fingers come down from :data:`APPROACH` above the start and leave
        as high above the end; by the base, where the folded arm cannot hold
        the hand that high (its links would meet), from lower
        (:data:`APPROACHES`).
        """
        for down in APPROACHES:
            q0 = self._approach((path[0] + [0, 0, down], *path), R)
            if q0 is None:
                continue
            q_end = self._trace((path[0] + [0, 0, down], *path), R, q0)
            for up in APPROACHES:
                if self._trace((path[-1], path[-1] + [0, 0, up]), R, q_end) is not None:
                    return R, q0, up, down
        return None

    def _grasp(self, grasp, yaw: float, max_turn_deg: float = TURN_MAX_DEG["place"]
               ) -> tuple[Failure | None, str, np.ndarray, float]:
        """Approach, close, verify and lift; returns (failure, reason, hand rotation, TCP height at grasp).

        The TCP may go down to ``limits.min_grasp_tcp_height`` (fingertips just
        above the table); where something stops the fingers on the way down
        the cause is ``BLOCKED`` and names it.
        """
        floor = self.limits.min_grasp_tcp_height
        grasp = np.array(grasp, float)
        grasp[2] = max(grasp[2], floor)
        R = top_down(closest_equivalent_yaw(yaw))
        why = self._bounds(grasp, grasp + [0, 0, APPROACH], min_height=floor)
        if why:
            return Failure.OUT_OF_BOUNDS, why, R, grasp[2]
        self._gripper(close=False)
        first = None
        # the two fingers are alike: where the wrist cannot come down one way round, it tries the other (yaw + pi);
        # of the two, one whose straight way down (and up again) can be followed first
        ways = [closest_equivalent_yaw(yaw), closest_equivalent_yaw(yaw) + np.pi]
        starts = {ways[0]: self._approach((grasp + [0, 0, APPROACH], grasp), top_down(ways[0]))}
        if starts[ways[0]] is None:
            starts[ways[1]] = self._approach((grasp + [0, 0, APPROACH], grasp), top_down(ways[1]))
            ways.sort(key=lambda psi: starts.get(psi) is None)
        for psi in ways:
            R = top_down(psi)
            q0 = starts.get(psi)
            failure, reason = self._goto(q0) if q0 is not None else self._goto_pose(grasp + [0, 0, APPROACH], R)
            if failure is None:
                failure, reason = self._line(grasp, R, MOVE_SPEED)
                if failure is not None and failure is not Failure.UNREACHABLE:  # it came down and was stopped
                    self._line(grasp + [0, 0, APPROACH], R, MOVE_SPEED)  # back up, clear of what stopped it
                    return failure, reason, R, grasp[2]
            if failure is None:
                break
            if failure is not Failure.UNREACHABLE:
                return failure, reason, R, grasp[2]
            first = first or (failure, reason)
        else:
            return first[0], first[1], R, grasp[2]
        opening = self._gripper(close=True)
        body = self._held_body()
        if body is None or opening < 0.002:
            one = [(p, t) for p, t in self.contacts_now() if p.endswith("finger") and t != "table"]
            self._gripper(close=False)
            self._line(grasp + [0, 0, APPROACH], R, MOVE_SPEED)
            if one:
                self._note(dict.fromkeys(t for _, t in one))
                why = f"only the {one[0][0]} touched {one[0][1]} at {_fmt(grasp)}: the other closed on air"
                return Failure.GRASP_FAILED, why, R, grasp[2]
            return Failure.GRASP_FAILED, f"the fingers closed on nothing at {_fmt(grasp)}", R, grasp[2]
        z0 = float(self.data.body(body).xpos[2])
        b = self.data.body(body)
        T_obj = pose_matrix(b.xpos, b.xmat.reshape(3, 3))
        self.checker.hold(body, np.linalg.inv(self._hand_pose()) @ T_obj)
        self.held = body
        T_hand_obj = np.linalg.inv(self._hand_pose()) @ T_obj
        failure, reason = self._retreat(R, APPROACHES[:2], above=grasp)
        b = self.data.body(body)
        turned = float(np.degrees(angle_between(
            T_hand_obj[:3, :3], (np.linalg.inv(self._hand_pose()) @ pose_matrix(b.xpos, b.xmat.reshape(3, 3)))[:3, :3])))
        if failure is None and float(b.xpos[2]) - z0 < LIFT_CHECK:
            self._note((body,))
            failure, reason = Failure.GRASP_FAILED, f"{body} slipped out of the fingers while lifting"
        elif failure is None and turned > max_turn_deg:  # held off its middle, its weight turned it about the fingers
            self._note((body,))
            failure, reason = Failure.GRASP_FAILED, f"{body} turned {turned:.0f} deg in the fingers while lifting"
        if failure is not None:
            self._put_down(self.data.site_xpos[self._tcp][:2], 0.0, R, grasp[2])
            self._release()
            self._retreat(R)
        return failure, reason, R, grasp[2]

    def _retreat(self, R, heights=APPROACHES, above=None) -> tuple[Failure | None, str]:
        """Straight up to ``heights`` above ``above`` (where the hand is), as high as the arm can (by the base, lower)."""
        here = self.data.site_xpos[self._tcp].copy() if above is None else np.asarray(above, float)
        for h in heights:
            if self._trace((here, here + [0, 0, h]), R, self.world.arm_joints) is not None:
                return self._line(here + [0, 0, h], R, MOVE_SPEED)
        return self._line(here + [0, 0, heights[-1]], R, MOVE_SPEED)

    def _hand_pose(self) -> np.ndarray:
        b = self.data.body("panda/hand")
        return pose_matrix(b.xpos, b.xmat.reshape(3, 3))

    def _release(self) -> None:
        self._gripper(close=False)
        self.checker.hold(None)
        self.held = None

    def _set_down(self) -> bool:
        """Whether what the hand holds (or, holding nothing, a fingertip) now touches something else."""
        return any(t != self.held for p, t in self.contacts_now() if p.startswith("held") or p.endswith("finger"))

    def _put_down(self, xy, surface_z: float, R, z_grasp: float) -> tuple[Failure | None, str]:
        """A guarded descent at ``xy``: straight down until the held object touches what is below it.

        The hand comes down fast to 1.5 cm above where the object would touch
        a surface at ``surface_z`` had it been grasped ``z_grasp`` above its
        bottom, then slowly until contact (or the grasp floor), where it stops.
        The robot needs no knowledge of where the object's bottom really is.
        """
        floor = max(surface_z, 0.0) + self.limits.min_grasp_tcp_height
        here = self.data.site_xpos[self._tcp]
        near = np.array([xy[0], xy[1], max(surface_z + z_grasp + 0.015, floor)])
        if here[2] > near[2] + 0.002:
            failure, reason = self._line(near, R, MOVE_SPEED, stop=self._set_down)
            if failure is not None or self._set_down():
                return failure, reason
        return self._line(np.array([xy[0], xy[1], floor]), R, PLACE_SPEED, stop=self._set_down)

    def pick_and_place(self, grasp, yaw: float, place) -> MotionResult:
        """Grasp at ``grasp`` (closing axis ``yaw``) and set the object down with the grasped point over ``place``.

        ``place`` is a point of the surface to put it on (its height, the
        surface's); the object comes down on it in a guarded descent.
        """
        t0, s0 = self.data.time, self._path
        place = np.asarray(place, float)
        failure, reason, R, z_grasp = self._grasp(grasp, yaw)
        if failure is not None:
            return self._result("pick_and_place", s0, t0, failure, reason)
        body = self.held
        # carried as high above the place as it was grasped above the table, plus the approach
        hover = place + [0, 0, z_grasp + APPROACH]
        why = self._bounds(hover) or self._bounds(place + [0, 0, self.limits.min_grasp_tcp_height],
                                                  min_height=self.limits.min_grasp_tcp_height)
        if why:
            self._note((body,))
            failure, reason = Failure.OUT_OF_BOUNDS, f"place: {why}"
        else:
            low = place + [0, 0, self.limits.min_grasp_tcp_height]
            # where the wrist cannot come straight down this way round, the object turned half round about the
            # vertical; by the base, from lower down
            flipped = R @ np.diag([-1.0, -1.0, 1.0])
            q0 = None
            for h in APPROACHES[:2]:
                for R_try in (R, flipped):
                    q0 = self._approach((place + [0, 0, z_grasp + h], low), R_try)
                    if q0 is not None:
                        R, hover = R_try, place + [0, 0, z_grasp + h]
                        break
                if q0 is not None:
                    break
            failure, reason = self._goto(q0) if q0 is not None else self._goto_pose(hover, R)
            if failure is None:
                failure, reason = self._put_down(place[:2], place[2], R, z_grasp)
        if failure is not None:  # put it back down where the hand is
            self._put_down(self.data.site_xpos[self._tcp][:2], 0.0, R, z_grasp)
            self._release()
            self._retreat(R)
            return self._result("pick_and_place", s0, t0, failure, reason)
        end_point = self.ee_position
        self._release()
        failure, reason = self._retreat(R)
        return self._result("pick_and_place", s0, t0, failure, reason, end_point=end_point,
                            details={"object": body})

    def lift_to_camera(self, grasp, yaw: float) -> MotionResult:
        """Grasp, show the face that was down to cam2 at its hold point, take cam2's image, put the object back.

        The cam2 frame (``result.cam2``) carries the simulator's state while
        held (``frame.state``), so it can be judged after the object is back.
        """
        t0, s0 = self.data.time, self._path
        failure, reason, R, z_grasp = self._grasp(grasp, yaw, TURN_MAX_DEG["show"])
        if failure is not None:
            return self._result("lift_to_camera", s0, t0, failure, reason)
        body = self.held
        spot = self.data.site_xpos[self._tcp].copy()
        d = np.subtract(CAM2_POS, CAM2_HOLD_POINT)
        d /= np.linalg.norm(d)
        R_turn = rotation_between(np.array([0.0, 0.0, -1.0]), d)
        b = self.data.body(body)
        T_tcp_obj = np.linalg.inv(self.tcp_pose()) @ pose_matrix(b.xipos, b.xmat.reshape(3, 3))
        failure, reason = Failure.UNREACHABLE, "no way to hold it up to cam2"
        for flip in (0.0, np.pi):  # face upright first; upside down if the wrist cannot
            R_hold = axis_angle(d, flip) @ R_turn @ R
            tcp = np.asarray(CAM2_HOLD_POINT) - R_hold @ T_tcp_obj[:3, 3]
            failure, reason = self._goto_pose(tcp, R_hold)
            if failure is None:
                break
        cam2 = None
        end_point = None
        if failure is None:
            self._step(int(0.5 / self.model.opt.timestep))  # hold still for the picture
            cam2 = self.world.render("cam2", depth=False)
            end_point = tuple(float(v) for v in self.data.body(body).xipos)
        q_back = self._approach((spot, [spot[0], spot[1], self.limits.min_grasp_tcp_height]), R)
        back = self._goto(q_back) if q_back is not None else self._goto_pose(spot, R)
        if back[0] is not None:  # the way back down failed: try above it, higher up
            back = self._goto_pose(spot + [0, 0, 0.1], R)
        if back[0] is None:
            self._put_down(spot[:2], 0.0, R, z_grasp)
        self._release()
        self._retreat(R)
        return self._result("lift_to_camera", s0, t0, failure, reason, end_point=end_point, cam2=cam2,
                            details={"object": body})


def aim_point(T: np.ndarray) -> np.ndarray:
    """Where camera pose ``T``'s optical axis meets the table (0.05-1.5 m ahead; 0.5 m for a view above the horizon)."""
    o, z = T[:3, 3], T[:3, 2]
    s = -o[2] / z[2] if z[2] < -1e-6 else 0.5
    return o + min(max(s, 0.05), 1.5) * z


def _tilt_deg(axis) -> float:
    """How far an optical axis leans from straight down (degrees)."""
    return float(np.degrees(np.arccos(np.clip(-axis[2] / np.linalg.norm(axis), -1.0, 1.0))))


def camera_candidates(T: np.ndarray, aim: np.ndarray):
    """(tilt_deg, slide_m, camera position, optical-frame rotation) to try for camera pose ``T`` aimed at ``aim``.

    The pose's own view first, slid along its axis; then views leaned
    towards the vertical about ``aim`` (the same distance from it), slid
    likewise. Every one has its optical axis through ``aim``.
    """
    axis = T[:3, 2]
    dist = float(np.linalg.norm(aim - T[:3, 3]))
    tilt = np.radians(_tilt_deg(axis))
    lean = np.cross([0.0, 0.0, -1.0], axis)  # turning straight down about this by ``tilt`` gives the axis
    fractions = CAMERA_TILTS if tilt > np.radians(1.0) and np.linalg.norm(lean) > 1e-6 else (1.0,)
    for k in fractions:
        R = T[:3, :3] if k == 1.0 else axis_angle(lean, (k - 1.0) * tilt) @ T[:3, :3]
        ax = R[:, 2]
        base = aim - dist * ax if k != 1.0 else T[:3, 3]
        for slide in CAMERA_SLIDES_M:
            if slide > 0 and dist - slide < CAMERA_MIN_RANGE_M:
                continue
            yield float(np.degrees(k * tilt)), slide, base + slide * ax, R


def _axis_miss(got: np.ndarray, aim) -> float:
    """How far the optical axis of camera pose ``got`` passes from the point ``aim`` (m); inf where it is behind."""
    d = np.asarray(aim, float) - got[:3, 3]
    axis = got[:3, 2]
    if d @ axis <= 0:
        return float("inf")
    return float(np.linalg.norm(d - (d @ axis) * axis))


def _fmt(p) -> str:
    return "(" + ", ".join(f"{v:.3f}" for v in p) + ")"

"""The Franka adapter without a robot: franky's own motion objects built from planned commands, libfranka's
errors mapped to typed failures, the real libfranka network code refusing a missing robot, Ctrl-C stopping
the arm, the first-motion confirmation, and the primitives run through the twin (the dry run)."""

import numpy as np
import pytest

franky = pytest.importorskip("franky", reason="the lab extra (franky-control) is not installed")

from zsip.robot.base import Failure, Robot  # noqa: E402
from zsip.robot.franka import (  # noqa: E402
    FRANKA_MAX_TCP_SPEED,
    FrankaConnectionError,
    FrankaRobot,
    FrankyBackend,
    NotEnabled,
    failure_from_exception,
    joint_motion,
    line_motion,
)
from zsip.robot.twin import LineCommand, MotionError, TwinBackend, make_twin  # noqa: E402
from zsip.sim.poses import observe_pose  # noqa: E402
from zsip.sim.world import HOME_JOINTS  # noqa: E402


# ------------------------------------------------------------------ frames
def _dh(a, d, alpha, theta):
    """Craig's modified DH transform, as Franka publishes the Panda's kinematics."""
    ca, sa, ct, st = np.cos(alpha), np.sin(alpha), np.cos(theta), np.sin(theta)
    return np.array([[ct, -st, 0, a], [st * ca, ct * ca, -sa, -d * sa], [st * sa, ct * sa, ca, d * ca], [0, 0, 0, 1]])


PANDA_DH = [(0, 0.333, 0), (0, 0, -np.pi / 2), (0, 0.316, np.pi / 2), (0.0825, 0, np.pi / 2),
            (-0.0825, 0.384, -np.pi / 2), (0, 0, np.pi / 2), (0.088, 0, np.pi / 2)]


def franka_ee(q):
    """libfranka's O_T_EE with the Franka Hand: flange 0.107 m past joint 7, EE -45 deg about z and 0.1034 m out."""
    T = np.eye(4)
    for (a, d, alpha), th in zip(PANDA_DH, q):
        T = T @ _dh(a, d, alpha, th)
    T = T @ _dh(0, 0.107, 0, 0)
    R = np.eye(4)
    R[:2, :2] = [[np.cos(-np.pi / 4), -np.sin(-np.pi / 4)], [np.sin(-np.pi / 4), np.cos(-np.pi / 4)]]
    R[2, 3] = 0.1034
    return T @ R


def test_the_twins_tcp_is_libfrankas_end_effector_frame():
    """Joint targets planned in the twin and Cartesian targets sent to libfranka mean the same poses."""
    import mujoco

    from zsip.sim.world import panda_model

    m = panda_model()
    d = mujoco.MjData(m)
    tcp = m.site("tcp").id
    rng = np.random.default_rng(0)
    for q in [np.asarray(HOME_JOINTS), *rng.uniform(-1.5, 1.5, (5, 7)) * [1, 1, 1, 0, 1, 0, 1] + [0, 0, 0, -2, 0, 1.8, 0]]:
        d.qpos[:7] = q
        mujoco.mj_kinematics(m, d)
        ours = np.eye(4)
        ours[:3, :3], ours[:3, 3] = d.site_xmat[tcp].reshape(3, 3), d.site_xpos[tcp]
        ref = franka_ee(q)
        assert np.abs(ours[:3, 3] - ref[:3, 3]).max() < 1e-3
        assert np.abs(ours[:3, :3] - ref[:3, :3]).max() < 1e-3


# ------------------------------------------------------------------ commands
def test_joint_paths_become_franky_joint_waypoint_motions():
    path = np.array([HOME_JOINTS, np.add(HOME_JOINTS, 0.1), np.add(HOME_JOINTS, 0.2)])
    m = joint_motion(path, 0.15)
    assert isinstance(m, franky.JointWaypointMotion)
    assert len(m.waypoints) == 2  # the start is where the arm is
    assert np.allclose(m.waypoints[-1].target.position, path[-1])
    assert m.relative_dynamics_factor.velocity == pytest.approx(0.15)


def test_straight_lines_become_cartesian_motions_with_a_force_stop():
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])
    T[:3, 3] = [0.5, 0.1, 0.03]
    m, fired = line_motion(T, 0.05, stop_force=20.0)
    assert isinstance(m, franky.CartesianMotion)
    assert np.allclose(m.target.pose.end_effector_pose.matrix, T)
    assert m.reference_type == franky.ReferenceType.Absolute
    assert m.relative_dynamics_factor.velocity == pytest.approx(0.05 / FRANKA_MAX_TCP_SPEED)
    assert len(m.reactions) == 1 and fired == []
    free, _ = line_motion(T, 0.1)
    assert len(free.reactions) == 0


@pytest.mark.parametrize("message, failure", [
    ('libfranka: Move command aborted: motion aborted by reflex! ["cartesian_reflex"]', Failure.BLOCKED),
    ('libfranka: Move command aborted: motion aborted by reflex! ["joint_reflex"]', Failure.BLOCKED),
    ('libfranka: Move command aborted: ["joint_position_limits_violation"]', Failure.OUT_OF_BOUNDS),
    ('libfranka: Move command aborted: ["cartesian_position_limits_violation"]', Failure.OUT_OF_BOUNDS),
    ('libfranka: Move command aborted: ["self_collision_avoidance_violation"]', Failure.COLLISION),
    ('libfranka: Move command aborted: ["cartesian_motion_generator_joint_acceleration_discontinuity"]',
     Failure.EXECUTION_FAILED),
    ('libfranka: ["power_limit_violation", "cartesian_reflex"]', Failure.BLOCKED),  # the worst one decides
])
def test_libfrankas_errors_become_typed_failures(message, failure):
    got, reason, touched = failure_from_exception(franky.ControlException(message))
    assert got is failure
    assert "libfranka:" in reason
    assert bool(touched) == (failure is Failure.BLOCKED)


def test_command_and_gripper_errors():
    got, reason, _ = failure_from_exception(franky.CommandException("libfranka: command rejected: robot in reflex"))
    assert got is Failure.EXECUTION_FAILED and "reflex" in reason
    assert failure_from_exception(franky.GripperException("grasp failed"))[0] is Failure.GRASP_FAILED


def test_no_robot_at_the_address_is_a_plain_error_from_libfrankas_network_code():
    with pytest.raises(FrankaConnectionError, match="cannot reach the Franka at 127.0.0.1: .*FCI"):
        FrankyBackend("127.0.0.1")


# ------------------------------------------------------------------ the backend's motion loop
class StandInRobot:
    """Has franky.Robot's motion interface; no arm behind it. ``fail`` is raised while joining a motion."""

    def __init__(self, fail=None):
        self.fail, self.moves, self.stopped, self.recovered = fail, [], 0, 0
        self.current_joint_positions = np.asarray(HOME_JOINTS)

    def move(self, motion, asynchronous=False):
        assert asynchronous  # the backend must keep control to stop the arm on Ctrl-C
        self.moves.append(motion)

    def join_motion(self, timeout=None):
        if self.fail is not None:
            raise self.fail
        return True

    def stop(self):
        self.stopped += 1

    def recover_from_errors(self):
        self.recovered += 1
        return True


def _line():
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])
    T[:3, 3] = [0.5, 0.0, 0.2]
    return LineCommand(T, np.array([HOME_JOINTS, HOME_JOINTS]), 0.1, 0.05, stop_force=20.0)


def test_a_line_is_sent_as_one_franky_motion():
    arm = StandInRobot()
    backend = FrankyBackend(robot=arm, gripper=object())
    out = backend.move_line(_line())
    assert not out.stopped and isinstance(arm.moves[0], franky.CartesianMotion)


def test_ctrl_c_stops_the_arm_and_goes_on():
    arm = StandInRobot(fail=KeyboardInterrupt())
    backend = FrankyBackend(robot=arm, gripper=object())
    with pytest.raises(KeyboardInterrupt):
        backend.move_joints(np.array([HOME_JOINTS, np.add(HOME_JOINTS, 0.1)]), 0.1)
    assert arm.stopped == 1


def test_a_reflex_is_a_blocked_motion_and_the_robot_recovers():
    arm = StandInRobot(fail=franky.ControlException('libfranka: motion aborted by reflex! ["cartesian_reflex"]'))
    backend = FrankyBackend(robot=arm, gripper=object())
    with pytest.raises(MotionError) as e:
        backend.move_line(_line())
    assert e.value.failure is Failure.BLOCKED and arm.recovered == 1


# ------------------------------------------------------------------ the adapter on the twin (dry run)
@pytest.fixture(scope="module")
def worlds():
    world, twin = make_twin(), make_twin()
    yield world, twin
    world.close()
    twin.close()


def _robot(worlds, confirm=None):
    from zsip.perception.camera import SimCamera

    world, twin = worlds
    world.set_arm(HOME_JOINTS, 0.04)
    backend = TwinBackend(world)
    return FrankaRobot(backend, SimCamera(world, "cam1"), None, twin=twin, confirm=confirm), backend


def test_the_first_motion_waits_for_the_operator(worlds):
    robot, backend = _robot(worlds, confirm=lambda msg: False)
    assert isinstance(robot, Robot)
    with pytest.raises(NotEnabled, match="nothing moved"):
        robot.push((0.45, 0.05, 0.02), (0.55, 0.05, 0.02))
    assert backend.commands == []
    asked = []
    robot, backend = _robot(worlds, confirm=lambda msg: asked.append(msg) or True)
    assert robot.move_camera(observe_pose((0.45, 0.0, 0.0), 0.0, 0.40)).ok
    assert robot.move_camera(observe_pose((0.50, 0.05, 0.0), 10.0, 0.40)).ok
    assert len(asked) == 1 and "first motion" in asked[0] and "emergency-stop" in asked[0]


def test_a_push_is_planned_checked_and_sent_as_joint_and_line_commands(worlds):
    robot, backend = _robot(worlds)
    res = robot.push((0.45, 0.05, 0.02), (0.55, 0.05, 0.02))
    assert res.ok, res.reason
    kinds = [(c["kind"], c.get("what")) for c in robot.log]
    assert kinds == [("gripper_close", None), ("joints", "push approach"), ("line", "push descent"), ("line", "push"),
                     ("line", "push retreat")]
    push = robot.log[3]
    assert push["speed"] == pytest.approx(0.05) and push["stop_force"] == pytest.approx(20.0)
    assert robot.log[2]["guard"] is True
    assert np.allclose(res.end_point, (0.55, 0.05, 0.02), atol=0.005)
    assert res.path_length_m > 0.3 and robot.path_length >= res.path_length_m
    assert robot.home().ok


def test_a_camera_move_puts_the_wrist_camera_where_asked(worlds):
    robot, _ = _robot(worlds)
    pose = observe_pose((0.5, -0.05, 0.0), -20.0, 0.40)
    res = robot.move_camera(pose)
    assert res.ok, res.reason
    got = robot.observe().cam1.camera.T_base_cam
    assert np.linalg.norm(got[:3, 3] - np.asarray(pose.pos)) < 0.01


def test_a_grasp_on_nothing_fails_as_a_grasp_and_the_hand_comes_back_up(worlds):
    robot, _ = _robot(worlds)
    res = robot.pick_and_place((0.5, -0.1, 0.02), 0.3, (0.5, 0.1, 0.0))
    assert not res.ok and res.failure is Failure.GRASP_FAILED and "closed on nothing" in res.reason
    assert robot.ee_position[2] > 0.09
    lift = robot.lift_to_camera((0.5, -0.1, 0.02), 0.0)
    assert not lift.ok and "no cam2" in lift.reason  # this rig has none: nothing moved for it

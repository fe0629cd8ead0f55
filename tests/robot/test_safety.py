"""Safety checks refuse out-of-box, below-table, too-fast, too-forceful and malformed commands, naming the
limit and by how much; on the Franka adapter nothing is sent when they do."""

import numpy as np
import pytest

from zsip.robot.base import Failure, SafetyLimits
from zsip.robot.safety import MalformedTarget, MotionLimits, Refusal, SafetyGuard


@pytest.fixture(scope="module")
def franka_twin():
    """``(FrankaRobot, TwinBackend)`` on an empty simulated table (the dry run; no confirmation asked)."""
    from zsip.perception.camera import SimCamera
    from zsip.robot.franka import FrankaRobot
    from zsip.robot.twin import TwinBackend, make_twin

    world = make_twin()
    backend = TwinBackend(world)
    robot = FrankaRobot(backend, SimCamera(world, "cam1"), SimCamera(world, "cam2"))
    yield robot, backend
    robot.twin.close()
    world.close()


@pytest.fixture
def guard():
    return SafetyGuard(SafetyLimits(), MotionLimits())


def test_out_of_the_box_names_the_axis_and_the_excess(guard):
    with pytest.raises(Refusal) as e:
        guard.point((0.5, 0.70, 0.1), "push end")
    r = e.value
    assert (r.limit, r.bound) == ("y", 0.55) and r.excess == pytest.approx(0.15)
    assert "push end" in str(r) and "by 0.150 m" in str(r) and "workspace" in str(r)
    with pytest.raises(Refusal, match=r"x 0\.100 m is beyond 0\.150 m by 0\.050 m"):
        guard.point((0.10, 0.0, 0.2), "move")


def test_below_the_table_floor_is_refused_and_a_grasp_may_go_lower(guard):
    with pytest.raises(Refusal, match=r"TCP height 0\.005 m is beyond 0\.012 m by 0\.007 m .*table-height floor"):
        guard.point((0.5, 0.0, 0.005), "push start")
    guard.point((0.5, 0.0, 0.010), "grasp", min_height=SafetyLimits().min_grasp_tcp_height)
    high = SafetyGuard(table_z=0.75)  # a robot mounted below the table top
    with pytest.raises(Refusal, match="table-height floor"):
        high.point((0.5, 0.0, 0.70), "move")


def test_a_path_must_stay_above_the_floor_and_inside_the_box_once_it_is_in(guard):
    ok = np.array([[0.05, 0.0, 0.3], [0.3, 0.0, 0.3], [0.5, 0.0, 0.2]])  # starts outside (parked), comes in
    guard.path(ok, "home")
    dips = np.array([[0.4, 0.0, 0.3], [0.45, 0.0, 0.004], [0.5, 0.0, 0.3]])
    with pytest.raises(Refusal, match="TCP height"):
        guard.path(dips, "move")
    leaves = np.array([[0.4, 0.0, 0.3], [0.4, 0.6, 0.3], [0.4, 0.0, 0.3]])
    with pytest.raises(Refusal, match="y 0.600 m"):
        guard.path(leaves, "move")


def test_too_fast_and_too_forceful_are_refused(guard):
    with pytest.raises(Refusal, match=r"TCP speed 0\.500 m/s is beyond 0\.100 m/s by 0\.400 m/s"):
        guard.tcp_speed(0.5, "push")
    with pytest.raises(Refusal, match="joint velocity scale 0.500 is beyond 0.200 by 0.300"):
        guard.joint_speed(0.5, "home")
    with pytest.raises(Refusal, match=r"contact force 80\.000 N is beyond 25\.000 N by 55\.000 N"):
        guard.contact_force(80, "push")
    with pytest.raises(Refusal, match="grasp force"):
        guard.grasp_force(70, "grasp")
    assert guard.tcp_speed(0.05, "push") == 0.05


def test_malformed_targets_are_refused(guard):
    for bad in ((np.nan, 0, 0.1), (0.5, 0.1), "here", (0.5, np.inf, 0.1)):
        with pytest.raises(MalformedTarget, match="malformed target"):
            guard.point(bad, "push start")
    T = np.eye(4)
    T[0, 0] = 2.0
    with pytest.raises(MalformedTarget, match="not a rotation"):
        guard.transform(T, "camera pose")
    with pytest.raises(Refusal, match="joint 4"):
        guard.joints([0, 0, 0, 0.5, 0, 1, 0], "home")  # joint 4 must stay negative
    with pytest.raises(MalformedTarget):
        guard.tcp_speed(float("nan"), "push")


def test_limits_reject_nonsense():
    from zsip.errors import ZsipError

    with pytest.raises(ZsipError, match="max_tcp_speed"):
        MotionLimits(max_tcp_speed=-1)
    with pytest.raises(ZsipError, match="at most 1"):
        MotionLimits(max_joint_speed_fraction=2)


def test_the_franka_adapter_sends_nothing_it_refuses(franka_twin):
    robot, backend = franka_twin
    before = len(backend.commands)
    for res in (robot.push((0.45, 0.05, 0.02), (0.45, 0.70, 0.02)),  # out of the box
                robot.push((0.45, 0.05, 0.002), (0.55, 0.05, 0.002)),  # below the table
                robot.move_line((0.5, 0.0, 0.3), speed=0.5),  # too fast
                robot.pick_and_place((np.nan, 0, 0.02), 0.0, (0.5, 0.1, 0.0))):  # malformed
        assert not res.ok and res.failure is Failure.OUT_OF_BOUNDS
        assert res.reason.startswith("refused") and res.details["refused"]["limit"]
    assert len(backend.commands) == before  # nothing moved

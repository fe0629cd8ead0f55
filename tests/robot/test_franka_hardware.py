"""On a real Franka only: set ``ZSIP_FRANKA_IP`` (and ``ZSIP_FRANKA_MOVE=1`` to let it move 3 cm).

Reads the arm's state through franky, checks the twin agrees with libfranka's
own end-effector pose, and (with ``ZSIP_FRANKA_MOVE=1``) makes one short
checked straight line up and back at 2 cm/s. Keep the external enabling
device in hand.
"""

import os

import numpy as np
import pytest

IP = os.environ.get("ZSIP_FRANKA_IP")
pytestmark = pytest.mark.skipif(not IP, reason="set ZSIP_FRANKA_IP to the robot's FCI address to run on hardware")


@pytest.fixture(scope="module")
def backend():
    pytest.importorskip("franky", reason="the lab extra (franky-control) is not installed")
    from zsip.robot.franka import FrankyBackend

    return FrankyBackend(IP)


def test_state_is_read_and_the_twin_agrees_with_libfranka(backend):
    from zsip.robot.franka import FrankaRobot

    q = backend.joints()
    assert q.shape == (7,) and np.isfinite(q).all()
    robot = FrankaRobot(backend)
    ours = robot.tcp_pose()
    theirs = backend.robot.current_pose.end_effector_pose.matrix
    assert np.abs(ours[:3, 3] - theirs[:3, 3]).max() < 0.002
    assert 0.0 <= backend.gripper_width() <= 0.081


@pytest.mark.skipif(os.environ.get("ZSIP_FRANKA_MOVE") != "1", reason="set ZSIP_FRANKA_MOVE=1 to let the arm move")
def test_a_short_checked_line_up_and_back(backend):
    from zsip.robot.franka import FrankaConfig, FrankaRobot

    robot = FrankaRobot(backend, config=FrankaConfig(move_speed=0.02), confirm=lambda m: True)
    start = np.asarray(robot.ee_position)
    up = robot.move_line(start + [0, 0, 0.03])
    assert up.ok, up.reason
    back = robot.move_line(start)
    assert back.ok, back.reason
    assert np.linalg.norm(np.asarray(robot.ee_position) - start) < 0.003

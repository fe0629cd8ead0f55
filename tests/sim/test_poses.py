"""The one place for rotations: quaternions (w, x, y, z), shortest turns, camera poses."""

import numpy as np
import pytest

from zsip.sim import poses
from zsip.types import Pose

RNG = np.random.default_rng(11)
QUATS = [q / np.linalg.norm(q) for q in RNG.normal(size=(20, 4))]


@pytest.mark.parametrize("q", QUATS)
def test_quaternion_and_matrix_round_trip_with_w_non_negative(q):
    R = poses.matrix_from_quat(q)
    assert np.allclose(R @ R.T, np.eye(3)) and np.linalg.det(R) == pytest.approx(1.0)
    back = poses.quat_from_matrix(R)
    assert back[0] >= 0 and np.allclose(back, q if q[0] >= 0 else -q)
    assert np.allclose(Pose((1.0, 2.0, 3.0), tuple(2.5 * q)).matrix()[:3, :3], R)  # Pose.matrix: same maths


def test_yaw_turns_about_z_and_is_read_back():
    for yaw in (-3.0, -0.4, 0.0, 1.2, 3.1):
        q = poses.yaw_quat(yaw)
        assert q == pytest.approx((np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)))
        assert poses.yaw_of(q) == pytest.approx(yaw)
    tilted = poses.quat_multiply(poses.yaw_quat(0.7), poses.quat_about((0, 1, 0), -0.5))
    assert poses.yaw_of(tilted) == pytest.approx(0.7)  # a tilt about the body's y leaves the heading


def test_quat_multiply_is_the_matrix_product():
    a, b = QUATS[0], QUATS[1]
    assert np.allclose(poses.matrix_from_quat(poses.quat_multiply(a, b)),
                       poses.matrix_from_quat(a) @ poses.matrix_from_quat(b))


@pytest.mark.parametrize("b", [(0.0, 1.0, 0.0), (0.3, -0.2, 0.9), (0.0, 0.0, -1.0), (0.0, 0.0, 1.0)])
def test_rotation_between_takes_a_onto_b_shortest(b):
    a = np.array([0.0, 0.0, 1.0])
    b = np.asarray(b) / np.linalg.norm(b)
    R = poses.rotation_between(a, b)
    assert np.allclose(R @ a, b) and np.allclose(R @ R.T, np.eye(3))
    assert poses.angle_between(np.eye(3), R) == pytest.approx(np.arccos(np.clip(a @ b, -1, 1)))


def test_angle_between_orientations():
    R = poses.matrix_from_quat(QUATS[2])
    assert poses.angle_between(R, R @ poses.axis_angle((1, 2, 3), 0.3)) == pytest.approx(0.3)


def test_look_at_pose_points_the_optical_axis_at_the_target_with_image_top_to_the_hint():
    pose = poses.look_at_pose((0.3, -0.1, 0.4), (0.5, 0.0, 0.0))
    T = pose.matrix()
    z = np.subtract((0.5, 0.0, 0.0), (0.3, -0.1, 0.4))
    assert np.allclose(T[:3, 2], z / np.linalg.norm(z))
    assert -T[:3, 1] @ [1.0, 0.0, 0.0] > 0  # image up (-y) leans towards +x
    straight_down = poses.look_at_pose((0.4, 0.0, 0.5), (0.4, 0.0, 0.0), up_hint=(0.0, 0.0, 1.0))
    assert np.allclose(straight_down.matrix()[:3, 2], [0, 0, -1])  # a hint along the axis still gives a frame


def test_a_mujoco_camera_is_the_optical_frame_turned_by_cv_to_mj():
    forward, up = np.array([0.0, -0.34, 0.0]), (0.0, 0.0, 1.0)
    R_cv = poses.look_at_pose((0, 0, 0), forward, up).matrix()[:3, :3]
    R_mj = poses.matrix_from_quat(poses.mujoco_camera_quat(forward, up))
    assert np.allclose(R_mj, R_cv @ poses.CV_TO_MJ)
    assert np.allclose(R_mj[:, 2], -forward / np.linalg.norm(forward))  # MuJoCo cameras look along -z


@pytest.mark.parametrize("roll", [0.0, 35.0, -35.0])
def test_observe_pose_is_above_the_point_rolled_about_the_image_x_axis(roll):
    pose = poses.observe_pose((0.4, 0.1, 0.0), roll, height=0.35)
    T = pose.matrix()
    assert np.allclose(T[:3, 3], (0.4, 0.1, 0.35))
    assert np.allclose(T[:3, 0], [0, -1, 0])  # image right is the robot's right
    assert np.degrees(np.arccos(np.clip(-T[2, 2], -1, 1))) == pytest.approx(abs(roll), abs=1e-6)
    assert roll == 0 or np.sign(-T[0, 2]) == np.sign(roll)  # +roll looks back towards the robot (-x)

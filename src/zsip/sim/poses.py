"""Rotations and camera poses: the one place for SO(3) maths, on ``scipy.spatial.transform.Rotation``.

Conventions (those of :mod:`zsip.types`): quaternions are MuJoCo's
``(w, x, y, z)`` (scipy's ``scalar_first=True``); a quaternion made from a
matrix is the one with ``w >= 0`` (scipy's ``canonical=True``), since ``q``
and ``-q`` are the same rotation. Camera poses are OpenCV optical frames
(x right, y down, z forward); a MuJoCo camera or camera site is the same
frame turned by :data:`CV_TO_MJ` (z backward, y up).

Shared by the simulator (object and camera orientations), the robot (hand
and camera targets), perception (the observe cube's camera poses) and the
tasks (object headings, the expert's camera moves).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from zsip.types import Pose

Quat = tuple[float, float, float, float]

#: an OpenCV optical frame's axes in the MuJoCo camera frame (and back: it is its own inverse)
CV_TO_MJ = np.diag([1.0, -1.0, -1.0])


def quat_from_matrix(R) -> Quat:
    """The unit quaternion (w, x, y, z), ``w >= 0``, of the 3x3 rotation matrix ``R``."""
    q = Rotation.from_matrix(np.asarray(R, float)).as_quat(canonical=True, scalar_first=True)
    return tuple(float(v) for v in q)


def matrix_from_quat(quat) -> np.ndarray:
    """The 3x3 rotation matrix of a quaternion (w, x, y, z); it need not be unit length."""
    return Rotation.from_quat(np.asarray(quat, float), scalar_first=True).as_matrix()


def quat_about(axis, angle: float) -> Quat:
    """The quaternion (w, x, y, z) of a turn by ``angle`` (rad) about ``axis`` (``w`` < 0 past half a turn)."""
    axis = np.asarray(axis, float)
    q = Rotation.from_rotvec(axis / np.linalg.norm(axis) * angle).as_quat(scalar_first=True)
    return tuple(float(v) for v in q)


def yaw_quat(yaw: float) -> Quat:
    """The quaternion (w, x, y, z) of a heading ``yaw`` (rad about +z)."""
    return quat_about((0.0, 0.0, 1.0), yaw)


def quat_multiply(a, b) -> Quat:
    """The quaternion (w, x, y, z) of turning by ``b`` and then by ``a`` (both in the fixed frame): ``a * b``."""
    q = Rotation.from_quat(np.asarray(a, float), scalar_first=True) * Rotation.from_quat(np.asarray(b, float),
                                                                                          scalar_first=True)
    return tuple(float(v) for v in q.as_quat(scalar_first=True))


def yaw_of(quat) -> float:
    """Yaw (rad about +z, in [-pi, pi]) of a quaternion (w, x, y, z): the heading of its x axis."""
    R = matrix_from_quat(quat)
    return float(np.arctan2(R[1, 0], R[0, 0]))


def axis_angle(axis, angle: float) -> np.ndarray:
    """The 3x3 rotation by ``angle`` (rad) about ``axis``."""
    axis = np.asarray(axis, float)
    return Rotation.from_rotvec(axis / np.linalg.norm(axis) * angle).as_matrix()


def angle_between(Ra, Rb) -> float:
    """The angle (rad, in [0, pi]) of the rotation taking orientation ``Ra`` to ``Rb`` (3x3 each)."""
    return float(Rotation.from_matrix(np.asarray(Ra, float).T @ np.asarray(Rb, float)).magnitude())


def rotation_between(a, b) -> np.ndarray:
    """The shortest rotation (3x3) taking the direction of ``a`` onto that of ``b``.

    For opposite directions (no unique shortest turn) it is half a turn about
    an axis perpendicular to ``a``: ``a x e_x``, or ``a x e_y`` when ``a`` lies
    near the x axis.
    """
    a = np.asarray(a, float) / np.linalg.norm(a)
    b = np.asarray(b, float) / np.linalg.norm(b)
    axis, c = np.cross(a, b), float(a @ b)
    s = float(np.linalg.norm(axis))
    if c < -0.999999:
        axis = np.cross(a, [1.0, 0.0, 0.0]) if abs(a[0]) < 0.9 else np.cross(a, [0.0, 1.0, 0.0])
        return axis_angle(axis, np.pi)
    if s < 1e-12:
        return np.eye(3)
    return axis_angle(axis, float(np.arctan2(s, c)))


def look_rotation(forward, up_hint=(1.0, 0.0, 0.0)) -> np.ndarray:
    """Optical-frame axes (3x3, columns x, y, z) of a camera looking along ``forward``, image top towards ``up_hint``.

    When ``up_hint`` is along ``forward``, the image top points towards +y instead.
    """
    z = np.asarray(forward, float)
    z = z / np.linalg.norm(z)
    up = np.asarray(up_hint, float)
    y = -(up - (up @ z) * z)  # image y points down, away from the hint
    if np.linalg.norm(y) < 1e-6:
        y = -(np.array([0.0, 1.0, 0.0]) - z[1] * z)
    y /= np.linalg.norm(y)
    return np.column_stack([np.cross(y, z), y, z])


def look_at_pose(position, target, up_hint=(1.0, 0.0, 0.0)) -> Pose:
    """Optical-frame pose of a camera at ``position`` looking at ``target``, image top towards ``up_hint``."""
    R = look_rotation(np.subtract(target, position), up_hint)
    return Pose(tuple(float(v) for v in position), quat_from_matrix(R))


def mujoco_camera_quat(forward, up) -> Quat:
    """Quaternion of a MuJoCo camera (z backward, y up) looking along ``forward``, image top towards ``up``."""
    return quat_from_matrix(look_rotation(forward, up) @ CV_TO_MJ)


def observe_pose(point, roll_deg: float = 0.0, height: float = 0.35) -> Pose:
    """The paper's observe mode: cam1 ``height`` above ``point``, looking down, rolled about its x axis.

    Roll +35 tilts the view towards the base of the table (the robot), -35
    towards its top (the far side); at 0 the view is the home view's.
    """
    a = np.radians(roll_deg)
    # home optical frame: x = -y_base, y = -x_base, z = -z_base; roll about x tilts z within the x-z plane
    z = np.array([-np.sin(a), 0.0, -np.cos(a)])
    x = np.array([0.0, -1.0, 0.0])
    y = np.cross(z, x)
    pos = np.asarray(point, float) + [0.0, 0.0, height]
    return Pose(tuple(float(v) for v in pos), quat_from_matrix(np.column_stack([x, y, z])))

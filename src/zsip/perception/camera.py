"""Cameras behind one protocol: ``capture() -> Frame`` (RGB, depth in metres, intrinsics, ``T_base_cam``).

Two kinds of pose:

* a **wrist** camera moves with the hand: ``T_base_cam = T_base_tcp @ T_tcp_cam``,
  where ``T_base_tcp`` is the robot's measured pose at capture time and
  ``T_tcp_cam`` the hand-eye calibration (:mod:`zsip.perception.calibration`);
* a **fixed** camera (cam2) has a constant ``T_base_cam`` from its own calibration.

:class:`PoseSource` covers both (a constant matrix, or a function called at
every capture). The simulator's cameras (:class:`SimCamera`) take their pose
from the simulator itself; the RealSense camera is in
:mod:`zsip.perception.realsense`.

A frame from a real camera has no segmentation: its ``seg`` is all zeros and
``labels`` is ``["background"]``, so only a text-prompted segmenter
(Grounded-SAM) finds objects in it.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol, runtime_checkable

import numpy as np

from zsip.errors import ZsipError
from zsip.types import CameraInfo, Frame


@runtime_checkable
class Camera(Protocol):
    """Anything that gives frames: ``name`` and ``capture()``; ``capture_detail()`` gives the native resolution."""

    name: str

    def capture(self) -> Frame: ...

    def capture_detail(self) -> Frame | None: ...

    def close(self) -> None: ...


class PoseSource:
    """``T_base_cam`` of a camera: constant (a fixed camera) or ``robot_pose() @ T_tcp_cam`` (a wrist camera)."""

    def __init__(self, T_base_cam: np.ndarray | None = None, *, robot_pose: Callable[[], np.ndarray] | None = None,
                 T_tcp_cam: np.ndarray | None = None):
        if (T_base_cam is None) == (robot_pose is None):
            raise ZsipError("a camera pose is either fixed (T_base_cam) or on the hand (robot_pose and T_tcp_cam)")
        if robot_pose is not None and T_tcp_cam is None:
            raise ZsipError("a wrist camera's pose needs its hand-eye transform T_tcp_cam "
                            "(run `zsip calibrate hand-eye`)")
        self.fixed = None if T_base_cam is None else check_transform(T_base_cam, "T_base_cam")
        self.robot_pose = robot_pose
        self.T_tcp_cam = None if T_tcp_cam is None else check_transform(T_tcp_cam, "T_tcp_cam")

    @classmethod
    def fixed_at(cls, T_base_cam) -> PoseSource:
        return cls(np.asarray(T_base_cam, float))

    @classmethod
    def on_hand(cls, robot_pose: Callable[[], np.ndarray], T_tcp_cam) -> PoseSource:
        return cls(robot_pose=robot_pose, T_tcp_cam=np.asarray(T_tcp_cam, float))

    def __call__(self) -> np.ndarray:
        if self.fixed is not None:
            return self.fixed.copy()
        return np.asarray(self.robot_pose(), float) @ self.T_tcp_cam


def check_transform(T, what: str = "transform") -> np.ndarray:
    """``T`` as a 4x4 float rigid transform, or a :class:`ZsipError` saying what is wrong with it."""
    T = np.asarray(T, float)
    if T.shape != (4, 4):
        raise ZsipError(f"{what} must be a 4x4 matrix, got shape {T.shape}")
    if not np.isfinite(T).all():
        raise ZsipError(f"{what} has non-finite entries")
    R = T[:3, :3]
    err = float(np.abs(R.T @ R - np.eye(3)).max())
    if err > 1e-4 or np.linalg.det(R) < 0:
        raise ZsipError(f"{what} has no rotation in its top-left 3x3 (orthonormality error {err:.1e})")
    if not np.allclose(T[3], [0, 0, 0, 1]):
        raise ZsipError(f"{what}'s last row must be [0, 0, 0, 1], got {T[3].tolist()}")
    return T


def plain_frame(rgb: np.ndarray, depth: np.ndarray | None, camera: CameraInfo) -> Frame:
    """A real camera's frame: no segmentation (all background), no simulator state."""
    return Frame(rgb=rgb, depth=depth, seg=np.zeros(rgb.shape[:2], np.int32), labels=["background"], camera=camera)


class SimCamera:
    """One of the simulator's cameras (``cam1`` on the hand, ``cam2`` on its post) as a :class:`Camera`.

    The pose is the simulator's own (the camera mount of the model), so a
    simulated wrist camera needs no hand-eye calibration; ``detail_scale``
    (default: the world's) is the native resolution :meth:`capture_detail` renders.
    """

    def __init__(self, world, name: str = "cam1", depth: bool | None = None, detail_scale: int | None = None):
        if name not in world.cameras:
            from zsip.errors import UnknownNameError

            raise UnknownNameError("camera", name, world.cameras)
        self.world, self.name = world, name
        self.depth = (name == "cam1") if depth is None else depth
        self.detail_scale = detail_scale or world.config.detail_scale

    def capture(self) -> Frame:
        return self.world.render(self.name, depth=self.depth)

    def capture_detail(self) -> Frame | None:
        return self.world.render(self.name, depth=self.depth, scale=self.detail_scale)

    def close(self) -> None:
        pass


def parse_camera_spec(spec: str) -> tuple[str, str]:
    """``"realsense:SERIAL"`` -> ("realsense", SERIAL); ``"sim"`` / ``"sim:cam2"`` -> ("sim", name).

    Accepted: ``realsense`` (the only RealSense attached), ``realsense:SERIAL``,
    ``sim`` and ``sim:cam1|cam2`` (the simulator's camera).
    """
    kind, _, arg = spec.partition(":")
    kind = kind.strip().lower()
    if kind not in ("realsense", "sim"):
        raise ZsipError(f"unknown camera {spec!r}; cameras: realsense:SERIAL, realsense (the only one attached), "
                        "sim, sim:cam1, sim:cam2")
    return kind, arg.strip()

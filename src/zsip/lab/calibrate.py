"""The calibration procedures behind ``zsip calibrate hand-eye | cam2 | check`` (the maths is
:mod:`zsip.perception.calibration`).

**hand-eye**: from where the wrist camera sees the marker now, the robot
moves the camera to ``n`` poses around it (distances 0.30-0.45 m, tilted
15-35 degrees from straight down, at spread azimuths and rolls; poses outside
the workspace or out of reach are skipped), takes an image at each, detects
the marker and records the TCP pose; :func:`~zsip.perception.calibration.calibrate_hand_eye`
solves for ``T_tcp_cam``. The first estimate of where the marker is comes
from the current view through a nominal mount (the twin's wrist camera, or
the file being replaced), so the marker must be in view at the start.

**cam2**: the wrist camera locates the marker (through the hand-eye
calibration) from the current pose; cam2 sees the same marker; their
composition is cam2's pose. Put the marker where both see it, ideally 30-60 cm
in front of cam2 and facing it.

**check**: projects the marker's corners with the calibration into the
wrist camera's image now (or cam2's) and reports the pixel error.
"""

from __future__ import annotations

import logging
from collections.abc import Callable

import numpy as np

from zsip.perception.calibration import (
    CalibrationError,
    CheckResult,
    FixedCameraResult,
    HandEyeResult,
    MarkerView,
    calibrate_fixed_camera,
    calibrate_hand_eye,
    check_projection,
    view_from_image,
)
from zsip.sim.poses import look_at_pose

log = logging.getLogger(__name__)


def robot_mount(robot) -> np.ndarray:
    """The robot's nominal wrist-camera mount ``T_tcp_cam``: its own (a FrankaRobot) or the simulator's."""
    if getattr(robot, "T_tcp_cam", None) is not None:
        return np.asarray(robot.T_tcp_cam, float)
    cam = robot.world.camera_info("cam1").T_base_cam
    return np.linalg.inv(robot.tcp_pose()) @ cam


def calibration_poses(marker_xyz, n: int, seed: int = 0, distance=(0.30, 0.45), tilt_deg=(15.0, 35.0)) -> list:
    """``n`` camera poses (OpenCV optical frame) looking at the marker from around it, spread in azimuth and roll."""
    rng = np.random.default_rng(seed)
    m = np.asarray(marker_xyz, float)
    out = []
    for k in range(n):
        az = 2 * np.pi * (k + rng.uniform(0.0, 0.5)) / n
        tilt = np.radians(rng.uniform(*tilt_deg))
        d = rng.uniform(*distance)
        pos = m + d * np.array([np.sin(tilt) * np.cos(az), np.sin(tilt) * np.sin(az), np.cos(tilt)])
        roll = rng.uniform(-0.6, 0.6)
        up = (np.cos(roll), np.sin(roll), 0.0)  # image top towards +x (the far side), rolled
        aim = m + np.r_[rng.normal(0.0, 0.02, 2), 0.0]
        out.append(look_at_pose(pos, aim, up))
    return out


def _view(robot, camera, size, marker_id) -> MarkerView | None:
    frame = camera.capture()
    dist = getattr(camera, "dist_coeffs", None)
    return view_from_image(frame.rgb, frame.camera.K, size, marker_id, T_base_tcp=robot.tcp_pose(), dist=dist)


def locate_marker(robot, camera, size: float, marker_id: int, T_tcp_cam: np.ndarray) -> np.ndarray:
    """The marker's base-frame pose from the wrist camera's view now, through ``T_tcp_cam``."""
    view = _view(robot, camera, size, marker_id)
    if view is None:
        raise CalibrationError(f"the wrist camera does not see the marker (DICT_4X4_50 id {marker_id}) from here; "
                               "move the arm (guiding mode) so that it does, then run again")
    return view.T_base_tcp @ T_tcp_cam @ view.T_cam_marker


def hand_eye(robot, camera, size: float, marker_id: int = 0, n: int = 12, seed: int = 0, method: str = "park",
             progress: Callable[[str], None] = log.info) -> tuple[HandEyeResult, list[MarkerView]]:
    """Run the hand-eye procedure (module docstring) and solve; returns the result and the views used."""
    M0 = locate_marker(robot, camera, size, marker_id, robot_mount(robot))
    progress(f"marker near ({M0[0, 3]:.3f}, {M0[1, 3]:.3f}, {M0[2, 3]:.3f}) through the nominal mount")
    views: list[MarkerView] = []
    first = _view(robot, camera, size, marker_id)
    if first is not None:
        views.append(first)
    for k, pose in enumerate(calibration_poses(M0[:3, 3], n, seed)):
        res = robot.move_camera(pose)
        if not res.ok:
            progress(f"pose {k + 1}/{n}: skipped ({res.failure.value}: {res.reason})")
            continue
        view = _view(robot, camera, size, marker_id)
        if view is None:
            progress(f"pose {k + 1}/{n}: the marker is not in view; skipped")
            continue
        views.append(view)
        progress(f"pose {k + 1}/{n}: marker seen ({len(views)} views)")
    home = robot.home()
    if not home.ok:
        progress(f"returning home failed: {home.reason}")
    if len(views) < 4:
        raise CalibrationError(f"only {len(views)} views saw the marker; hand-eye calibration needs at least 4 "
                               "(check that the marker is inside the workspace and in view)")
    return calibrate_hand_eye(views, size, method=method, marker_id=marker_id), views


def cam2(robot, camera, cam2_camera, T_tcp_cam: np.ndarray, size: float, marker_id: int = 0,
         shots: int = 5) -> FixedCameraResult:
    """cam2's pose: the marker located by the wrist camera (hand-eye) and seen by cam2 (averaged over ``shots``)."""
    M = locate_marker(robot, camera, size, marker_id, T_tcp_cam)
    views = []
    for _ in range(shots):
        frame = cam2_camera.capture()
        v = view_from_image(frame.rgb, frame.camera.K, size, marker_id, dist=getattr(cam2_camera, "dist_coeffs", None))
        if v is not None:
            views.append(v)
    if not views:
        raise CalibrationError(f"cam2 does not see the marker (DICT_4X4_50 id {marker_id}); put it where both "
                               "cameras see it")
    return calibrate_fixed_camera(views, M, size, marker_id)


def check(robot, camera, T_base_marker: np.ndarray, size: float, marker_id: int = 0, *,
          T_tcp_cam: np.ndarray | None = None, T_base_cam: np.ndarray | None = None, poses: int = 0,
          seed: int = 100) -> list[CheckResult]:
    """The marker's corners projected through a calibration, against those detected: one result per view.

    The wrist camera (``T_tcp_cam``) is checked from where it is and from
    ``poses`` new poses around the marker (other than the calibration's); a
    fixed camera (``T_base_cam``) from its one view.
    """
    if (T_tcp_cam is None) == (T_base_cam is None):
        raise CalibrationError("check one camera: the wrist camera (its T_tcp_cam) or a fixed one (its T_base_cam)")
    dist = getattr(camera, "dist_coeffs", None)

    def one() -> CheckResult:
        frame = camera.capture()
        T = robot.tcp_pose() @ T_tcp_cam if T_tcp_cam is not None else T_base_cam
        return check_projection(frame.rgb, frame.camera.K, T, T_base_marker, size, marker_id, dist)

    out = [one()]
    if T_tcp_cam is not None:
        for pose in calibration_poses(T_base_marker[:3, 3], poses, seed):
            if robot.move_camera(pose).ok:
                try:
                    out.append(one())
                except CalibrationError:
                    pass
        if poses:
            robot.home()
    return out


def describe_hand_eye(r: HandEyeResult) -> str:
    t = r.T_tcp_cam[:3, 3] * 1000
    return (f"hand-eye ({r.method}, {r.n_views} views): camera at ({t[0]:.1f}, {t[1]:.1f}, {t[2]:.1f}) mm in the TCP "
            f"frame; residual {r.reprojection_px:.2f} px RMS, marker spread {r.position_mm:.2f} mm / "
            f"{r.rotation_deg:.3f} deg RMS")


__all__ = ["calibration_poses", "cam2", "check", "describe_hand_eye", "hand_eye", "locate_marker", "robot_mount"]

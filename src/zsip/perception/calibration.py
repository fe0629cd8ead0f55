"""Lab calibration with the table's ArUco marker: hand-eye (wrist camera), a fixed camera (cam2), and a check.

Frames (base frame: the Panda's ``link0``; camera frames: OpenCV optical):

* ``T_tcp_cam`` — the wrist camera in the TCP frame (libfranka's end-effector
  frame; the twin's ``panda/tcp`` site). The hand-eye result.
* ``T_base_marker`` — the marker on the table (the frame of
  :mod:`zsip.perception.grid`: centre, x along its top edge, z up).
* ``T_base_cam`` — a fixed camera (cam2).

**Hand-eye** (:func:`calibrate_hand_eye`): the wrist camera sees the marker
from N robot poses (an eye-in-hand AX = XB problem). Each view's marker pose
comes from ``solvePnP`` (``SOLVEPNP_IPPE_SQUARE``, sub-pixel corners), OpenCV's
``calibrateHandEye`` (Park-Martin by default) gives the first estimate, and a
least-squares refinement over the marker corners' reprojection in every view
(``T_tcp_cam`` and ``T_base_marker`` together, 12 parameters) gives the
result: a single-marker PnP rotation is noisy about the marker's in-plane
axes, and the corners are what was measured. The residual is reported three
ways: RMS corner reprojection (px) and the spread of the marker's base-frame
pose over the views (position mm, rotation degrees).

**cam2** (:func:`calibrate_fixed_camera`): ``T_base_cam = T_base_marker @
inv(T_cam_marker)`` with ``T_base_marker`` from the hand-eye calibration (the
marker where both cameras see it) and ``T_cam_marker`` from cam2's image,
averaged over the views given.

**Check** (:func:`check_projection`): projects the marker's corners through a
calibration and compares them with the corners detected in an image: the
pixel error a lab can read before trusting the robot's aim.

Calibrations are YAML files (:func:`save_calibration`, :func:`load_calibration`).
"""

from __future__ import annotations

import datetime as _dt
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from zsip.errors import ZsipError
from zsip.extras import require
from zsip.perception.camera import check_transform
from zsip.perception.grid import detect_marker

#: OpenCV's hand-eye methods by the names a YAML file and the CLI use
HAND_EYE_METHODS = {"tsai": cv2.CALIB_HAND_EYE_TSAI, "park": cv2.CALIB_HAND_EYE_PARK,
                    "horaud": cv2.CALIB_HAND_EYE_HORAUD, "andreff": cv2.CALIB_HAND_EYE_ANDREFF,
                    "daniilidis": cv2.CALIB_HAND_EYE_DANIILIDIS}


class CalibrationError(ZsipError):
    """Too few or degenerate views, a marker not seen, or a calibration file that does not hold what it should."""


def marker_object_points(size_m: float) -> np.ndarray:
    """The marker's corners in its own frame, in the order :func:`~zsip.perception.grid.detect_marker` gives them."""
    h = size_m / 2
    return np.array([[-h, h, 0], [h, h, 0], [h, -h, 0], [-h, -h, 0]], dtype=np.float64)


@dataclass(frozen=True)
class MarkerView:
    """One calibration view: where the TCP was (``T_base_tcp``; identity for a fixed camera) and what the camera saw.

    ``corners`` are the marker's 4 sub-pixel image corners (TL, TR, BR, BL);
    ``T_cam_marker`` their PnP pose.
    """

    T_base_tcp: np.ndarray
    corners: np.ndarray
    T_cam_marker: np.ndarray
    K: np.ndarray
    dist: np.ndarray = field(default_factory=lambda: np.zeros(5))


def view_from_image(rgb: np.ndarray, K: np.ndarray, marker_size_m: float, marker_id: int = 0,
                    T_base_tcp: np.ndarray | None = None, dist: np.ndarray | None = None) -> MarkerView | None:
    """Detect the marker in ``rgb`` and make a :class:`MarkerView`; None where it is not seen."""
    found = detect_marker(rgb, K, marker_size_m, marker_id, dist)
    if found is None:
        return None
    return MarkerView(np.eye(4) if T_base_tcp is None else np.asarray(T_base_tcp, float), found.corners,
                      found.T_cam_marker, np.asarray(K, float), np.zeros(5) if dist is None else np.asarray(dist, float))


def view_from_pose(T_base_tcp, T_cam_marker, K, marker_size_m: float, pixel_noise: float = 0.0,
                   rng: np.random.Generator | None = None) -> MarkerView:
    """A view made from known poses (simulated calibration data): corners projected, ``pixel_noise`` px added,
    and the PnP pose re-estimated from those corners, as a real image would give it."""
    obj = marker_object_points(marker_size_m)
    T = np.asarray(T_cam_marker, float)
    pc = obj @ T[:3, :3].T + T[:3, 3]
    uv = (pc @ np.asarray(K).T)[:, :2] / pc[:, 2:3]
    if pixel_noise > 0:
        uv = uv + (rng or np.random.default_rng()).normal(0.0, pixel_noise, uv.shape)
    ok, rvec, tvec = cv2.solvePnP(obj, uv, np.asarray(K, float), np.zeros(5), flags=cv2.SOLVEPNP_IPPE_SQUARE)
    if not ok:
        raise CalibrationError("solvePnP failed on a simulated view")
    Tp = np.eye(4)
    Tp[:3, :3] = cv2.Rodrigues(rvec)[0]
    Tp[:3, 3] = tvec.ravel()
    return MarkerView(np.asarray(T_base_tcp, float), uv, Tp, np.asarray(K, float))


# ------------------------------------------------------------------ small SE(3) helpers
def _to_vec(T: np.ndarray) -> np.ndarray:
    return np.concatenate([Rotation.from_matrix(T[:3, :3]).as_rotvec(), T[:3, 3]])


def _from_vec(v: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec(v[:3]).as_matrix()
    T[:3, 3] = v[3:]
    return T


def mean_pose(Ts) -> np.ndarray:
    """The average of rigid transforms (chordal mean rotation, mean translation)."""
    Ts = [np.asarray(T, float) for T in Ts]
    out = np.eye(4)
    out[:3, :3] = Rotation.from_matrix(np.array([T[:3, :3] for T in Ts])).mean().as_matrix()
    out[:3, 3] = np.mean([T[:3, 3] for T in Ts], axis=0)
    return out


def pose_error(A: np.ndarray, B: np.ndarray) -> tuple[float, float]:
    """(translation mm, rotation degrees) between two rigid transforms."""
    dt = float(np.linalg.norm(A[:3, 3] - B[:3, 3])) * 1000.0
    dR = Rotation.from_matrix(A[:3, :3].T @ B[:3, :3]).magnitude()
    return dt, float(np.degrees(dR))


def _project(K, dist, T_cam_marker, obj) -> np.ndarray:
    rvec = cv2.Rodrigues(T_cam_marker[:3, :3])[0]
    uv, _ = cv2.projectPoints(obj, rvec, T_cam_marker[:3, 3], K, dist)
    return uv.reshape(-1, 2)


# ------------------------------------------------------------------ hand-eye
@dataclass
class HandEyeResult:
    """The wrist camera's mount ``T_tcp_cam`` and the marker's ``T_base_marker``, with their residuals."""

    T_tcp_cam: np.ndarray
    T_base_marker: np.ndarray
    reprojection_px: float  # RMS over every corner of every view
    position_mm: float  # RMS spread of the marker's base-frame position over the views
    rotation_deg: float  # RMS spread of its orientation
    n_views: int
    method: str
    marker_size_m: float
    marker_id: int = 0

    def to_dict(self) -> dict:
        return {"kind": "hand_eye", "T_tcp_cam": self.T_tcp_cam.tolist(), "T_base_marker": self.T_base_marker.tolist(),
                "marker": {"id": self.marker_id, "size_m": self.marker_size_m},
                "residual": {"reprojection_px_rms": round(self.reprojection_px, 4),
                             "marker_position_mm_rms": round(self.position_mm, 4),
                             "marker_rotation_deg_rms": round(self.rotation_deg, 4)},
                "n_views": self.n_views, "method": self.method}


def _check_views(views: list[MarkerView], need: int, what: str) -> None:
    if len(views) < need:
        raise CalibrationError(f"{what} needs the marker seen in at least {need} views, got {len(views)}")


def marker_spread(views: list[MarkerView], T_tcp_cam: np.ndarray) -> tuple[np.ndarray, float, float]:
    """Each view's marker pose in the base frame through ``T_tcp_cam``: (mean, RMS position mm, RMS rotation deg)."""
    Ms = [v.T_base_tcp @ T_tcp_cam @ v.T_cam_marker for v in views]
    M = mean_pose(Ms)
    errs = np.array([pose_error(M, m) for m in Ms])
    return M, float(np.sqrt((errs[:, 0] ** 2).mean())), float(np.sqrt((errs[:, 1] ** 2).mean()))


def calibrate_hand_eye(views: list[MarkerView], marker_size_m: float, method: str = "park", refine: bool = True,
                       marker_id: int = 0) -> HandEyeResult:
    """``T_tcp_cam`` from views of a fixed marker taken at different robot poses (see the module's docstring).

    Needs at least 3 views with rotations about different axes; 10-20 views
    with the camera tilted 15-35 degrees around the marker give mm accuracy.
    """
    _check_views(views, 3, "hand-eye calibration")
    if method not in HAND_EYE_METHODS:
        raise CalibrationError(f"unknown hand-eye method {method!r}; methods: {', '.join(HAND_EYE_METHODS)}")
    rot = [Rotation.from_matrix(v.T_base_tcp[:3, :3]) for v in views]
    spread = max((rot[0].inv() * r).magnitude() for r in rot[1:])
    if np.degrees(spread) < 5.0:
        raise CalibrationError(f"the views' hand orientations differ by at most {np.degrees(spread):.1f} degrees; "
                               "hand-eye calibration needs the camera tilted differently (at least 5 degrees apart, "
                               "ideally 15-35) around the marker")
    R_g2b = [v.T_base_tcp[:3, :3] for v in views]
    t_g2b = [v.T_base_tcp[:3, 3] for v in views]
    R_t2c = [v.T_cam_marker[:3, :3] for v in views]
    t_t2c = [v.T_cam_marker[:3, 3] for v in views]
    R, t = cv2.calibrateHandEye(R_g2b, t_g2b, R_t2c, t_t2c, method=HAND_EYE_METHODS[method])
    X = np.eye(4)
    X[:3, :3], X[:3, 3] = R, np.ravel(t)
    M, _, _ = marker_spread(views, X)
    name = method
    if refine:
        X, M = _refine(views, X, M, marker_size_m)
        name = f"{method}+reprojection"
    _, pos_mm, rot_deg = marker_spread(views, X)
    px = _rms_reprojection(views, X, M, marker_size_m)
    return HandEyeResult(X, M, px, pos_mm, rot_deg, len(views), name, marker_size_m, marker_id)


def _rms_reprojection(views, X, M, size) -> float:
    obj = marker_object_points(size)
    res = [(_project(v.K, v.dist, np.linalg.inv(v.T_base_tcp @ X) @ M, obj) - v.corners).ravel() for v in views]
    return float(np.sqrt(np.mean(np.concatenate(res) ** 2)))


def _refine(views, X0, M0, size) -> tuple[np.ndarray, np.ndarray]:
    """Least squares over every view's corner reprojection, ``T_tcp_cam`` and ``T_base_marker`` together."""
    obj = marker_object_points(size)

    def residuals(p):
        X, M = _from_vec(p[:6]), _from_vec(p[6:])
        return np.concatenate([(_project(v.K, v.dist, np.linalg.inv(v.T_base_tcp @ X) @ M, obj) - v.corners).ravel()
                               for v in views])

    sol = least_squares(residuals, np.concatenate([_to_vec(X0), _to_vec(M0)]), method="lm", x_scale="jac")
    return _from_vec(sol.x[:6]), _from_vec(sol.x[6:])


# ------------------------------------------------------------------ a fixed camera
@dataclass
class FixedCameraResult:
    T_base_cam: np.ndarray
    reprojection_px: float
    n_views: int
    marker_size_m: float
    marker_id: int = 0

    def to_dict(self) -> dict:
        return {"kind": "fixed_camera", "T_base_cam": self.T_base_cam.tolist(),
                "marker": {"id": self.marker_id, "size_m": self.marker_size_m},
                "residual": {"reprojection_px_rms": round(self.reprojection_px, 4)}, "n_views": self.n_views}


def calibrate_fixed_camera(views: list[MarkerView], T_base_marker: np.ndarray, marker_size_m: float,
                           marker_id: int = 0) -> FixedCameraResult:
    """A fixed camera's ``T_base_cam`` from its views of the marker, whose base-frame pose ``T_base_marker`` is known."""
    _check_views(views, 1, "a fixed camera's calibration")
    M = check_transform(T_base_marker, "T_base_marker")
    T = mean_pose([M @ np.linalg.inv(v.T_cam_marker) for v in views])
    obj = marker_object_points(marker_size_m)
    res = np.concatenate([(_project(v.K, v.dist, np.linalg.inv(T) @ M, obj) - v.corners).ravel() for v in views])
    return FixedCameraResult(T, float(np.sqrt(np.mean(res ** 2))), len(views), marker_size_m, marker_id)


# ------------------------------------------------------------------ the check
@dataclass
class CheckResult:
    mean_px: float
    max_px: float
    predicted: np.ndarray  # 4x2
    detected: np.ndarray  # 4x2

    def to_dict(self) -> dict:
        return {"mean_px": round(self.mean_px, 3), "max_px": round(self.max_px, 3),
                "predicted": self.predicted.round(2).tolist(), "detected": self.detected.round(2).tolist()}


def check_projection(rgb: np.ndarray, K: np.ndarray, T_base_cam: np.ndarray, T_base_marker: np.ndarray,
                     marker_size_m: float, marker_id: int = 0, dist: np.ndarray | None = None) -> CheckResult:
    """Project the marker's corners with the calibration and compare them with the corners detected in ``rgb``."""
    found = detect_marker(rgb, K, marker_size_m, marker_id, dist)
    if found is None:
        raise CalibrationError(f"the marker (DICT_4X4_50 id {marker_id}) is not visible in the check image")
    T = np.linalg.inv(check_transform(T_base_cam, "T_base_cam")) @ check_transform(T_base_marker, "T_base_marker")
    pred = _project(np.asarray(K, float), np.zeros(5) if dist is None else dist, T, marker_object_points(marker_size_m))
    err = np.linalg.norm(pred - found.corners, axis=1)
    return CheckResult(float(err.mean()), float(err.max()), pred, found.corners)


# ------------------------------------------------------------------ files
def save_calibration(path: Path, result: HandEyeResult | FixedCameraResult | dict) -> Path:
    """Write a calibration as YAML (the transforms as 4x4 lists, metres), with the date it was made."""
    yaml = require("yaml")
    data = result if isinstance(result, dict) else result.to_dict()
    data = {**data, "created": _dt.datetime.now().isoformat(timespec="seconds")}
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def load_calibration(path: Path, kind: str | None = None) -> dict:
    """Read a calibration YAML; the transforms come back as 4x4 arrays (checked). ``kind``: what it must be."""
    yaml = require("yaml")
    path = Path(path)
    if not path.is_file():
        raise CalibrationError(f"calibration file {path} does not exist (make it with `zsip calibrate`)")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise CalibrationError(f"{path} is not YAML: {exc}") from exc
    if not isinstance(data, dict) or "kind" not in data:
        raise CalibrationError(f"{path} is not a zsip calibration (no 'kind' field)")
    if kind is not None and data["kind"] != kind:
        raise CalibrationError(f"{path} is a {data['kind']} calibration, expected {kind}")
    for key in ("T_tcp_cam", "T_base_marker", "T_base_cam"):
        if key in data:
            try:
                data[key] = check_transform(np.asarray(data[key], float), f"{path}: {key}")
            except (ValueError, TypeError) as exc:
                raise CalibrationError(f"{path}: {key} is not a 4x4 matrix of numbers") from exc
    return data

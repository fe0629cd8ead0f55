"""The ArUco marker that anchors the table grid, found in the image (never read from the simulator).

``detect_marker`` gives ``T_cam_marker``; with the camera's pose
``T_base_cam`` the marker's base-frame pose is ``T_base_cam @ T_cam_marker``
(the paper's V^B = T^B_C T^C_M V^M).

The marker frame is OpenCV's: origin at the square's centre, x along its top
edge (to the right when the marker is seen upright), y towards its top edge,
z out of the printed face (up from the table).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from zsip.errors import ZsipError
from zsip.sim.poses import observe_pose
from zsip.types import Pose

ARUCO_DICT = cv2.aruco.DICT_4X4_50


@dataclass(frozen=True)
class MarkerPose:
    marker_id: int
    corners: np.ndarray  # 4x2 sub-pixel image corners (TL, TR, BR, BL of the marker)
    T_cam_marker: np.ndarray  # 4x4
    reprojection_px: float


def _detector() -> cv2.aruco.ArucoDetector:
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    params.cornerRefinementWinSize = 5
    params.cornerRefinementMinAccuracy = 0.01
    # OpenCV 5's default (0.125 of the perimeter) drops the black square as "too close" to the outline of the
    # white paper round it wherever the table is darker than the paper (a wooden desk): 0.05, OpenCV 4's value
    params.minMarkerDistanceRate = 0.05
    return cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(ARUCO_DICT), params)


def detect_marker(rgb: np.ndarray, K: np.ndarray, size_m: float, marker_id: int = 0,
                  dist: np.ndarray | None = None) -> MarkerPose | None:
    """Find marker ``marker_id`` of side ``size_m`` in ``rgb`` and estimate its pose; None if not seen.

    Sub-pixel corners, then ``solvePnP`` with ``SOLVEPNP_IPPE_SQUARE`` (the
    planar-square solver that replaced ``estimatePoseSingleMarkers``).
    """
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ZsipError(f"detect_marker needs an HxWx3 RGB image, got shape {rgb.shape}")
    gray = cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2GRAY)
    corners, ids, _ = _detector().detectMarkers(gray)
    if ids is None or len(ids) == 0:
        return None
    for c, i in zip(corners, np.asarray(ids).ravel()):
        if int(i) != marker_id:
            continue
        img = c.reshape(4, 2).astype(np.float64)
        h = size_m / 2
        # the corner order SOLVEPNP_IPPE_SQUARE requires (TL, TR, BR, BL with y up)
        obj = np.array([[-h, h, 0], [h, h, 0], [h, -h, 0], [-h, -h, 0]], dtype=np.float64)
        dist = np.zeros(5) if dist is None else dist
        ok, rvec, tvec = cv2.solvePnP(obj, img, K, dist, flags=cv2.SOLVEPNP_IPPE_SQUARE)
        if not ok:
            return None
        proj, _ = cv2.projectPoints(obj, rvec, tvec, K, dist)
        err = float(np.linalg.norm(proj.reshape(4, 2) - img, axis=1).mean())
        T = np.eye(4)
        T[:3, :3] = cv2.Rodrigues(rvec)[0]
        T[:3, 3] = tvec.ravel()
        return MarkerPose(int(i), img, T, err)
    return None


# ----------------------------------------------------------------- the table grid
@dataclass(frozen=True)
class GridSpec:
    """The paper's table grid: ``cells`` x ``cells`` squares of ``cell_m``, corner [0; 0] at the marker's centre.

    Coordinates ``[x; y]`` follow the paper's conventions: x runs from the base
    of the table (the robot's side, x = 0) to its top (x = cells); y runs from
    the right of the table (y = 0) to its left (y = cells). With the marker
    printed upright as seen from the robot at the table's base-right corner,
    these are the marker's own x and y axes. Values are continuous, given to
    one decimal.
    """

    cells: int = 5
    cell_m: float = 0.09
    marker_size_m: float = 0.09
    marker_id: int = 0


class TableGrid:
    """Grid <-> base frame <-> pixels, through the marker's estimated pose: V^B = T^B_C T^C_M V^M."""

    def __init__(self, marker: MarkerPose, camera, spec: GridSpec = GridSpec()):
        self.marker, self.camera, self.spec = marker, camera, spec
        self.T_base_marker = camera.T_base_cam @ marker.T_cam_marker

    @classmethod
    def from_frame(cls, frame, spec: GridSpec = GridSpec()) -> TableGrid:
        """Detect the marker in ``frame`` (a zsip Frame) and anchor the grid on it."""
        found = detect_marker(frame.rgb, frame.camera.K, spec.marker_size_m, spec.marker_id)
        if found is None:
            raise ZsipError(f"the ArUco marker (DICT_4X4_50 id {spec.marker_id}) is not visible in this image; "
                            "the grid needs it in view")
        return cls(found, frame.camera, spec)

    def to_base(self, gx: float, gy: float, z: float = 0.0) -> np.ndarray:
        """Base-frame point of grid coordinate [gx; gy], ``z`` metres above the marker's plane."""
        s = self.spec.cell_m
        return (self.T_base_marker @ np.array([gx * s, gy * s, z, 1.0]))[:3]

    def from_base(self, p) -> tuple[float, float]:
        q = np.linalg.inv(self.T_base_marker) @ np.array([p[0], p[1], p[2], 1.0])
        return float(q[0] / self.spec.cell_m), float(q[1] / self.spec.cell_m)

    def to_pixel(self, gx: float, gy: float, z: float = 0.0) -> np.ndarray:
        return self.camera.project(self.to_base(gx, gy, z))[0]

    def from_pixel(self, pixel) -> tuple[float, float]:
        """Grid coordinate of the table point seen at ``pixel`` (the ray meets the marker's plane)."""
        K_inv = np.linalg.inv(self.camera.K)
        d_cam = K_inv @ np.array([pixel[0], pixel[1], 1.0])
        T_marker_cam = np.linalg.inv(self.marker.T_cam_marker)
        o = T_marker_cam[:3, 3]
        d = T_marker_cam[:3, :3] @ d_cam
        if abs(d[2]) < 1e-9:
            raise ValueError(f"pixel {tuple(pixel)} looks along the table, not at it")
        s = -o[2] / d[2]
        hit = o + s * d
        return float(hit[0] / self.spec.cell_m), float(hit[1] / self.spec.cell_m)

    def vertices(self, step: float = 1.0) -> list[tuple[float, float]]:
        n = self.spec.cells
        vals = np.round(np.arange(0.0, n + 1e-9, step), 6)
        return [(float(x), float(y)) for x in vals for y in vals]

    @staticmethod
    def label(gx: float, gy: float) -> str:
        """The paper's label of a grid coordinate, e.g. ``[3.5; 1.0]``."""
        return f"[{gx:.1f}; {gy:.1f}]"

    def contains(self, gx: float, gy: float) -> bool:
        n = self.spec.cells
        return 0.0 <= gx <= n and 0.0 <= gy <= n

    def zoom(self, rgb: np.ndarray, centre: tuple[float, float], half_cells: float = 1.0, size: int = 480):
        """A ``size`` x ``size`` close-up of the image around grid point ``centre`` (for precise choices).

        Returns ``(crop, to_image)``: the crop and a function mapping a crop pixel
        back to a pixel of the full image (so a choice made in the crop maps
        through :meth:`from_pixel` to the grid and the base frame).
        """
        cx, cy = centre
        corners = np.array([self.to_pixel(cx + a * half_cells, cy + b * half_cells)
                            for a in (-1, 1) for b in (-1, 1)])
        x0, y0 = corners.min(axis=0)
        x1, y1 = corners.max(axis=0)
        side = max(x1 - x0, y1 - y0, 8.0)
        mx, my = (x0 + x1) / 2, (y0 + y1) / 2
        scale = size / side
        A = np.array([[scale, 0, size / 2 - scale * mx], [0, scale, size / 2 - scale * my]])
        crop = cv2.warpAffine(np.ascontiguousarray(rgb), A, (size, size), flags=cv2.INTER_LINEAR,
                              borderMode=cv2.BORDER_CONSTANT, borderValue=(0, 0, 0))

        def to_image(p) -> np.ndarray:
            return np.array([(p[0] - A[0, 2]) / scale, (p[1] - A[1, 2]) / scale])

        def to_crop(p) -> np.ndarray:
            return np.array([A[0, 0] * p[0] + A[0, 2], A[1, 1] * p[1] + A[1, 2]])

        crop_info = {"to_image": to_image, "to_crop": to_crop, "scale": scale}
        return crop, crop_info


# ----------------------------------------------------------------- the 3-D observe cube
@dataclass(frozen=True)
class CubeChoice:
    """A camera move chosen on the observe cube: the paper's vertex_x, vertex_y (grid units), vertex_z, orient_x."""

    vertex_x: float
    vertex_y: float
    vertex_z: int  # layer: 0 table (blue), 1 at 10 cm (black), 2 at 20 cm (green)
    orient_x: int  # 0: roll 0, 1: roll +35 (towards the base of the table), 2: roll -35 (towards its top)


class ObserveCube:
    """The paper's 3-D cube for camera moves: a 3 x 3 grid over the table grid's area, in three layers.

    The camera looks **at** the chosen vertex of the chosen layer: its optical
    axis passes through that point, from ``height`` (35 cm) above it, rolled
    by the chosen orientation (at roll 0 straight down, the paper's "35 cm
    above the vertex"; rolled 35 degrees it stands 24.5 cm to the side, so
    that it still looks at the point it was aimed at, not 24.5 cm past it).
    """

    LAYERS_M = (0.0, 0.10, 0.20)
    LAYER_COLOURS = ((40, 90, 230), (20, 20, 20), (40, 170, 60))  # blue, black, green as in the paper
    ROLLS_DEG = (0.0, 35.0, -35.0)

    def __init__(self, grid: TableGrid, divisions: int = 3, height: float = 0.35):
        self.grid, self.divisions, self.height = grid, divisions, height

    def vertices(self) -> list[tuple[float, float]]:
        n = self.grid.spec.cells
        vals = np.linspace(0.0, n, self.divisions + 1)
        return [(float(x), float(y)) for x in vals for y in vals]

    def check(self, choice: CubeChoice) -> None:
        n = self.grid.spec.cells
        if not (0 <= choice.vertex_x <= n and 0 <= choice.vertex_y <= n):
            raise ValueError(f"vertex [{choice.vertex_x}; {choice.vertex_y}] is outside the cube's 0-{n} range")
        if choice.vertex_z not in (0, 1, 2):
            raise ValueError(f"vertex_z must be 0, 1 or 2 (table, 10 cm, 20 cm), got {choice.vertex_z}")
        if choice.orient_x not in (0, 1, 2):
            raise ValueError(f"orient_x must be 0, 1 or 2 (roll 0, +35, -35 degrees), got {choice.orient_x}")

    def camera_pose(self, choice: CubeChoice) -> Pose:
        """The cam1 optical-frame pose (base frame) of a cube choice."""
        self.check(choice)
        point = self.look_at(choice)
        pose = observe_pose(point, self.ROLLS_DEG[choice.orient_x], self.height)
        axis = pose.matrix()[:3, 2]
        # back along the optical axis to ``height`` above the point: the axis passes through it
        pos = point - axis * (self.height / max(-axis[2], 1e-6))
        return Pose(tuple(float(v) for v in pos), pose.quat)

    def look_at(self, choice: CubeChoice) -> np.ndarray:
        """The base-frame point a choice aims the camera at: the vertex at its layer's height."""
        self.check(choice)
        return self.grid.to_base(choice.vertex_x, choice.vertex_y, self.LAYERS_M[choice.vertex_z])

"""Where the table is free: the other objects in view, from what a real RGB-D camera and a segmenter give.

Every method (ZS-IP and its variants, MOKA-style, PIVOT-style) decides some
things by "where is free table" — which way a push line runs, where a push
may start, where a grasped object may be put down. This module is the one
answer they all share, built only from what a lab has on a real robot:

* **depth above the table plane** — every pixel's depth is cast into the
  base frame with the camera's intrinsics and pose (``T_base_cam``, known
  from the arm's kinematics and the hand-eye calibration); its height above
  the table plane says whether something stands there. The plane is the
  base frame's z = 0 (the table top, from how the robot is mounted) by
  default, or the one the ArUco marker gives in the image
  (:meth:`TablePlane.from_marker`);
* **the masks a** :class:`~zsip.perception.segment.Segmenter` **returns** for
  the objects the Perception Analyser listed (:func:`listed_masks`), which
  adds what depth alone misses (a flat object, a black or shiny one a depth
  camera sees as a hole);

minus the target's own mask, dilated (:func:`obstacle_mask`). Nothing here
reads the simulator's segmentation (``Frame.seg`` / ``Frame.labels``): that
is the privileged side's (oracle, tasks, expert) and the segmenters' alone.

Defaults, chosen for the benchmark's camera (cam1, 0.5 m above the table):

* ``min_height_m`` 8 mm — above the marker (0.5 mm), a sheet of paper and an
  open box's floor (6 mm, a place to put things), below the lowest object
  (a 9.6 mm Lego brick). On a real camera raise it above the depth noise
  (a RealSense D435 at 0.5 m: 2-4 mm).
* ``max_height_m`` 0.30 m and ``min_range_m`` 0.15 m — higher than any object
  on the table, or nearer than a RealSense measures, is the robot's own
  fingers (they are in cam1's view, about 8 cm in front of it), not a
  table obstacle.
* ``dilate_m`` 5 mm — the target's mask grows this much before it is taken
  out, so that a segmenter's ragged edge leaves no rim of the target behind.
* ``min_area_px`` 30 — specks of depth noise are not obstacles.
* :data:`FREE_RADIUS_M` 1 cm — a point is free table (a fingertip may come
  down there, an object may be put there) when no obstacle lies this close
  (:func:`free_at`, :func:`nearest_free`; :func:`free_radius_px` in pixels).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import cv2
import numpy as np

from zsip.errors import ZsipError
from zsip.perception.geometry import metres_to_pixels
from zsip.perception.grid import MarkerPose
from zsip.types import CameraInfo, Frame

MIN_HEIGHT_M = 0.008
MAX_HEIGHT_M = 0.30
MIN_RANGE_M = 0.15
DILATE_M = 0.005
MIN_AREA_PX = 30
FREE_RADIUS_M = 0.01  # the closed fingers' half-width: this close to an obstacle is not free table


@dataclass(frozen=True)
class TablePlane:
    """The table top as a plane in the base frame: points ``p`` on it have ``normal @ p == offset``."""

    normal: tuple[float, float, float] = (0.0, 0.0, 1.0)  # unit, pointing up from the table
    offset: float = 0.0

    @classmethod
    def base(cls, z: float = 0.0) -> TablePlane:
        """The horizontal plane at base-frame height ``z`` (the table top is z = 0)."""
        return cls((0.0, 0.0, 1.0), float(z))

    @classmethod
    def from_marker(cls, marker: MarkerPose, camera: CameraInfo, thickness_m: float = 0.0) -> TablePlane:
        """The plane of the marker lying on the table (``thickness_m``: its own thickness, taken off).

        ``marker`` comes from :func:`~zsip.perception.grid.detect_marker` on the
        same image; ``T_base_marker = T_base_cam @ T_cam_marker``, the plane's
        normal is the marker's z axis (out of its printed face, up).
        """
        T = camera.T_base_cam @ marker.T_cam_marker
        n = T[:3, 2] / np.linalg.norm(T[:3, 2])
        if n[2] < 0:  # the printed face seen from below would flip it; the table's normal points up
            n = -n
        return cls(tuple(float(v) for v in n), float(n @ T[:3, 3]) - thickness_m)

    def heights(self, points: np.ndarray) -> np.ndarray:
        """Signed height (m) above the plane of base-frame points (... x 3)."""
        return np.asarray(points, float) @ np.asarray(self.normal, float) - self.offset


def base_points(frame: Frame) -> np.ndarray:
    """Every pixel's depth as a base-frame point, H x W x 3 (NaN where the depth is missing or not positive)."""
    if frame.depth is None:
        raise ZsipError(f"the {frame.camera.name} frame has no depth image: the free table needs an RGB-D camera")
    depth = np.asarray(frame.depth, float)
    h, w = depth.shape
    ys, xs = np.mgrid[0:h, 0:w]
    rays = np.stack([xs, ys, np.ones_like(xs)], axis=-1).astype(float) @ np.linalg.inv(frame.camera.K).T
    z = np.where(np.isfinite(depth) & (depth > 0), depth, np.nan)
    cam = rays * z[..., None]
    R, t = frame.camera.T_base_cam[:3, :3], frame.camera.T_base_cam[:3, 3]
    return cam @ R.T + t


def height_map(frame: Frame, plane: TablePlane | None = None) -> np.ndarray:
    """Height (m) above the table plane seen at every pixel, H x W (NaN where there is no depth)."""
    return (plane or TablePlane.base()).heights(base_points(frame))


def free_radius_px(frame: Frame, target_mask: np.ndarray, radius_m: float = FREE_RADIUS_M) -> float:
    """``radius_m`` in pixels, seen at the depth of the target's pixels (0.5 m where it has none)."""
    target = np.asarray(target_mask, bool)
    vals = frame.depth[target & np.isfinite(frame.depth) & (frame.depth > 0)]
    d = float(np.median(vals)) if vals.size else 0.5
    return metres_to_pixels(radius_m, d, frame.camera)


def _target_px(frame: Frame, target: np.ndarray, dilate_m: float) -> int:
    return max(0, round(free_radius_px(frame, target, dilate_m)))


def dilate(mask: np.ndarray, radius_px: int) -> np.ndarray:
    """``mask`` grown by a disc of ``radius_px`` pixels."""
    mask = np.asarray(mask, bool)
    if radius_px <= 0 or not mask.any():
        return mask.copy()
    k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius_px + 1, 2 * radius_px + 1))
    return cv2.dilate(mask.astype(np.uint8), k).astype(bool)


def obstacle_mask(frame: Frame, target_mask: np.ndarray | None = None, *, also: Iterable[np.ndarray] = (),
                  plane: TablePlane | None = None, min_height_m: float = MIN_HEIGHT_M,
                  max_height_m: float = MAX_HEIGHT_M, min_range_m: float = MIN_RANGE_M,
                  dilate_m: float = DILATE_M, min_area_px: int = MIN_AREA_PX) -> np.ndarray:
    """The pixels (H x W bool) showing something other than the target that stands on the table.

    A pixel is an obstacle when the surface seen there is between
    ``min_height_m`` and ``max_height_m`` above ``plane`` (the base frame's
    z = 0 by default) and at least ``min_range_m`` from the camera, or when
    one of the ``also`` masks (a segmenter's, :func:`listed_masks`) covers it;
    the target's mask, grown by ``dilate_m``, is taken out, and connected
    pieces under ``min_area_px`` pixels are dropped as noise. See the module
    docstring for why the defaults are what they are.
    """
    depth = frame.depth
    if depth is None:
        raise ZsipError(f"the {frame.camera.name} frame has no depth image: obstacles need an RGB-D camera")
    with np.errstate(invalid="ignore"):
        height = height_map(frame, plane)
        near = np.asarray(depth, float) < min_range_m
        out = (height > min_height_m) & (height < max_height_m) & ~near
    for m in also:
        m = np.asarray(m, bool)
        if m.shape != out.shape:
            raise ValueError(f"an obstacle mask is {m.shape[1]}x{m.shape[0]} but the image is "
                             f"{out.shape[1]}x{out.shape[0]}")
        out |= m
    if target_mask is not None:
        target = np.asarray(target_mask, bool)
        if target.shape != out.shape:
            raise ValueError(f"the target mask is {target.shape[1]}x{target.shape[0]} but the image is "
                             f"{out.shape[1]}x{out.shape[0]}")
        out &= ~dilate(target, _target_px(frame, target, dilate_m))
    if min_area_px > 1 and out.any():
        n, lab, stats, _ = cv2.connectedComponentsWithStats(out.astype(np.uint8), connectivity=8)
        keep = np.zeros(n, bool)
        keep[1:] = stats[1:, cv2.CC_STAT_AREA] >= min_area_px
        out = keep[lab]
    return out


def listed_masks(segmenter, frame: Frame, descriptors: Iterable[str], target_mask: np.ndarray | None = None,
                 target_label: str | None = None, max_overlap: float = 0.5) -> list[np.ndarray]:
    """The segmenter's best mask for each object the analyser listed, the target left out.

    A descriptor the segmenter cannot find is skipped (the analyser may list
    what is no longer in view). The target is left out by its ``target_label``
    (what the segmenter took it to be) and by overlap: a mask whose pixels lie
    more than ``max_overlap`` on ``target_mask`` is the target under another
    name.
    """
    target = None if target_mask is None else np.asarray(target_mask, bool)
    out: list[np.ndarray] = []
    for d in dict.fromkeys(str(x).strip() for x in descriptors or () if x and str(x).strip()):
        try:
            seg = segmenter.segment(frame, d)[0]
        except (ZsipError, ValueError):
            continue
        m = np.asarray(seg.mask, bool)
        n = int(m.sum())
        if n == 0 or (target_label is not None and seg.label == target_label):
            continue
        if target is not None and (m & target).sum() > max_overlap * n:
            continue
        out.append(m)
    return out


def free_at(obstacles: np.ndarray, points, radius_px: float) -> np.ndarray:
    """For each pixel (x, y) in ``points`` (N x 2): whether no obstacle lies within ``radius_px`` of it.

    A point off the image is free when no obstacle is within reach of it either.
    """
    obstacles = np.asarray(obstacles, bool)
    pts = np.atleast_2d(np.asarray(points, float))
    if not obstacles.any():
        return np.ones(len(pts), bool)
    dist = distance_to(obstacles)
    h, w = obstacles.shape
    xi = np.clip(np.rint(pts[:, 0]).astype(int), 0, w - 1)
    yi = np.clip(np.rint(pts[:, 1]).astype(int), 0, h - 1)
    off = np.hypot(pts[:, 0] - xi, pts[:, 1] - yi)  # how far outside the image a point lies
    return dist[yi, xi] + off > radius_px


def distance_to(obstacles: np.ndarray) -> np.ndarray:
    """Each pixel's distance (px) to the nearest obstacle pixel (0 on one; large where there is none)."""
    obstacles = np.asarray(obstacles, bool)
    if not obstacles.any():
        return np.full(obstacles.shape, np.inf)
    return cv2.distanceTransform((~obstacles).astype(np.uint8), cv2.DIST_L2, 5)


def nearest_free(obstacles: np.ndarray, points, radius_px: float) -> np.ndarray:
    """``points`` (N x 2 pixels), each one that is not :func:`free_at` moved to the nearest pixel that is.

    Points already free are returned unchanged; where no pixel is free the point stays.
    """
    pts = np.array(np.atleast_2d(np.asarray(points, float)))
    ok = free_at(obstacles, pts, radius_px)
    if ok.all():
        return pts
    free = distance_to(obstacles) > radius_px
    ys, xs = np.nonzero(free)
    if xs.size == 0:
        return pts
    cand = np.column_stack([xs, ys]).astype(float)
    for i in np.nonzero(~ok)[0]:
        pts[i] = cand[np.argmin(((cand - pts[i]) ** 2).sum(axis=1))]
    return pts


__all__ = ["DILATE_M", "FREE_RADIUS_M", "MAX_HEIGHT_M", "MIN_AREA_PX", "MIN_HEIGHT_M", "MIN_RANGE_M", "TablePlane",
           "base_points", "dilate", "distance_to", "free_at", "free_radius_px", "height_map", "listed_masks",
           "nearest_free", "obstacle_mask"]

"""From a choice made on the image to a point or pose in the base frame, through depth and the camera pose.

Shared by every method (ZS-IP, MOKA-style, PIVOT-style), so that they differ
in what they ask, never in how a pixel becomes a robot target:

* :func:`push_to_3d` — a push runs on the horizontal plane 1.2 cm below the
  target's top (read from depth), kept between 1.5 and 3.5 cm above the table
  (the fingertips end 9 mm below the TCP: low enough to catch the object,
  high enough to clear what it lies on).
* :func:`grasp_to_3d` — a boundary keypoint is moved 1.5 cm into the object
  (a grasp on the very edge closes one finger on air); the point comes from
  the mask's own depth, the TCP goes to half the object's height (at most
  2 cm below its top), and the closing axis runs across the narrower side of
  the mask's minimum-area rectangle.
* :func:`surface_point` — a place or camera point: the surface seen at a
  pixel (the table, or a low box's floor; a reading off a tall object is not
  a place to put things, so it falls back to the table).
"""

from __future__ import annotations

import cv2
import numpy as np

from zsip.perception.geometry import deproject, mask_depth, metres_to_pixels, point_on_object, point_on_plane
from zsip.perception.pushlines import mask_frame
from zsip.types import Frame, Push

PLACE_MAX_HEIGHT_M = 0.15  # a surface seen higher than this is an object's top, not a place


def object_top(frame: Frame, mask: np.ndarray) -> float:
    """Height (m) of the object's top surface above the table, from the depth of its pixels."""
    ys, xs = np.nonzero(mask)
    step = max(1, len(xs) // 400)
    pts = [deproject((x, y), frame.depth[y, x], frame.camera) for x, y in zip(xs[::step], ys[::step])]
    return float(np.percentile([p[2] for p in pts], 90))


def push_height(top: float) -> float:
    return float(np.clip(top - 0.012, 0.015, 0.035))


def push_to_3d(start_px, end_px, frame: Frame, mask: np.ndarray, obj: str | None = None) -> Push:
    """The straight push from pixel ``start_px`` to ``end_px`` at the target's push height."""
    z = push_height(object_top(frame, mask))
    start = point_on_plane(start_px, frame.camera, z)
    end = point_on_plane(end_px, frame.camera, z)
    return Push(tuple(float(v) for v in start), tuple(float(v) for v in end), obj)


def grasp_yaw(frame: Frame, mask: np.ndarray, z: float) -> float:
    """Closing axis across the narrower side of the mask's minimum-area rectangle, as a base-frame yaw.

    The rectangle (not PCA) keeps the fingers square to a box's faces, even a
    square one, whose principal axes are arbitrary.
    """
    ys, xs = np.nonzero(mask)
    (cx, cy), (w, h), angle = cv2.minAreaRect(np.column_stack([xs, ys]).astype(np.float32))
    a = np.radians(angle)
    side_w = np.array([np.cos(a), np.sin(a)])  # direction of the side of length w
    across = side_w if w <= h else np.array([-side_w[1], side_w[0]])
    c = np.array([cx, cy])
    p = point_on_plane(c - 15 * across, frame.camera, z)
    q = point_on_plane(c + 15 * across, frame.camera, z)
    return float(np.arctan2(q[1] - p[1], q[0] - p[0]))


def grasp_to_3d(xy, kind: str, frame: Frame, mask: np.ndarray, inward_m: float = 0.015):
    """Grasp TCP point and yaw for a keypoint (``kind`` "boundary" is moved ``inward_m`` into the object)."""
    p = np.asarray(xy, float)
    if kind == "boundary":
        c = mask_frame(mask).centroid
        d = mask_depth(p, frame.depth, mask)
        step = metres_to_pixels(inward_m, d, frame.camera)
        gap = np.linalg.norm(c - p)
        p = p + (c - p) * min(1.0, step / max(gap, 1e-6))
    top = object_top(frame, mask)
    surface = point_on_object(p, frame.depth, mask, frame.camera)
    z = max(top / 2, top - 0.02)
    grasp = (float(surface[0]), float(surface[1]), float(z))
    return grasp, grasp_yaw(frame, mask, top)


def surface_point(frame: Frame, pixel) -> tuple[float, float, float]:
    """The point seen at ``pixel`` on the surface there (table, or a low box's floor)."""
    z = 0.0
    if frame.depth is not None:
        h, w = frame.depth.shape
        x, y = int(round(float(pixel[0]))), int(round(float(pixel[1])))
        if 0 <= x < w and 0 <= y < h:
            win = frame.depth[max(0, y - 2):y + 3, max(0, x - 2):x + 3]
            win = win[np.isfinite(win)]
            if win.size:
                zz = float(deproject(pixel, float(np.median(win)), frame.camera)[2])
                z = max(0.0, zz) if zz < PLACE_MAX_HEIGHT_M else 0.0
    p = point_on_plane(pixel, frame.camera, z)
    return (float(p[0]), float(p[1]), float(z))

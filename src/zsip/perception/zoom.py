"""The paper's zoomed-in views: a crop of the wrist camera's native-resolution image, with its own intrinsics.

"For improved precision, we use zoomed-in images for ZS-IP to select the key
points or push lines." A zoom is cut from the camera's *native* image (a
real RGB-D camera's colour stream; in simulation the view rendered at
``detail_scale`` times the size of the image sent), so a small object shows
real detail, not upscaled pixels. The crop is a :class:`~zsip.types.Frame`
whose ``K`` is the native ``K`` shifted by the crop's corner, so everything
drawn and chosen on it deprojects to the base frame exactly as on the full
view (push lines, keypoints).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from zsip.types import CameraInfo, Frame

ASPECT = 4 / 3
MIN_NATIVE_HEIGHT = 360  # the least height (native pixels) of a zoomed view: 480 x 360
MARGIN = 1.8  # the zoom shows the region this many times its size


def region_box(mask: np.ndarray) -> tuple[float, float, float, float] | None:
    """The bounding box (x0, y0, x1, y1) of a mask's pixels, or None for an empty mask."""
    ys, xs = np.nonzero(mask)
    if not len(xs):
        return None
    return float(xs.min()), float(ys.min()), float(xs.max() + 1), float(ys.max() + 1)


def union(*boxes) -> tuple[float, float, float, float] | None:
    boxes = [b for b in boxes if b is not None]
    if not boxes:
        return None
    a = np.array(boxes)
    return float(a[:, 0].min()), float(a[:, 1].min()), float(a[:, 2].max()), float(a[:, 3].max())


def zoom_window(box, view: CameraInfo, native: CameraInfo) -> tuple[int, int, int, int]:
    """The native-image window (x0, y0, w, h) showing ``box`` (pixels of ``view``) with a margin, 4:3, on the image."""
    s = native.height / view.height
    x0, y0, x1, y1 = (v * s for v in box)
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    h = max((y1 - y0) * MARGIN, (x1 - x0) * MARGIN / ASPECT, MIN_NATIVE_HEIGHT)
    h = min(h, native.height, native.width / ASPECT)
    w = h * ASPECT
    left = int(round(np.clip(cx - w / 2, 0, native.width - w)))
    top = int(round(np.clip(cy - h / 2, 0, native.height - h)))
    return left, top, int(round(w)), int(round(h))


def crop_frame(native: Frame, window: tuple[int, int, int, int]) -> Frame:
    """The part of ``native`` inside ``window`` as a frame of its own (intrinsics shifted to the crop)."""
    x, y, w, h = window
    K = native.camera.K.copy()
    K[0, 2] -= x
    K[1, 2] -= y
    cam = CameraInfo(native.camera.name, w, h, K, native.camera.T_base_cam)
    cut = (slice(y, y + h), slice(x, x + w))
    return replace(native, rgb=np.ascontiguousarray(native.rgb[cut]),
                   depth=None if native.depth is None else np.ascontiguousarray(native.depth[cut]),
                   seg=None if native.seg is None else np.ascontiguousarray(native.seg[cut]), camera=cam)


def zoom(native: Frame, view: Frame, box) -> Frame:
    """The zoomed view of ``box`` (pixels of the full ``view``), cut from the ``native`` image of the same instant."""
    return crop_frame(native, zoom_window(box, view.camera, native.camera))


class ZoomedView:
    """A zoomed view of a full view's region: the cropped native frame and the map from full-view pixels onto it.

    Marks computed on the full view (push lines, keypoints) are drawn on the
    zoomed view through :meth:`to_view`, so zooming changes how the options
    look, never which options there are or what they mean.
    """

    def __init__(self, native: Frame, view: Frame, box):
        self.window = zoom_window(box, view.camera, native.camera)
        self.frame = crop_frame(native, self.window)
        self.scale = native.camera.height / view.camera.height
        self.view_shape = (view.camera.height, view.camera.width)

    def to_view(self, xy) -> tuple[float, float]:
        """A full-view pixel (x, y) in the zoomed view (pixel centres map to pixel centres)."""
        x, y = (float(v) for v in xy)
        s, (x0, y0) = self.scale, self.window[:2]
        return ((x + 0.5) * s - 0.5 - x0, (y + 0.5) * s - 0.5 - y0)

    def mask(self, full_mask: np.ndarray) -> np.ndarray:
        """A full-view mask on the zoomed view's pixels (nearest neighbour)."""
        x0, y0, w, h = self.window
        xs = np.clip(((np.arange(w) + x0 + 0.5) / self.scale).astype(int), 0, self.view_shape[1] - 1)
        ys = np.clip(((np.arange(h) + y0 + 0.5) / self.scale).astype(int), 0, self.view_shape[0] - 1)
        return np.asarray(full_mask, bool)[np.ix_(ys, xs)]

    def pushline(self, line):
        return replace(line, start=self.to_view(line.start), end=self.to_view(line.end),
                       contact=self.to_view(line.contact))

    def keypoint(self, kp):
        return replace(kp, xy=self.to_view(kp.xy))

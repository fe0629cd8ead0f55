"""The annotated images the VLM sees: push lines with P/D labels, keypoints, the table grid, the observe cube.

Lines and circles are drawn anti-aliased with OpenCV; text with Pillow, in
white with a dark outline so it reads on any background. Labels are placed
greedily: each tries positions around its anchor, nearest first, and takes
the first that stays inside the image, overlaps no label already placed and
covers little of the target object.
"""

from __future__ import annotations

import functools

import cv2
import numpy as np
from PIL import Image, ImageDraw, ImageFont

from zsip.perception.grid import ObserveCube, TableGrid
from zsip.perception.keypoints import Keypoint
from zsip.perception.pushlines import PushLine

P_COLOUR = (255, 60, 40)  # pre-contact
D_COLOUR = (40, 200, 255)  # post-contact
LINE_COLOUR = (255, 220, 0)
KEY_COLOUR = (255, 40, 200)
GRID_COLOUR = (255, 255, 255)
OUTLINE_COLOUR = (0, 255, 120)


@functools.lru_cache(maxsize=8)
def _font(size: int):
    return ImageFont.load_default(size=size)


class LabelPlacer:
    """Greedy, overlap-free placement of short labels near their anchors."""

    def __init__(self, shape, avoid: np.ndarray | None = None, max_cover: float = 0.15):
        self.h, self.w = shape[:2]
        self.boxes: list[tuple[float, float, float, float]] = []
        self.avoid = avoid
        self.max_cover = max_cover

    def _free(self, box) -> bool:
        x0, y0, x1, y1 = box
        if x0 < 0 or y0 < 0 or x1 > self.w or y1 > self.h:
            return False
        for b in self.boxes:
            if not (x1 <= b[0] or x0 >= b[2] or y1 <= b[1] or y0 >= b[3]):
                return False
        if self.avoid is not None:
            sub = self.avoid[int(y0):int(np.ceil(y1)), int(x0):int(np.ceil(x1))]
            if sub.size and sub.mean() > self.max_cover:
                return False
        return True

    def place(self, anchor, size, gap: float = 6.0) -> tuple[float, float]:
        """Top-left corner for a label of ``size`` (w, h) near ``anchor``."""
        w, h = size
        ax, ay = float(anchor[0]), float(anchor[1])
        candidates = []
        for r in (gap, gap + 10, gap + 22, gap + 36):
            for ang in np.radians([315, 45, 225, 135, 0, 180, 270, 90]):
                cx, cy = ax + (r + w / 2) * np.cos(ang), ay - (r + h / 2) * np.sin(ang)
                candidates.append((cx - w / 2, cy - h / 2))
        for x, y in candidates:
            box = (x, y, x + w, y + h)
            if self._free(box):
                self.boxes.append(box)
                return x, y
        x = min(max(ax + gap, 0), self.w - w)
        y = min(max(ay - h - gap, 0), self.h - h)
        self.boxes.append((x, y, x + w, y + h))
        return x, y


@functools.lru_cache(maxsize=2048)
def _sprite(text: str, colour: tuple, size: int) -> Image.Image:
    """``text`` drawn once, white-on-dark-outline style, as an RGBA patch (labels repeat every step)."""
    font = _font(size)
    probe = ImageDraw.Draw(Image.new("RGBA", (1, 1)))
    x0, y0, x1, y1 = probe.textbbox((0, 0), text, font=font, stroke_width=2)
    patch = Image.new("RGBA", (x1 - x0, y1 - y0), (0, 0, 0, 0))
    ImageDraw.Draw(patch).text((-x0, -y0), text, font=font, fill=tuple(colour), stroke_width=2,
                               stroke_fill=(0, 0, 0))
    return patch


def draw_label(img: Image.Image, placer: LabelPlacer, anchor, text: str, colour, size: int = 15) -> None:
    """Draw ``text`` on ``img`` near ``anchor``, where ``placer`` finds room (shared by every method's marks)."""
    patch = _sprite(text, tuple(colour), size)
    x, y = placer.place(anchor, patch.size)
    img.paste(patch, (int(round(x)), int(round(y))), patch)


def subpixel(p) -> tuple[int, int]:
    """A float pixel as cv2's fixed-point point (use with ``shift=4``)."""
    return int(round(p[0] * 16)), int(round(p[1] * 16))  # 4 fractional bits for cv2's shift


def outline(rgb: np.ndarray, mask: np.ndarray, colour=OUTLINE_COLOUR) -> np.ndarray:
    """``rgb`` with the target mask's outline drawn."""
    out = np.ascontiguousarray(rgb.copy())
    found, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    cv2.drawContours(out, found, -1, colour, 1, cv2.LINE_AA)
    return out


def draw_pushlines(rgb: np.ndarray, lines: list[PushLine], mask: np.ndarray | None = None) -> np.ndarray:
    """Each line as an arrow P->D with its P and D labelled (the paper's Fig. 3)."""
    out = outline(rgb, mask) if mask is not None else np.ascontiguousarray(rgb.copy())
    for ln in lines:
        cv2.arrowedLine(out, subpixel(ln.start), subpixel(ln.end), LINE_COLOUR, 2, cv2.LINE_AA, shift=4, tipLength=0.08)
        cv2.circle(out, subpixel(ln.start), 4 * 16, P_COLOUR, -1, cv2.LINE_AA, shift=4)
        cv2.circle(out, subpixel(ln.end), 4 * 16, D_COLOUR, -1, cv2.LINE_AA, shift=4)
    img = Image.fromarray(out)
    placer = LabelPlacer(out.shape, mask)
    for ln in lines:
        draw_label(img, placer, ln.start, f"P{ln.index}", P_COLOUR)
        draw_label(img, placer, ln.end, f"D{ln.index}", D_COLOUR)
    return np.asarray(img)


def draw_keypoints(rgb: np.ndarray, keypoints: list[Keypoint], mask: np.ndarray | None = None) -> np.ndarray:
    """Each keypoint as a ringed dot labelled P1..P5."""
    out = outline(rgb, mask) if mask is not None else np.ascontiguousarray(rgb.copy())
    for kp in keypoints:
        cv2.circle(out, subpixel(kp.xy), 6 * 16, (0, 0, 0), 2, cv2.LINE_AA, shift=4)
        cv2.circle(out, subpixel(kp.xy), 4 * 16, KEY_COLOUR, -1, cv2.LINE_AA, shift=4)
    img = Image.fromarray(out)
    placer = LabelPlacer(out.shape, mask)
    for kp in keypoints:
        draw_label(img, placer, kp.xy, f"P{kp.index}", KEY_COLOUR)
    return np.asarray(img)


def draw_grid(rgb: np.ndarray, grid: TableGrid, step: float = 1.0, labels: bool = True,
              avoid: np.ndarray | None = None, label_size: int = 11) -> np.ndarray:
    """The table grid projected from the marker's pose, each vertex labelled ``[x; y]``."""
    out = np.ascontiguousarray(rgb.copy())
    n = grid.spec.cells
    vals = np.round(np.arange(0.0, n + 1e-9, step), 6)
    for v in vals:
        for a, b in (((v, 0.0), (v, n)), ((0.0, v), (n, v))):
            pa, pb = grid.to_pixel(*a), grid.to_pixel(*b)
            if np.all(np.isfinite([*pa, *pb])):
                cv2.line(out, subpixel(pa), subpixel(pb), GRID_COLOUR, 1, cv2.LINE_AA, shift=4)
    if not labels:
        return out
    img = Image.fromarray(out)
    placer = LabelPlacer(out.shape, avoid)
    for gx, gy in grid.vertices(step):
        p = grid.to_pixel(gx, gy)
        if np.all(np.isfinite(p)) and 0 <= p[0] < out.shape[1] and 0 <= p[1] < out.shape[0]:
            draw_label(img, placer, p, TableGrid.label(gx, gy), GRID_COLOUR, size=label_size)
    return np.asarray(img)


def draw_cube(rgb: np.ndarray, cube: ObserveCube, avoid: np.ndarray | None = None) -> np.ndarray:
    """The observe cube: a 3x3 grid in each of its three colour-coded layers, layer 0's vertices labelled."""
    out = np.ascontiguousarray(rgb.copy())
    n = cube.grid.spec.cells
    vals = np.linspace(0.0, n, cube.divisions + 1)
    for z, colour in zip(cube.LAYERS_M, cube.LAYER_COLOURS):
        for v in vals:
            for a, b in (((v, 0.0), (v, n)), ((0.0, v), (n, v))):
                pa, pb = cube.grid.to_pixel(*a, z), cube.grid.to_pixel(*b, z)
                if np.all(np.isfinite([*pa, *pb])):
                    cv2.line(out, subpixel(pa), subpixel(pb), colour, 2, cv2.LINE_AA, shift=4)
    img = Image.fromarray(out)
    placer = LabelPlacer(out.shape, avoid)
    for gx, gy in cube.vertices():
        p = cube.grid.to_pixel(gx, gy)
        if np.all(np.isfinite(p)) and 0 <= p[0] < out.shape[1] and 0 <= p[1] < out.shape[0]:
            draw_label(img, placer, p, TableGrid.label(gx, gy), GRID_COLOUR, size=12)
    return np.asarray(img)

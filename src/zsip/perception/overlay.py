"""The annotated images a model sees: push lines, grasp keypoints, the table grid, the observe cube, and the
drawing parts every other method's marks use (MOKA tiles, PIVOT candidates).

Marks and labels
----------------
Every overlay is drawn on a :class:`Canvas`: its marks first (dots, hollow
rings, arrow heads, strokes), then all its labels at once by one placement
(:func:`place_labels`), so that a reader can attach every label to its mark:

* **No label box overlaps another label box, any mark, or the target's
  outline** (hard constraints).  Each label tries candidate positions around
  its mark: at distances from touching the mark outwards, its box touches the
  distance ring with a corner (the cartographer's diagonal positions) or
  with a point of an edge (the side positions, sliding along the edge); a
  candidate costs its distance from the mark, its turn away from the label's
  preferred side (behind a push start, beyond a push end, outwards from the
  object for a keypoint, up-right for every grid vertex), the share of the
  target and of drawn strokes it covers, and a leader line's crossings of
  other labels and marks. Labels are placed greedily, most constrained first,
  each avoiding the best spots the labels still to come would want; one
  repair pass then re-places each label that needed a long leader, all others
  fixed. A label crowded out of every near place goes farther (up to 40 cap
  heights) with a leader.
* **A label moved away from its mark keeps a thin leader line to it**, and a
  label beside its mark without a leader must be nearer its own mark than any
  other (by a third of a cap height): a reader attaches a label to the
  nearest mark (grid vertex labels, always ticked to their vertex, excepted).
* **Plates**: dark text on a light plate with a coloured border, or light text
  on a dark plate, in DejaVu Sans Bold (shipped with matplotlib), with a cap
  height of :func:`cap_px` (15 px on a 480-row image, never under 14 px):
  sizes follow the image's height, not fixed pixels, so a larger render keeps
  the same proportions.
* Grid and cube vertex labels sit above or right of their vertex (never
  left or below, so that no label takes the place a neighbour's would), joined
  to it by a short tick; they are optional: one that finds no free place there
  is left out (the grid's other labels give its coordinates). A tile's name
  (MOKA) stays inside its tile, reaching over the tile's edges only when the
  tile has no free place, and is left out when even that fails. Every other
  label is always drawn (in the last resort where it overlaps least).

Push starts are hollow red rings with white plates (dark text, red border),
push ends cyan arrow heads with navy plates (white text), so start and end
differ at a glance; grasp keypoints are filled magenta dots in white rings
with yellow plates, a shape no push line uses. The ids stay those the prompts
name (``P3`` for a push line by its start, ``P2`` for a keypoint).

What was drawn
--------------
Each drawing function returns the image as a plain ``numpy`` array and
records, for that very array, the list of :class:`Label` it drew
(:func:`labels_of`); an image drawn on another overlay's output keeps the
earlier labels in its list and avoids their boxes. Writers save the list
beside the PNG (:func:`zsip.perception.sidecar.write_labels_for`) as JSON:
``[{"text", "mark_px": [x, y], "box_px": [x0, y0, x1, y1], ...}]`` with
``box_px`` in pixel edges (x0, y0 inclusive, x1, y1 exclusive).
"""

from __future__ import annotations

import dataclasses
import functools
import importlib.util
import math
import threading
import weakref
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from PIL import Image, ImageDraw, ImageFont

from zsip.perception.grid import ObserveCube, TableGrid
from zsip.perception.keypoints import Keypoint
from zsip.perception.pushlines import PushLine

P_COLOUR = (235, 40, 30)  # pre-contact (push start): hollow ring, white plate, red border
D_COLOUR = (40, 200, 255)  # post-contact (push end): arrow head, navy plate
LINE_COLOUR = (255, 220, 0)
KEY_COLOUR = (255, 40, 200)
GRID_COLOUR = (255, 255, 255)
OUTLINE_COLOUR = (0, 255, 120)
CASING = (15, 15, 15)  # the dark edge around strokes and marks, so they read on light and dark surfaces

REFERENCE_HEIGHT = 480  # mark sizes are given for a 480-row image and scale with the height
CAP_FRACTION = 15 / 480
MIN_CAP_PX = 14


def cap_px(height: int) -> int:
    """The cap height of label text on an image ``height`` rows tall (15 px at 480 rows, at least 14)."""
    return max(MIN_CAP_PX, int(round(height * CAP_FRACTION)))


# ------------------------------------------------------------------ fonts and plates
@functools.lru_cache(maxsize=1)
def _font_path() -> str | None:
    """DejaVu Sans Bold from matplotlib's data (a dependency), found without importing matplotlib."""
    spec = importlib.util.find_spec("matplotlib")
    for root in (spec.submodule_search_locations or []) if spec else []:
        path = Path(root) / "mpl-data" / "fonts" / "ttf" / "DejaVuSans-Bold.ttf"
        if path.is_file():
            return str(path)
    return None


@functools.lru_cache(maxsize=32)
def _font(size: int):
    path = _font_path()
    return ImageFont.truetype(path, size) if path else ImageFont.load_default(size=size)


@functools.lru_cache(maxsize=32)
def font_for_cap(cap: int):
    """The label font whose capital letters are ``cap`` pixels tall."""
    size = max(6, int(cap / 0.73))
    while True:
        f = _font(size)
        _, top, _, bottom = f.getbbox("H")
        if bottom - top >= cap or size > 4 * cap:
            return f
        size += 1


@dataclass(frozen=True)
class PlateStyle:
    """How a label is drawn: text colour on a plate with a border (``alpha`` is the plate's opacity)."""

    fill: tuple
    text: tuple
    border: tuple
    border_px: int = 2
    alpha: float = 1.0
    pad: float = 0.45  # the text's side margin, in cap heights


STYLES: dict[str, PlateStyle] = {
    "push_start": PlateStyle((255, 255, 255), (0, 0, 0), P_COLOUR),
    "push_end": PlateStyle((18, 30, 86), (255, 255, 255), D_COLOUR),
    "keypoint": PlateStyle((255, 238, 130), (0, 0, 0), KEY_COLOUR),
    "grid": PlateStyle((255, 255, 255), (0, 0, 0), (40, 40, 40), 1, 0.9, 0.3),  # narrow: a vertex every ~78 px
    "cube": PlateStyle((255, 255, 255), (0, 0, 0), ObserveCube.LAYER_COLOURS[0], 2, 0.9, 0.3),
    "tile": PlateStyle((28, 28, 28), (255, 240, 140), (255, 230, 80), 1, 0.92),
    "pivot": PlateStyle((255, 255, 255), (0, 0, 0), (30, 30, 30)),
}


def style(name_or_style) -> PlateStyle:
    if isinstance(name_or_style, PlateStyle):
        return name_or_style
    return STYLES[name_or_style]


@functools.lru_cache(maxsize=4096)
def plate(text: str, plate_style: PlateStyle, cap: int) -> np.ndarray:
    """``text`` on its plate as an H x W x 4 uint8 RGBA patch (cached: the same labels recur every step)."""
    font = font_for_cap(cap)
    _, cap_top, _, base = font.getbbox("H")
    x0, y0, x1, y1 = font.getbbox(text)
    top, bottom = min(y0, cap_top), max(y1, base)
    b = plate_style.border_px
    px, py = max(3, round(plate_style.pad * cap)), max(2, round(0.2 * cap))
    h = (bottom - top) + 2 * (py + b)
    w = max((x1 - x0) + 2 * (px + b), round(1.6 * h))  # never square: a boxed digit reads as a glyph in a box
    px = (w - (x1 - x0)) // 2 - b
    patch = Image.new("RGBA", (w, h), (0, 0, 0, 0))
    draw = ImageDraw.Draw(patch)
    fill = (*plate_style.fill, int(round(255 * plate_style.alpha)))
    radius = max(2, round(0.2 * cap))
    draw.rounded_rectangle((0, 0, w - 1, h - 1), radius=radius, fill=fill,
                           outline=(*plate_style.border, 255) if b else None, width=b)
    draw.text((b + px - x0, b + py - top), text, font=font, fill=(*plate_style.text, 255))
    out = np.asarray(patch).copy()
    out.setflags(write=False)
    return out


@functools.lru_cache(maxsize=4096)
def _blend_parts(text: str, plate_style: PlateStyle, cap: int) -> tuple[np.ndarray, np.ndarray]:
    """The plate premultiplied by its alpha (+0.5 for rounding) and one minus its alpha, as float32."""
    patch = plate(text, plate_style, cap)
    a = patch[..., 3:4].astype(np.float32) / 255.0
    return patch[..., :3] * a + 0.5, 1.0 - a


def paste(out: np.ndarray, patch: np.ndarray, x: int, y: int, parts=None) -> None:
    """Alpha-blend an RGBA ``patch`` onto ``out`` (H x W x 3, in place) with its top-left at (x, y)."""
    h, w = patch.shape[:2]
    H, W = out.shape[:2]
    x0, y0, x1, y1 = max(x, 0), max(y, 0), min(x + w, W), min(y + h, H)
    if x1 <= x0 or y1 <= y0:
        return
    if parts is None:
        a = patch[..., 3:4].astype(np.float32) / 255.0
        parts = (patch[..., :3] * a + 0.5, 1.0 - a)
    pre, inv = parts[0][y0 - y:y1 - y, x0 - x:x1 - x], parts[1][y0 - y:y1 - y, x0 - x:x1 - x]
    out[y0:y1, x0:x1] = (out[y0:y1, x0:x1] * inv + pre).astype(np.uint8)


# ------------------------------------------------------------------ what was drawn
@dataclass
class Label:
    """One drawn label: its text, its mark's pixel, its plate's box (pixel edges), and how it was drawn."""

    text: str
    mark_px: tuple[float, float]
    box_px: tuple[int, int, int, int]
    kind: str = ""
    mark_box_px: tuple[float, float, float, float] | None = None  # the mark's own extent, when it is a dot/head
    leader: bool = False

    def to_dict(self) -> dict:
        return {"text": self.text, "mark_px": [round(float(v), 1) for v in self.mark_px],
                "box_px": [int(v) for v in self.box_px], "kind": self.kind,
                "mark_box_px": None if self.mark_box_px is None else [round(float(v), 1) for v in self.mark_box_px],
                "leader": bool(self.leader)}


_DRAWN: dict[int, tuple[weakref.ref, list[Label]]] = {}
_DRAWN_LOCK = threading.Lock()


def _record(img: np.ndarray, labels: list[Label]) -> np.ndarray:
    key = id(img)

    def gone(_ref, key=key):
        with _DRAWN_LOCK:
            entry = _DRAWN.get(key)
            if entry is not None and entry[0] is _ref:
                del _DRAWN[key]

    with _DRAWN_LOCK:
        _DRAWN[key] = (weakref.ref(img, gone), list(labels))
    return img


def labels_of(img) -> list[Label] | None:
    """The labels drawn on ``img`` when it is an overlay function's result (None for any other array)."""
    with _DRAWN_LOCK:
        entry = _DRAWN.get(id(img))
    if entry is None or entry[0]() is not img:
        return None
    return list(entry[1])


def labels_json(labels: list[Label]) -> list[dict]:
    return [lb.to_dict() for lb in labels]


def subpixel(p) -> tuple[int, int]:
    """A float pixel as cv2's fixed-point point (use with ``shift=4``)."""
    return int(round(p[0] * 16)), int(round(p[1] * 16))  # 4 fractional bits for cv2's shift


def outline(rgb: np.ndarray, mask: np.ndarray, colour=OUTLINE_COLOUR) -> np.ndarray:
    """``rgb`` with the target mask's outline drawn."""
    out = np.ascontiguousarray(rgb.copy())
    found, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    cv2.drawContours(out, found, -1, colour, 1, cv2.LINE_AA)
    return out


# ------------------------------------------------------------------ label placement
@dataclass
class LabelRequest:
    """A label to place: text, its mark (pixel and radius), style, preferred side, and where it may go.

    ``prefer`` is a direction (dx, dy) in image pixels the label would rather
    lie towards; ``region`` (x0, y0, x1, y1) confines the label inside a box
    (a tile's label stays in its tile, no leader); an ``optional`` label is
    dropped when no free place lies within ``max_dist`` of its mark.
    """

    text: str
    mark: tuple[float, float]
    plate_style: PlateStyle
    kind: str = ""
    mark_r: float = 3.0
    mark_box: tuple[float, float, float, float] | None = None
    prefer: tuple[float, float] | None = None
    prefer_weight: float = 1.0
    region: tuple[float, float, float, float] | None = None
    optional: bool = False
    max_dist: float | None = None
    priority: int = 0
    size: tuple[int, int] = (0, 0)  # the plate's (w, h), filled in by the canvas
    tick: bool = False  # always join label and mark with a short leader (grid vertices)
    rim: float | None = None  # where a leader starts, from the mark's centre (default: mark_r)
    max_turn_deg: float = 180.0  # the label's side may turn at most this far from ``prefer``


def _integral(a: np.ndarray) -> np.ndarray:
    return cv2.integral(np.ascontiguousarray(a, dtype=np.uint8), sdepth=cv2.CV_32S)


def _box_sum(ii: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """Sum of the raster under each (x0, y0, x1, y1) integer box (clipped to the image)."""
    H, W = ii.shape[0] - 1, ii.shape[1] - 1
    b = np.minimum(np.maximum(boxes, 0), [W, H, W, H])
    x0, y0, x1, y1 = b[:, 0], b[:, 1], b[:, 2], b[:, 3]
    return ii[y1, x1] - ii[y0, x1] - ii[y1, x0] + ii[y0, x0]


def _overlaps(boxes: np.ndarray, others: np.ndarray, pad: float = 0.0) -> np.ndarray:
    """K x M: whether candidate box k overlaps box m (``pad`` pixels of air required between them)."""
    if len(others) == 0:
        return np.zeros((len(boxes), 0), bool)
    b, o = boxes[:, None, :], others[None, :, :]
    return ((b[..., 0] < o[..., 2] + pad) & (b[..., 2] > o[..., 0] - pad)
            & (b[..., 1] < o[..., 3] + pad) & (b[..., 3] > o[..., 1] - pad))


def _segments_hit(p: np.ndarray, q: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """K x M: whether segment p[k] -> q[k] passes through box m (slab test)."""
    if len(boxes) == 0 or len(p) == 0:
        return np.zeros((len(p), len(boxes)), bool)
    lo_all, hi_all = np.minimum(p, q).min(axis=0), np.maximum(p, q).max(axis=0)
    near = (boxes[:, 0] <= hi_all[0]) & (boxes[:, 2] >= lo_all[0]) & (boxes[:, 1] <= hi_all[1]) & (boxes[:, 3] >= lo_all[1])
    out = np.zeros((len(p), len(boxes)), bool)
    if not near.any():
        return out
    out[:, near] = _slab(p, q, boxes[near])
    return out


def _slab(p: np.ndarray, q: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    d = (q - p)[:, None, :]
    o = p[:, None, :]
    lo, hi = boxes[None, :, :2], boxes[None, :, 2:]
    with np.errstate(divide="ignore", invalid="ignore"):
        t1, t2 = (lo - o) / d, (hi - o) / d
    tmin = np.where(d == 0, np.where((o >= lo) & (o <= hi), -np.inf, np.inf), np.minimum(t1, t2))
    tmax = np.where(d == 0, np.where((o >= lo) & (o <= hi), np.inf, -np.inf), np.maximum(t1, t2))
    enter = np.maximum(tmin.max(axis=2), 0.0)
    leave = np.minimum(tmax.min(axis=2), 1.0)
    return enter < leave




@functools.lru_cache(maxsize=256)
def _rim(w: int, h: int, per_edge: int) -> tuple[np.ndarray, np.ndarray]:
    """Points on a w x h box's rim (relative to its top-left) and their outward normals: the 4 corners
    (diagonal normals) and ``per_edge`` points along each edge. A candidate puts the mark at distance d
    along the normal from one of them, so the label touches a ring of radius d around its mark, from the
    cartographer's eight positions and sliding between them."""
    r = 1 / math.sqrt(2)
    q = [(0, 0), (w, 0), (w, h), (0, h)]
    n = [(-r, -r), (r, -r), (r, r), (-r, r)]
    for f in (np.arange(per_edge) + 0.5) / per_edge:
        q += [(f * w, 0), (w, f * h), (f * w, h), (0, f * h)]
        n += [(0, -1), (1, 0), (0, 1), (-1, 0)]
    return np.array(q, float), np.array(n, float)


@functools.lru_cache(maxsize=1024)
def _offsets(w: int, h: int, cap: int, r0: float, max_dist: float | None, far: bool, turn=None):
    """Candidate top-left corners relative to the mark, and the direction from the mark to each: the box
    touches the ring of radius r0 + d (d in :data:`_STEPS` cap heights, and farther with ``far``);
    ``turn`` = (px, py, degrees) keeps only the sides within that turn of the direction (px, py)."""
    steps = _STEPS * cap
    if far:
        steps = np.concatenate([steps, np.linspace(12, 40, 8) * cap])
    if max_dist is not None:
        steps = steps[steps <= max_dist]
    q, nrm = _rim(w, h, 7 if far else 3)
    if turn is not None:
        keep = -(nrm @ np.array(turn[:2])) >= math.cos(math.radians(turn[2])) - 1e-3
        q, nrm = q[keep], nrm[keep]
    d = steps[:, None, None] + r0
    off = (-d * nrm[None] - q[None]).reshape(-1, 2)
    dirs = np.broadcast_to(-nrm[None], (len(steps), *nrm.shape)).reshape(-1, 2)  # from the mark to the label
    off.setflags(write=False)
    dirs = np.ascontiguousarray(dirs)
    dirs.setflags(write=False)
    return off, dirs


_BESIDE = 0.3  # a label farther than this (cap heights) beyond touching its mark gets a leader

_STEPS = np.array([0.0, 0.4, 0.9, 1.5, 2.3, 3.3, 4.7, 6.5, 9.0])  # in cap heights


class _Placement:
    """The placement problem of one canvas: candidates, hard constraints and costs (see the module's docstring)."""

    def __init__(self, shape, cap: int, mark_boxes: np.ndarray, fixed_boxes: np.ndarray,
                 edge: np.ndarray | None, cover: np.ndarray | None, strokes: np.ndarray | None):
        self.h, self.w = shape[:2]
        self.cap = cap
        self.gap = max(2.0, 0.15 * cap)
        self.pad = 2.0  # air between two plates
        self.marks = mark_boxes.reshape(-1, 4).astype(float)
        self.fixed = fixed_boxes.reshape(-1, 4).astype(float)
        # what no label may cover, as one raster: the outline, every mark (1 px of air), earlier labels
        hard = np.zeros((self.h, self.w), np.uint8) if edge is None else (np.asarray(edge) > 0).astype(np.uint8)
        for boxes, pad in ((self.marks, 1.0), (self.fixed, self.pad)):
            for x0, y0, x1, y1 in boxes:
                hard[max(math.floor(y0 - pad), 0):max(math.ceil(y1 + pad), 0),
                     max(math.floor(x0 - pad), 0):max(math.ceil(x1 + pad), 0)] = 1
        self.rasters = (hard, cover, strokes)
        self.roi = None  # the region the integral images cover: where the candidates are

    def _integrals(self, boxes: np.ndarray) -> tuple[int, int]:
        """Integral images of the rasters over a region holding ``boxes`` (grown to the whole image when a
        later candidate falls outside it); returns the region's origin."""
        if len(boxes):
            lo = np.maximum(np.floor(boxes[:, :2].min(axis=0)).astype(int), 0)
            hi = np.minimum(np.ceil(boxes[:, 2:].max(axis=0)).astype(int), (self.w, self.h))
        else:
            lo, hi = np.zeros(2, int), np.zeros(2, int)
        if self.roi is not None:
            r = self.roi
            if lo[0] >= r[0] and lo[1] >= r[1] and hi[0] <= r[2] and hi[1] <= r[3]:
                return r[0], r[1]
            lo, hi = np.zeros(2, int), np.array([self.w, self.h])  # a second region: take the whole image
        x0, y0, x1, y1 = int(lo[0]), int(lo[1]), int(max(hi[0], lo[0] + 1)), int(max(hi[1], lo[1] + 1))
        rasters = [r[y0:y1, x0:x1] for r in self.rasters if r is not None]
        ii = _integral(np.dstack(rasters))  # one pass for the rasters
        ii = ii.reshape(ii.shape[0], ii.shape[1], -1)
        k = iter(range(1, 3))
        self.hard_ii = ii[..., 0]
        self.cover_ii = None if self.rasters[1] is None else ii[..., next(k)]
        self.strokes_ii = None if self.rasters[2] is None else ii[..., next(k)]
        self.roi = (x0, y0, x1, y1)
        return x0, y0

    # -- candidates
    def candidates(self, req: LabelRequest, far: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """Candidate boxes (K x 4, pixel edges) of ``req`` and the direction from its mark towards each (K x 2)."""
        w, h = req.size
        if req.region is not None:
            rx0, ry0, rx1, ry1 = req.region
            inset = 2.0
            step = max(2.0, 0.35 * self.cap)
            xs = np.arange(rx0 + inset, max(rx0 + inset, rx1 - inset - w) + 0.1, step)
            ys = np.arange(ry0 + inset, max(ry0 + inset, ry1 - inset - h) + 0.1, step)
            gx, gy = np.meshgrid(xs, ys)
            x0, y0 = np.round(gx.ravel()), np.round(gy.ravel())
            return np.column_stack([x0, y0, x0 + w, y0 + h]), np.zeros((len(x0), 2))
        turn = None
        if req.prefer is not None and req.max_turn_deg < 180.0:  # only the sides the label may take
            n = math.hypot(*req.prefer)
            turn = (round(req.prefer[0] / n, 4), round(req.prefer[1] / n, 4), float(req.max_turn_deg))
        off, dirs = _offsets(w, h, self.cap, float(req.mark_r) + self.gap, req.max_dist, far, turn)
        xy = np.round(off + np.asarray(req.mark, float))
        return np.hstack([xy, xy + (w, h)]), dirs

    def static(self, req: LabelRequest, boxes: np.ndarray, dirs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(valid, cost) of each candidate against everything but the other labels."""
        (v,), (c,) = self.static_many([req], [boxes], [dirs])
        return v, c

    def static_many(self, reqs: list[LabelRequest], boxes_list, dirs_list):
        """:meth:`static` of many requests in one vectorised pass: lists of (valid, cost), one per request."""
        counts = [len(b) for b in boxes_list]
        if not sum(counts):
            return [np.zeros(0, bool) for _ in reqs], [np.zeros(0) for _ in reqs]
        boxes, dirs = np.vstack(boxes_list), np.vstack(dirs_list)
        own = np.repeat(np.arange(len(reqs)), counts)

        def per(values, dtype=float):
            return np.asarray(values, dtype)[own]

        has_region = per([r.region is not None for r in reqs], bool)
        region = per([r.region if r.region is not None else (0, 0, 0, 0) for r in reqs]).reshape(-1, 4)
        mark = per([r.mark for r in reqs]).reshape(-1, 2)
        mark_r = per([r.mark_r for r in reqs])
        pref = []
        for r in reqs:
            n = math.hypot(*r.prefer) if r.prefer is not None else 0.0
            pref.append((r.prefer[0] / n, r.prefer[1] / n) if n > 1e-9 else (0.0, 0.0))
        pref = per(pref).reshape(-1, 2)
        weight = per([r.prefer_weight if r.prefer is not None else 0.0 for r in reqs])
        cos_min = per([math.cos(math.radians(r.max_turn_deg)) - 1e-3 if r.prefer is not None and r.max_turn_deg < 180
                       else -2.0 for r in reqs])
        leader_cost = per([0.0 if r.optional else 0.6 * self.cap for r in reqs])

        x0, y0, x1, y1 = boxes[:, 0], boxes[:, 1], boxes[:, 2], boxes[:, 3]
        valid = (x0 >= 0) & (y0 >= 0) & (x1 <= self.w) & (y1 <= self.h)
        valid &= ~has_region | ((x0 >= region[:, 0]) & (y0 >= region[:, 1]) & (x1 <= region[:, 2] + 0.5)
                                & (y1 <= region[:, 3] + 0.5))
        ox, oy = self._integrals(boxes[valid])  # boxes off the image need no integral
        ib = boxes.astype(np.int64) - (ox, oy, ox, oy)
        valid &= _box_sum(self.hard_ii, ib) == 0  # no mark, outline or earlier label under it
        cos = (dirs * pref).sum(axis=1)  # the side of the label the mark touches (a corner: its diagonal)
        valid &= cos >= cos_min
        area = np.maximum((x1 - x0) * (y1 - y0), 1.0)
        dx = np.maximum(np.maximum(x0 - mark[:, 0], mark[:, 0] - x1), 0.0)
        dy = np.maximum(np.maximum(y0 - mark[:, 1], mark[:, 1] - y1), 0.0)
        dist = np.hypot(dx, dy)
        near = dist <= mark_r + self.gap + _BESIDE * self.cap  # beside its mark: drawn without a (long) leader
        tick = per([r.tick for r in reqs], bool)
        self._unambiguous(reqs, own, boxes, valid, near & ~has_region & ~tick)
        cost = dist + weight * 0.75 * self.cap * (1.0 - cos)
        cost += np.where(~near, leader_cost, 0.0)  # optional: never a leader
        # inside its tile: the nearer the tile's top-left corner the better
        cost = np.where(has_region, 0.2 * np.hypot(x0 - region[:, 0], y0 - region[:, 1]), cost)
        if self.cover_ii is not None:
            cost += 3.0 * self.cap * _box_sum(self.cover_ii, ib) / area
        if self.strokes_ii is not None:
            cost += 1.0 * self.cap * _box_sum(self.strokes_ii, ib) / area
        cuts = np.cumsum(counts)[:-1]
        return np.split(valid, cuts), np.split(cost, cuts)

    def _unambiguous(self, reqs, owner: np.ndarray, boxes: np.ndarray, valid: np.ndarray, check: np.ndarray) -> None:
        """Rule out (in ``valid``, in place) each ``check`` candidate — one that would sit beside its mark with no
        leader — that lies as near another mark as its own: a reader attaches a label to the nearest mark."""
        idx = np.nonzero(valid & check)[0]
        if not len(idx) or len(self.marks) < 2:
            return
        own = np.zeros((len(reqs), len(self.marks)), bool)
        for i, r in enumerate(reqs):
            own[i, _own_marks(r, self.marks)] = True
        b, m = boxes[idx][:, None, :], self.marks[None, :, :]
        d = np.hypot(np.maximum(np.maximum(m[..., 0] - b[..., 2], b[..., 0] - m[..., 2]), 0.0),
                     np.maximum(np.maximum(m[..., 1] - b[..., 3], b[..., 1] - m[..., 3]), 0.0))
        mine = own[owner[idx]]
        d_own = np.where(mine, d, np.inf).min(axis=1)
        d_other = np.where(mine, np.inf, d).min(axis=1)
        ambiguous = np.isfinite(d_own) & (d_other < d_own + 0.35 * self.cap)
        valid[idx[ambiguous]] = False

    def leader_ends(self, req: LabelRequest, boxes: np.ndarray):
        """(a leader is drawn, it is long enough to cross things, its start on the mark's rim, its end on the box)
        for each candidate; a ``tick`` is a leader too short to cross anything."""
        m = np.asarray(req.mark, float)
        end = np.column_stack([np.minimum(np.maximum(m[0], boxes[:, 0]), boxes[:, 2]),
                               np.minimum(np.maximum(m[1], boxes[:, 1]), boxes[:, 3])])
        v = end - m
        dist = np.hypot(v[:, 0], v[:, 1])
        long = (dist > req.mark_r + self.gap + _BESIDE * self.cap) & (not req.optional) & (req.region is None)
        drawn = long | (req.tick and req.region is None)
        rim = req.mark_r if req.rim is None else req.rim
        start = m + v / np.maximum(dist, 1e-9)[:, None] * rim
        return drawn, long, start, end


_LOOKAHEAD = 0.8  # cost (cap heights) of taking the best place of a label still to come
_FAR = -1e9  # where an unplaced label's box "is": overlaps nothing


def place_labels(requests: list[LabelRequest], shape, cap: int, mark_boxes=(), fixed_boxes=(), edge=None,
                 cover=None, strokes=None) -> list[tuple[np.ndarray | None, bool]]:
    """Place every request; returns, in request order, (box or None when an optional label found no room, leader).

    ``mark_boxes`` are the marks no label may cover, ``fixed_boxes`` labels
    already on the image, ``edge`` a raster no label may cover (the target's
    outline), ``cover`` a raster labels should rather not cover (the target),
    ``strokes`` the lines drawn (covering them costs a little).
    """
    marks = np.asarray(list(mark_boxes), float).reshape(-1, 4)
    P = _Placement(shape, cap, marks, np.asarray(list(fixed_boxes), float).reshape(-1, 4), edge, cover, strokes)
    n = len(requests)
    made = [P.candidates(req) for req in requests]
    valid, cost = P.static_many(requests, [m[0] for m in made], [m[1] for m in made])
    cands: list[np.ndarray] = [np.zeros((0, 4))] * n
    costs: list[np.ndarray] = [np.zeros(0)] * n

    def keep(i: int, b: np.ndarray, v: np.ndarray, c: np.ndarray) -> None:
        """Request i's free candidates, cheapest first."""
        order_ = np.argsort(np.where(v, c, np.inf), kind="stable")[: int(v.sum())]
        cands[i], costs[i] = b[order_], c[order_]

    for i, req in enumerate(requests):
        if not valid[i].any() and not req.optional and req.region is None:
            b, dirs = P.candidates(req, far=True)
            v, c = P.static(req, b, dirs)
            keep(i, b, v, c)
        elif not valid[i].any() and req.region is not None:  # a full tile: its name may reach over its edges
            x0, y0, x1, y1 = req.region
            w, h = req.size
            wider = dataclasses.replace(req, region=(x0 - w / 2, y0 - h / 2, x1 + w / 2, y1 + h / 2))
            b, dirs = P.candidates(wider)
            v, c = P.static(wider, b, dirs)
            keep(i, b, v, c)
        else:
            keep(i, made[i][0], valid[i], cost[i])
    # the best spot each label would take alone: the others avoid it while it is still unplaced
    home = np.array([cands[i][0] if len(cands[i]) else (_FAR,) * 4 for i in range(n)], float).reshape(-1, 4)
    home_hit = [_overlaps(cands[i], home, P.pad) if len(cands[i]) else np.zeros((0, n), bool) for i in range(n)]
    for i in range(n):
        home_hit[i][:, i] = False
    near = [int((costs[i] < costs[i][0] + cap).sum()) if len(costs[i]) else 0 for i in range(n)]  # fewest first
    order = sorted(range(n), key=lambda i: (requests[i].optional, requests[i].priority, near[i], i))
    boxes = np.full((n, 4), _FAR)
    placed_mask = np.zeros(n, bool)
    lead_s, lead_e = np.zeros((n, 2)), np.zeros((n, 2))
    drawn_leader, long_leader = np.zeros(n, bool), np.zeros(n, bool)
    unplaced = np.ones(n, bool)
    obstacles_of = {}

    def choose(i: int):
        """The cheapest free candidate of request ``i`` given the labels placed (candidates in order of their
        static cost, in batches: penalties only add, so a batch whose cheapest exceeds the best so far ends it)."""
        req, b_all, c_all = requests[i], cands[i], costs[i]
        best, best_k, best_leader = np.inf, -1, None
        crossing = long_leader & placed_mask
        look = home_hit[i][:, unplaced]
        for lo in range(0, len(b_all), 24):
            if c_all[lo] >= best:
                break
            b = b_all[lo:lo + 24]
            c = c_all[lo:lo + 24] + _LOOKAHEAD * cap * look[lo:lo + 24].sum(axis=1)
            c[_overlaps(b, boxes, P.pad).any(axis=1)] = np.inf
            # the leader's penalties only add: try the cheapest first, stop when the next cannot win
            for k in np.argsort(c, kind="stable")[:8]:
                if c[k] >= best:
                    break
                need, long, s, e = P.leader_ends(req, b[k:k + 1])
                pen = 0.0
                if long[0]:
                    if i not in obstacles_of:
                        obstacles_of[i] = np.vstack([P.fixed, np.delete(P.marks, _own_marks(req, P.marks), axis=0)])
                    obstacles = np.vstack([boxes[placed_mask], obstacles_of[i]])
                    pen += 2.0 * cap * float(_segments_hit(s, e, obstacles).sum())
                if crossing.any():  # an earlier leader through this box
                    pen += 2.0 * cap * float(_segments_hit(lead_s[crossing], lead_e[crossing], b[k:k + 1]).sum())
                if c[k] + pen < best:
                    best, best_k = c[k] + pen, lo + k
                    best_leader = (s[0], e[0], bool(long[0])) if need[0] else None
        if best_k < 0:
            return None, None
        return b_all[best_k], best_leader

    def put(i: int, box, leader) -> None:
        boxes[i] = box if box is not None else _FAR
        placed_mask[i] = box is not None
        drawn_leader[i] = leader is not None
        long_leader[i] = leader is not None and leader[2]
        if leader is not None:
            lead_s[i], lead_e[i] = leader[0], leader[1]

    # a label whose best place clashes with no other label's best place, with no long leader, takes it at once
    # (as the greedy pass would); the greedy pass then places the others round them
    if n > 1:
        clash = _overlaps(home, home, P.pad)
        np.fill_diagonal(clash, False)
        for i in np.nonzero(~clash.any(axis=1))[0]:
            if not len(cands[i]):
                continue
            need, long, s, e = P.leader_ends(requests[i], home[i:i + 1])
            if not long[0]:
                put(i, home[i], (s[0], e[0], False) if need[0] else None)
                unplaced[i] = False
    for i in order:
        if placed_mask[i]:
            continue
        unplaced[i] = False
        box, leader = choose(i)
        if box is None and not requests[i].optional and requests[i].region is None:
            b, dirs = P.candidates(requests[i], far=True)  # crowded out: farther, with a leader
            v, c = P.static(requests[i], b, dirs)
            keep(i, b, v, c)
            home_hit[i] = np.zeros((len(cands[i]), n), bool)
            box, leader = choose(i)
        if box is None and not requests[i].optional and requests[i].region is None:
            box, leader = _least_bad(P, requests[i], *P.candidates(requests[i], far=True), boxes[placed_mask])
        put(i, box, leader)
    for i in order:  # one repair pass: each label with a long leader again, all the others fixed
        if not long_leader[i]:
            continue
        old = boxes[i].copy(), (lead_s[i].copy(), lead_e[i].copy(), True)
        put(i, None, None)
        box, leader = choose(i)
        put(i, *((box, leader) if box is not None else old))
    return [(boxes[i].copy() if placed_mask[i] else None, bool(drawn_leader[i])) for i in range(n)]


def _own_marks(req: LabelRequest, marks: np.ndarray) -> list[int]:
    """Indices of the marks that belong to ``req`` (its own dot or head, which its leader starts from)."""
    if len(marks) == 0:
        return []
    mx, my = req.mark
    inside = (marks[:, 0] <= mx + 0.5) & (marks[:, 2] >= mx - 0.5) & (marks[:, 1] <= my + 0.5) & (marks[:, 3] >= my - 0.5)
    return list(np.nonzero(inside)[0])


def _least_bad(P: _Placement, req: LabelRequest, b: np.ndarray, dirs: np.ndarray, placed: np.ndarray):
    """A required label with no free place: the candidate with the fewest overlaps (the checks report it)."""
    v, c = P.static(req, b, dirs)
    inside = (b[:, 0] >= 0) & (b[:, 1] >= 0) & (b[:, 2] <= P.w) & (b[:, 3] <= P.h)
    clash = _overlaps(b, placed, 0.0).sum(axis=1) * 1000.0 + (~v) * 100.0 + np.where(np.isfinite(c), c, 1e6)
    clash = np.where(inside, clash, np.inf)
    k = int(np.argmin(clash)) if np.isfinite(clash).any() else 0
    return b[k], None


# ------------------------------------------------------------------ the canvas
class Canvas:
    """An image being annotated: marks are drawn at once, labels collected and placed together in :meth:`finish`.

    ``mask`` is the target object's; its outline is drawn (``draw_outline``)
    and no label may cross it. Labels already recorded for ``rgb`` (it is
    another overlay's output) stay in the list and keep their room.
    """

    def __init__(self, rgb: np.ndarray, mask: np.ndarray | None = None, draw_outline: bool = True,
                 outline_colour=OUTLINE_COLOUR):
        self.prior = labels_of(rgb) or []
        self.out = np.array(rgb, dtype=np.uint8, copy=True, order="C")
        self.h, self.w = self.out.shape[:2]
        self.unit = self.h / REFERENCE_HEIGHT
        self.cap = cap_px(self.h)
        self.strokes = np.zeros((self.h, self.w), np.uint8)
        self.mark_boxes: list[tuple[float, float, float, float]] = []
        self.requests: list[LabelRequest] = []
        self.leader_px = max(1, round(1.5 * self.unit))
        self.mask = None if mask is None else np.asarray(mask, bool)
        self.edge = None
        if self.mask is not None and self.mask.any():
            found, _ = cv2.findContours(self.mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
            if draw_outline:
                cv2.drawContours(self.out, found, -1, outline_colour, max(1, round(self.unit)), cv2.LINE_AA)
            self.edge = np.zeros((self.h, self.w), np.uint8)
            cv2.drawContours(self.edge, found, -1, 1, max(3, round(3 * self.unit)))

    def px(self, v: float) -> float:
        """``v`` pixels of a 480-row image, on this one."""
        return v * self.unit

    # -- marks and strokes
    def _stroke_raster(self, a, b, width: int) -> None:
        cv2.line(self.strokes, subpixel(a), subpixel(b), 1, width, cv2.LINE_8, shift=4)

    def line(self, a, b, colour, width: int | None = None, casing: bool = True) -> None:
        """A straight stroke from ``a`` to ``b`` (with a dark casing so it reads on a light table)."""
        width = width or max(1, round(2 * self.unit))
        if casing:
            cv2.line(self.out, subpixel(a), subpixel(b), CASING, width + 2, cv2.LINE_AA, shift=4)
        cv2.line(self.out, subpixel(a), subpixel(b), colour, width, cv2.LINE_AA, shift=4)
        self._stroke_raster(a, b, width + 2)

    def add_mark(self, box) -> None:
        """A region no label may cover (x0, y0, x1, y1)."""
        self.mark_boxes.append(tuple(float(v) for v in box))

    def ring(self, p, r: float, colour, width: float | None = None) -> tuple:
        """A hollow ring (push starts, PIVOT tails); returns its mark box."""
        width = width or max(2, round(2.5 * self.unit))
        c = subpixel(p)
        cv2.circle(self.out, c, int(round(r * 16)), CASING, int(width) + 2, cv2.LINE_AA, shift=4)
        cv2.circle(self.out, c, int(round(r * 16)), colour, int(width), cv2.LINE_AA, shift=4)
        e = r + width / 2 + 1
        box = (p[0] - e, p[1] - e, p[0] + e, p[1] + e)
        self.add_mark(box)
        return box

    def dot(self, p, r: float, colour) -> tuple:
        """A filled dot in a white ring and a dark ring (grasp keypoints, PIVOT points); returns its mark box."""
        c = subpixel(p)
        ring = max(1.0, 1.5 * self.unit)
        cv2.circle(self.out, c, int(round((r + 2 * ring) * 16)), CASING, -1, cv2.LINE_AA, shift=4)
        cv2.circle(self.out, c, int(round((r + ring) * 16)), (255, 255, 255), -1, cv2.LINE_AA, shift=4)
        cv2.circle(self.out, c, int(round(r * 16)), colour, -1, cv2.LINE_AA, shift=4)
        e = r + 2 * ring + 1
        box = (p[0] - e, p[1] - e, p[0] + e, p[1] + e)
        self.add_mark(box)
        return box

    def small_dot(self, p, r: float, colour) -> tuple:
        """A small vertex dot with a dark edge (grid and cube vertices)."""
        c = subpixel(p)
        cv2.circle(self.out, c, int(round((r + 1) * 16)), CASING, -1, cv2.LINE_AA, shift=4)
        cv2.circle(self.out, c, int(round(r * 16)), colour, -1, cv2.LINE_AA, shift=4)
        e = r + 1.0
        box = (p[0] - e, p[1] - e, p[0] + e, p[1] + e)
        self.add_mark(box)
        return box

    def arrow(self, a, b, colour, head_colour=None, width: int | None = None, head: float | None = None) -> tuple:
        """A shaft from ``a`` to the base of a filled head whose tip is ``b``; returns the head's mark box."""
        a, b = np.asarray(a, float), np.asarray(b, float)
        width = width or max(1, round(2 * self.unit))
        head = head or self.px(13.0)
        v = b - a
        n = float(np.hypot(*v))
        if n < 1e-6:
            return self.ring(b, self.px(4), head_colour or colour)
        u = v / n
        head = min(head, 0.6 * n)
        base = b - u * head
        self.line(a, base + u * 1.0, colour, width)
        perp = np.array([-u[1], u[0]])
        tri = np.array([b, base + perp * head * 0.5, base - perp * head * 0.5])
        pts = np.round(tri * 16).astype(np.int32).reshape(-1, 1, 2)
        cv2.fillConvexPoly(self.out, pts, head_colour or colour, cv2.LINE_AA, shift=4)
        cv2.polylines(self.out, [pts], True, CASING, 1, cv2.LINE_AA, shift=4)
        x0, y0 = tri.min(axis=0) - 1.5
        x1, y1 = tri.max(axis=0) + 1.5
        box = (x0, y0, x1, y1)
        self.add_mark(box)
        return box

    # -- labels
    def label(self, text: str, mark, plate_style="pivot", kind: str = "", mark_r: float | None = None,
              mark_box=None, prefer=None, prefer_weight: float = 1.0, region=None, optional: bool = False,
              max_dist: float | None = None, priority: int = 0, tick: bool = False,
              rim: float | None = None, max_turn_deg: float = 180.0) -> LabelRequest:
        """Ask for a label ``text`` attached to ``mark`` (placed in :meth:`finish`)."""
        st = style(plate_style)
        patch = plate(text, st, self.cap)
        req = LabelRequest(text, (float(mark[0]), float(mark[1])), st, kind,
                           self.px(3.0) if mark_r is None else float(mark_r),
                           None if mark_box is None else tuple(float(v) for v in mark_box),
                           None if prefer is None else (float(prefer[0]), float(prefer[1])), prefer_weight,
                           None if region is None else tuple(float(v) for v in region), optional, max_dist,
                           priority, (patch.shape[1], patch.shape[0]), tick, rim, max_turn_deg)
        self.requests.append(req)
        return req

    def finish(self) -> np.ndarray:
        """Place and draw every label (leaders first, plates on top); the image, with its labels recorded."""
        fixed = [lb.box_px for lb in self.prior]
        cover = None if self.mask is None else self.mask.astype(np.uint8)
        placed = place_labels(self.requests, self.out.shape, self.cap, self.mark_boxes, fixed, self.edge, cover,
                              self.strokes)
        labels = list(self.prior)
        drawn = []
        for req, (box, leader) in zip(self.requests, placed):
            if box is None:
                continue
            x0, y0, x1, y1 = (int(v) for v in box)
            if leader:
                m = np.asarray(req.mark, float)
                end = np.array([min(max(m[0], x0), x1 - 1), min(max(m[1], y0), y1 - 1)], float)
                v = end - m
                start = m + v / max(float(np.hypot(*v)), 1e-9) * (req.mark_r if req.rim is None else req.rim)
                cv2.line(self.out, subpixel(start), subpixel(end), CASING, self.leader_px + 2, cv2.LINE_AA, shift=4)
                cv2.line(self.out, subpixel(start), subpixel(end), req.plate_style.border if
                         sum(req.plate_style.border) > 150 else (255, 255, 255), self.leader_px, cv2.LINE_AA, shift=4)
            drawn.append((req, (x0, y0, x1, y1), leader))
        for req, (x0, y0, _, _), _ in drawn:
            paste(self.out, plate(req.text, req.plate_style, self.cap), x0, y0,
                  _blend_parts(req.text, req.plate_style, self.cap))
        for req, box, leader in drawn:
            labels.append(Label(req.text, req.mark, box, req.kind, req.mark_box, bool(leader)))
        return _record(self.out, labels)


# ------------------------------------------------------------------ the sequential placer (kept for callers)
class LabelPlacer:
    """One label at a time: the first free candidate around its anchor (the older, simpler API).

    Overlays use :class:`Canvas`, which places all of an image's labels
    together; this stays for code that places labels one by one.
    """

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
        for r in (gap, gap + 10, gap + 22, gap + 36, gap + 56, gap + 84, gap + 120):
            for ang in np.radians(np.arange(0, 360, 22.5)):
                cx = ax + (r + w / 2 * abs(np.cos(ang)) + h / 2 * abs(np.sin(ang))) * np.cos(ang)
                cy = ay - (r + w / 2 * abs(np.cos(ang)) + h / 2 * abs(np.sin(ang))) * np.sin(ang)
                box = (round(cx - w / 2), round(cy - h / 2), round(cx - w / 2) + w, round(cy - h / 2) + h)
                if self._free(box):
                    self.boxes.append(box)
                    return box[0], box[1]
        x = min(max(ax + gap, 0), self.w - w)
        y = min(max(ay - h - gap, 0), self.h - h)
        self.boxes.append((x, y, x + w, y + h))
        return x, y


def draw_label(img: Image.Image, placer: LabelPlacer, anchor, text: str, colour, size: int = 15) -> None:
    """Draw ``text`` on a plate (border ``colour``) near ``anchor``, where ``placer`` finds room."""
    cap = max(MIN_CAP_PX, int(round(size * 0.73)))
    patch = plate(text, PlateStyle((255, 255, 255), (0, 0, 0), tuple(colour)), cap)
    x, y = placer.place(anchor, (patch.shape[1], patch.shape[0]))
    img.paste(Image.fromarray(patch), (int(round(x)), int(round(y))), Image.fromarray(patch))


# ------------------------------------------------------------------ the overlays
def _unit(v) -> np.ndarray:
    v = np.asarray(v, float)
    n = float(np.hypot(*v))
    return v / n if n > 1e-9 else np.zeros(2)


def pushlines_onto(cv: Canvas, lines: list[PushLine]) -> None:
    """Push lines on ``cv``: yellow shafts, a hollow red ring at each start P, a cyan arrow head at each end D."""
    r = cv.px(6.0)
    heads = {}
    for ln in lines:
        u = _unit(np.subtract(ln.end, ln.start))
        heads[ln.index] = cv.arrow(np.asarray(ln.start, float) + u * r, ln.end, LINE_COLOUR, D_COLOUR)
    rings = {ln.index: cv.ring(ln.start, r, P_COLOUR) for ln in lines}
    for ln in lines:
        u = _unit(np.subtract(ln.end, ln.start))
        cv.label(f"P{ln.index}", ln.start, "push_start", "push_start", mark_r=r + cv.px(2.0),
                 mark_box=rings[ln.index], prefer=-u)
        cv.label(f"D{ln.index}", ln.end, "push_end", "push_end", mark_r=cv.px(4.0), mark_box=heads[ln.index],
                 prefer=u)


def keypoints_onto(cv: Canvas, keypoints: list[Keypoint], mask: np.ndarray | None = None,
                   priority: int = 0, prefix: str = "P", colour=KEY_COLOUR, plate_style="keypoint") -> None:
    """Grasp keypoints on ``cv``: filled magenta dots in white rings, labelled P1..P5 on yellow plates.

    ``prefix``, ``colour`` and ``plate_style`` let another set of keypoints read apart (MOKA's blue Q1..Q6 on
    the object acted on, beside its red P1..P6 on the object grasped)."""
    r = cv.px(5.0)
    inner = [kp.xy for kp in keypoints if kp.kind == "centroid"]
    m = cv2.moments(np.asarray(mask, np.uint8), binaryImage=True) if mask is not None and not inner else {"m00": 0}
    if inner:  # the mask's centroid (moved onto the mask where it fell off)
        centre = np.asarray(inner[0], float)
    elif m["m00"] > 0:
        centre = np.array([m["m10"] / m["m00"], m["m01"] / m["m00"]])
    elif keypoints:
        centre = np.mean([kp.xy for kp in keypoints], axis=0)
    else:
        centre = np.zeros(2)
    boxes = [cv.dot(kp.xy, r, colour) for kp in keypoints]
    for kp, box in zip(keypoints, boxes):
        out = np.asarray(kp.xy, float) - centre
        prefer = None if kp.kind == "centroid" or np.hypot(*out) < 1.0 else out
        cv.label(f"{prefix}{kp.index}", kp.xy, plate_style, "keypoint", mark_r=(box[2] - box[0]) / 2,
                 mark_box=box, prefer=prefer, priority=priority)


def draw_numbered_circles(rgb: np.ndarray, centres, labels, radius: float, tails=None,
                          mask: np.ndarray | None = None, colours=None, edge=(25, 25, 25),
                          alpha: float = 0.6) -> np.ndarray:
    """PIVOT's marks: a white disc of ``radius`` with a dark edge and its number in black at its centre.

    The original (the PIVOT authors' demo) draws each candidate as such a disc, blended at ``alpha`` 0.6 over
    the image, the label centred in it. ``tails``: where each candidate's arrow starts (a push), drawn in its
    own colour (``colours``) from a small ring to the disc's edge, under the discs. The discs are drawn in
    order, so a later one covers an earlier where they meet (the sampler keeps them apart). The labels are
    recorded (:func:`labels_of`), each box the number's own (inside its disc).
    """
    centres = np.asarray(centres, float).reshape(-1, 2)
    labels = [str(t) for t in labels]
    if len(labels) != len(centres):
        raise ValueError(f"{len(centres)} circles but {len(labels)} labels: give one label per circle")
    if tails is not None and len(tails) != len(centres):
        raise ValueError(f"{len(centres)} circles but {len(tails)} arrow tails: give one tail per circle, or none")
    cv = Canvas(rgb, mask)
    if tails is not None:
        colours = colours or [LINE_COLOUR] * len(centres)
        for t, c, col in zip(np.asarray(tails, float), centres, colours):
            v = c - t
            n = float(np.hypot(*v))
            tip = c - v / n * radius if n > radius else c  # the head touches the disc's edge
            cv.arrow(t, tip, col, col)
            cv.ring(t, cv.px(3.5), col, max(1, round(2 * cv.unit)))
    out = cv.finish()
    overlay = out.copy()
    r16 = int(round(radius * 16))
    width = max(2, round(3 * cv.unit))
    for c in centres:
        cv2.circle(overlay, subpixel(c), r16, edge, width, cv2.LINE_AA, shift=4)
        cv2.circle(overlay, subpixel(c), r16, (255, 255, 255), -1, cv2.LINE_AA, shift=4)
    out = cv2.addWeighted(overlay, alpha, out, 1 - alpha, 0)
    img = Image.fromarray(out)
    draw = ImageDraw.Draw(img)
    font = _font(max(8, int(round(radius))))
    drawn = list(labels_of(rgb) or [])
    for c, text in zip(centres, labels):
        at = (float(c[0]), float(c[1]))
        draw.text(at, text, font=font, fill=(0, 0, 0), anchor="mm")
        x0, y0, x1, y1 = draw.textbbox(at, text, font=font, anchor="mm")  # the number's own box, inside its disc
        drawn.append(Label(text, at, (int(x0), int(y0), int(np.ceil(x1)), int(np.ceil(y1))), "pivot_circle"))
    return _record(np.asarray(img).copy(), drawn)


def draw_pushlines(rgb: np.ndarray, lines: list[PushLine], mask: np.ndarray | None = None) -> np.ndarray:
    """Each line as an arrow P->D with its P and D labelled (the paper's Fig. 3)."""
    cv = Canvas(rgb, mask)
    pushlines_onto(cv, lines)
    return cv.finish()


def draw_keypoints(rgb: np.ndarray, keypoints: list[Keypoint], mask: np.ndarray | None = None) -> np.ndarray:
    """Each keypoint as a ringed dot labelled P1..P5."""
    cv = Canvas(rgb, mask)
    keypoints_onto(cv, keypoints, mask)
    return cv.finish()


def grid_label(gx: float, gy: float) -> str:
    """The drawn label of a grid vertex: the paper's ``[x; y]`` made compact enough to sit beside a vertex of a
    5x5 grid at 640x480 (no space, no trailing ``.0``: ``[3;1]``, ``[3.5;1]``, ``[1.7;3.3]``)."""
    def num(v: float) -> str:
        return f"{v:.1f}".rstrip("0").rstrip(".") if abs(v - round(v)) > 0.05 else f"{round(v):d}"

    return f"[{num(gx)};{num(gy)}]"


def _grid_pixels(grid: TableGrid, gxy, z: float = 0.0) -> np.ndarray:
    """Pixels of many grid coordinates at once (what :meth:`TableGrid.to_pixel` gives one by one)."""
    g = np.atleast_2d(np.asarray(gxy, float)) * grid.spec.cell_m
    pts = np.column_stack([g, np.full(len(g), z), np.ones(len(g))]) @ grid.T_base_marker.T
    return grid.camera.project(pts[:, :3])


_VERTEX_SIDE = (1.0, -1.0)  # grid labels rather up-right of their vertex, the same corner for all


def draw_grid(rgb: np.ndarray, grid: TableGrid, step: float = 1.0, labels: bool = True,
              avoid: np.ndarray | None = None, label_size: int | None = None) -> np.ndarray:
    """The table grid projected from the marker's pose, each vertex dotted and labelled ``[x; y]``.

    ``label_size`` is ignored (labels follow :func:`cap_px`); a vertex label
    with no free place beside its vertex is left out. ``avoid`` is the target's
    mask: no label crosses its edge, and labels on it cost more.
    """
    cv = Canvas(rgb, avoid, draw_outline=False)
    n = grid.spec.cells
    vals = np.round(np.arange(0.0, n + 1e-9, step), 6)
    ends = [e for v in vals for e in ((v, 0.0), (v, n), (0.0, v), (n, v))]
    px = _grid_pixels(grid, ends)
    for pa, pb in zip(px[0::2], px[1::2]):
        if np.all(np.isfinite([*pa, *pb])):
            cv2.line(cv.out, subpixel(pa), subpixel(pb), GRID_COLOUR, max(1, round(cv.unit)), cv2.LINE_AA, shift=4)
            cv._stroke_raster(pa, pb, 1)
    if not labels:
        return _record(cv.out, cv.prior)
    r = cv.px(2.5)
    verts = grid.vertices(step)
    for (gx, gy), p in zip(verts, _grid_pixels(grid, verts)):
        if np.all(np.isfinite(p)) and 0 <= p[0] < cv.w and 0 <= p[1] < cv.h:
            box = cv.small_dot(p, r, GRID_COLOUR)
            cv.label(grid_label(gx, gy), p, "grid", "grid", mark_r=r + cv.px(3), mark_box=box, prefer=_VERTEX_SIDE,
                     prefer_weight=1.5, optional=True, max_dist=1.0 * cv.cap, tick=True, rim=r + 1, max_turn_deg=45)
    return cv.finish()


def draw_cube(rgb: np.ndarray, cube: ObserveCube, avoid: np.ndarray | None = None) -> np.ndarray:
    """The observe cube: a 3x3 grid in each of its three colour-coded layers, layer 0's vertices labelled."""
    cv = Canvas(rgb, avoid, draw_outline=False)
    n = cube.grid.spec.cells
    vals = np.linspace(0.0, n, cube.divisions + 1)
    width = max(1, round(2 * cv.unit))
    ends = [e for v in vals for e in ((v, 0.0), (v, n), (0.0, v), (n, v))]
    for z, colour in zip(cube.LAYERS_M, cube.LAYER_COLOURS):
        px = _grid_pixels(cube.grid, ends, z)
        for pa, pb in zip(px[0::2], px[1::2]):
            if np.all(np.isfinite([*pa, *pb])):
                cv2.line(cv.out, subpixel(pa), subpixel(pb), colour, width, cv2.LINE_AA, shift=4)
                cv._stroke_raster(pa, pb, width)
    r = cv.px(3.0)
    verts = cube.vertices()
    for (gx, gy), p in zip(verts, _grid_pixels(cube.grid, verts)):
        if np.all(np.isfinite(p)) and 0 <= p[0] < cv.w and 0 <= p[1] < cv.h:
            box = cv.small_dot(p, r, cube.LAYER_COLOURS[0])
            cv.label(grid_label(gx, gy), p, "cube", "cube", mark_r=r + cv.px(4), mark_box=box, prefer=_VERTEX_SIDE,
                     prefer_weight=1.5, optional=True, max_dist=1.5 * cv.cap, tick=True, rim=r + 1, max_turn_deg=45)
    return cv.finish()

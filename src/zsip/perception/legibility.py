"""Checks that an overlay's labels can be read and attached: geometry (no overlaps) and an OCR read of each.

Both work from the label list an overlay records (:func:`zsip.perception.overlay.labels_of`,
or the ``NAME.labels.json`` beside its PNG), so they check exactly what a model is sent:

* :func:`layout_problems` — label boxes that overlap one another, cover a
  mark (a dot, ring or arrow head of any label), or cross the target's
  outline.
* :func:`read_labels` — an off-the-shelf OCR model (``rapidocr-onnxruntime``,
  its models inside the wheel; recognition only) reads the text inside each
  label's recorded box (a small margin around it, upscaled 2x); a label is
  read when the text matches once case, spaces and full-width forms are set
  aside.
"""

from __future__ import annotations

import functools
import unicodedata
from dataclasses import dataclass

import cv2
import numpy as np

from zsip.extras import require


def _as_dict(label) -> dict:
    return label if isinstance(label, dict) else label.to_dict()


def _overlap(a, b) -> bool:
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]


def layout_problems(labels, outline: np.ndarray | None = None) -> list[str]:
    """What is wrong with a drawn label layout, in words (empty when none): overlapping label boxes, a label
    box on a mark, a label box across ``outline`` (a boolean raster of the target's outline pixels)."""
    items = [_as_dict(lb) for lb in labels]
    out = []
    for i, a in enumerate(items):
        for b in items[i + 1:]:
            if _overlap(a["box_px"], b["box_px"]):
                out.append(f"label {a['text']!r} overlaps label {b['text']!r}")
        for b in items:
            mb = b.get("mark_box_px")
            if mb is not None and _overlap(a["box_px"], mb):
                whose = "its own" if b is a else f"{b['text']!r}'s"
                out.append(f"label {a['text']!r} covers {whose} mark")
        if outline is not None:
            x0, y0, x1, y1 = (int(v) for v in a["box_px"])
            if outline[max(y0, 0):max(y1, 0), max(x0, 0):max(x1, 0)].any():
                out.append(f"label {a['text']!r} crosses the target's outline")
    return out


def overlapping_pairs(labels) -> int:
    """How many pairs of label boxes overlap."""
    boxes = [_as_dict(lb)["box_px"] for lb in labels]
    return sum(_overlap(a, b) for i, a in enumerate(boxes) for b in boxes[i + 1:])


def outline_raster(mask: np.ndarray) -> np.ndarray:
    """The target's outline as :class:`~zsip.perception.overlay.Canvas` draws it (1 px contour), as booleans."""
    found, _ = cv2.findContours(np.asarray(mask, np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    edge = np.zeros(mask.shape[:2], np.uint8)
    cv2.drawContours(edge, found, -1, 1, 1)
    return edge.astype(bool)


# ------------------------------------------------------------------ OCR
@functools.lru_cache(maxsize=1)
def ocr_engine(threads: int = 1):
    """rapidocr's engine (recognition is what is used), loaded once."""
    rapidocr = require("rapidocr_onnxruntime")
    return rapidocr.RapidOCR(intra_op_num_threads=threads, inter_op_num_threads=1)


def normalise(text: str) -> str:
    """Text as compared: NFKC (full-width brackets and semicolons become ASCII), no spaces, upper case."""
    return "".join(unicodedata.normalize("NFKC", str(text)).split()).upper()


@dataclass
class Reading:
    text: str
    read: str
    score: float

    @property
    def ok(self) -> bool:
        return normalise(self.read) == normalise(self.text)


def crop_label(image: np.ndarray, box, margin: int = 0, scale: float = 2.0) -> np.ndarray:
    """The label's box with ``margin`` pixels round it, upscaled ``scale`` times, as BGR (what OCR takes)."""
    h, w = image.shape[:2]
    x0, y0, x1, y1 = (int(v) for v in box)
    x0, y0, x1, y1 = max(x0 - margin, 0), max(y0 - margin, 0), min(x1 + margin, w), min(y1 + margin, h)
    crop = np.ascontiguousarray(image[y0:y1, x0:x1, :3])
    if scale != 1.0 and crop.size:
        crop = cv2.resize(crop, None, fx=scale, fy=scale, interpolation=cv2.INTER_CUBIC)
    return cv2.cvtColor(crop, cv2.COLOR_RGB2BGR)


def read_labels(image: np.ndarray, labels, engine=None, margin: int = 0, scale: float = 2.0) -> list[Reading]:
    """OCR of each label inside its recorded box on ``image``; one :class:`Reading` per label, in order."""
    items = [_as_dict(lb) for lb in labels]
    if not items:
        return []
    engine = engine or ocr_engine()
    crops = [crop_label(image, it["box_px"], margin, scale) for it in items]
    results, _ = engine.text_rec(crops)
    return [Reading(it["text"], str(r[0]), float(r[1])) for it, r in zip(items, results)]

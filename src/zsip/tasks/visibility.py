"""The one visibility test: could a reader see the task's goal in the image a model was given?

Shared by the expert's success check, the oracle VLM's decision to answer,
and the tests that a goal is hidden at the start. A goal (an object, or a
text face such as ``"eraser/text"``) counts as **visible** in an image when
it is *there* and *legible*:

there
    1. at least ``MIN_PIXELS`` of its pixels show in the rendered segmentation,
    2. those are at least ``goal.min_fraction`` of the pixels it would cover if
       nothing stood in front of it (the *unoccluded* count, rendered with every
       other geom left out, from the same camera at the same instant),
    3. a text face faces the camera (its outward normal within ``MAX_FACE_ANGLE``
       of the direction to the camera), so the edge of a face-down label does
       not count as readable, and
    4. where the goal sets ``min_brightness``, the mean luminance (Rec. 601,
       0-255) of its visible pixels reaches it (a screw in deep shadow is there
       in the segmentation but not to a camera's eye);

legible
    * **an object** spans at least ``MIN_SPAN_PX`` pixels: the longer side of the
      smallest rotated rectangle around its visible pixels;
    * **a text** is read by an OCR model (RapidOCR, PP-OCRv4, its models inside
      the ``rapidocr-onnxruntime`` wheel): every word of ``goal.text`` appears in
      what it reads (case and punctuation aside). It reads the region of the
      image around the text face at the image's own pixels (a margin around the
      face, nothing upscaled), as it is and turned upright both ways (the face's
      long axis level), as a person turns a page; see :func:`read_text`.

An image is one the model was given: the frame the decision is about and any
``views`` of the same instant (a zoomed crop, when a method sends one): the
goal is legible when it is in any of them.

Why ``MIN_SPAN_PX`` is 60: a capable multimodal model, answering from the
640x480 wrist image alone, could not name the pen drive (~48 px long here),
the strawberry (~32-38 px) or the screw (~29 px: "a screw or nail, I cannot
tell which"), while the box of paper clips (81 px) is the size the paper's
answers name; 60 lies between (issues 12 and 14 of this project). Measured at
the state the expert leaves, cam1 (seeds 0-2): box of paper clips 81 px,
pen drive 48, strawberry 38 (from the expert's observe pose), screw 29; the
eraser's text in cam2 214 px. OCR at the same states: Task IV's word (~39x16
px, turned with the sheet) is read in 10 of 10 seeds once turned upright
(7 of 10 as it is, none from the whole image); Tasks VI and VII's text in
cam2 in every seed; with the goal covered, never.

It counts as **hidden** (the start state of every task) when the visible
share is below ``HIDDEN_FRACTION`` (10 %) or it is too dark or faces away.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from functools import cache

import cv2
import numpy as np

from zsip.sim.world import World
from zsip.tasks.base import Goal
from zsip.types import Frame

MIN_PIXELS = 40
HIDDEN_FRACTION = 0.10
MAX_FACE_ANGLE = np.radians(70)
#: the longer side (px) an object must span in an image to be named (see the module docstring)
MIN_SPAN_PX = 60.0
#: the margin kept around a text face for OCR, as a share of its size, and at least this many pixels
OCR_MARGIN = 0.5
OCR_MARGIN_PX = 12
#: RapidOCR's score below which a reading is dropped
OCR_MIN_SCORE = 0.5


@dataclass(frozen=True)
class Visibility:
    label: str
    camera: str
    visible_px: int
    unoccluded_px: int
    fraction: float
    brightness: float | None  # mean luminance of the visible pixels
    facing: bool
    visible: bool  # there and legible: a reader could answer from the image
    hidden: bool
    there: bool = False  # conditions 1-4: enough of it shows, lit and facing the camera
    span_px: float = 0.0  # the longer side of its visible pixels' rotated bounding box, in the best image
    read: str | None = None  # for a text goal: what the OCR read (None when it was not asked)
    legible: bool = False  # large enough to name (an object) or read by the OCR (a text)
    reason: str = ""

    def to_dict(self) -> dict:
        return asdict(self)


def luminance(rgb: np.ndarray) -> np.ndarray:
    return rgb[..., 0] * 0.299 + rgb[..., 1] * 0.587 + rgb[..., 2] * 0.114


def _facing(world: World, label: str, camera: str) -> bool:
    if label not in world.face_normals:
        return True
    body, n_local = world.face_normals[label]
    b = world.data.body(body)
    n = b.xmat.reshape(3, 3) @ n_local
    gid = world.model.geom(label).id
    to_cam = world.camera_info(camera).T_base_cam[:3, 3] - world.data.geom_xpos[gid]
    return bool(float(n @ to_cam / np.linalg.norm(to_cam)) >= np.cos(MAX_FACE_ANGLE))


def goal_visibility(world: World, goal: Goal, frame: Frame | None = None, views: Sequence[Frame] = ()) -> Visibility:
    """Evaluate the visibility test for ``goal`` in ``frame``, at the state the frame was rendered in.

    ``frame`` is the image the decision is about; one of another camera than
    the goal's, or none, means the goal's camera rendered now. A frame from an
    earlier instant (its ``state`` differs from the world's now: a cam2 image
    taken while an object was held, judged after it was put back) is judged
    with the world restored to that instant (:meth:`World.restored`) and put
    back exactly afterwards. (The state is the one after the physics step that
    the image shows, so the kinematics recomputed from it can differ from the
    image's by one time step, about a tenth of a micrometre here.)

    ``views`` are further images of the same instant that the model was given
    (a zoomed view: a :class:`Frame` with its own ``rgb``, ``seg`` and
    ``labels``); the size and legibility test passes when it passes in any
    image. A text goal needs ``goal.text`` (``Scene.goal`` fills it in);
    without it, any reading of three letters or more counts.
    """
    if frame is None or frame.camera.name != goal.camera:
        frame = world.render(goal.camera, depth=False)
    state = frame.state
    if state is None or state.same_as(world.snapshot()):
        return _judge(world, goal, frame, views)
    with world.restored(state):
        return _judge(world, goal, frame, views)


def _judge(world: World, goal: Goal, frame: Frame, views: Sequence[Frame]) -> Visibility:
    """The visibility test with the world at the state ``frame`` shows."""
    mask = frame.mask(goal.label)
    visible = int(mask.sum())
    alone = world.render_seg(goal.camera, only={goal.label})
    unoccluded = int((alone == world.labels.index(goal.label)).sum())
    fraction = visible / unoccluded if unoccluded else 0.0
    bright = float(luminance(frame.rgb[mask].astype(float)).mean()) if visible else None
    lit = goal.min_brightness is None or (bright is not None and bright >= goal.min_brightness)
    facing = _facing(world, goal.label, goal.camera)
    there = visible >= MIN_PIXELS and fraction >= goal.min_fraction and facing and lit
    hidden = fraction < HIDDEN_FRACTION or not facing or not lit
    span, read, legible = 0.0, None, False
    if there:
        span, read, legible = _legibility(goal, [frame, *views])
    reason = _reason(goal, visible, fraction, facing, lit, bright, there, span, read, legible)
    return Visibility(goal.label, goal.camera, visible, unoccluded, round(fraction, 4),
                      None if bright is None else round(bright, 1), facing, there and legible, hidden,
                      there, round(span, 1), read, legible, reason)


def _reason(goal, visible, fraction, facing, lit, bright, there, span, read, legible) -> str:
    if not there:
        if visible < MIN_PIXELS or fraction < goal.min_fraction:
            return f"only {fraction:.0%} of it shows ({visible} px; {goal.min_fraction:.0%} needed)"
        if not facing:
            return "its face is turned away from the camera"
        return f"too dark to make out (mean luminance {bright:.0f} < {goal.min_brightness:.0f})"
    if is_text(goal):
        if legible:
            return f"the OCR reads {read!r}"
        return f"the text is there but the OCR cannot read {goal.text or 'it'} (it read {read!r})"
    if legible:
        return f"it spans {span:.0f} px"
    return f"it is there but too small to name: {span:.0f} px < {MIN_SPAN_PX:.0f} px"


def is_text(goal: Goal) -> bool:
    return goal.label.endswith("/text")


def span_px(mask: np.ndarray) -> float:
    """The longer side (px) of the smallest rotated rectangle around the mask's pixels."""
    ys, xs = np.nonzero(mask)
    if len(xs) < 3:
        return float(len(xs))
    (_, _), (w, h), _ = cv2.minAreaRect(np.stack([xs, ys], 1).astype(np.float32))
    return float(max(w, h) + 1.0)


def _legibility(goal: Goal, images: Sequence[Frame]) -> tuple[float, str | None, bool]:
    """(span in the best image, what the OCR read, legible) over the images the model was given."""
    best_span, readings = 0.0, []
    for img in images:
        mask = img.mask(goal.label)
        if mask.sum() < MIN_PIXELS:
            continue
        span = span_px(mask)
        best_span = max(best_span, span)
        if not is_text(goal):
            if span >= MIN_SPAN_PX:
                return span, None, True
            continue
        for reading in read_text(img.rgb, mask):
            readings.append(reading)
            if text_matches(reading, goal.text):
                return best_span, reading, True
    if is_text(goal):
        return best_span, " | ".join(r for r in readings if r) or "", False
    return best_span, None, False


def text_matches(reading: str, expected: str | None) -> bool:
    """Every word of ``expected`` appears in ``reading`` (letters and digits only, case aside)."""
    got = _letters(reading)
    if expected is None:
        return len(got) >= 3
    words = [_letters(w) for w in expected.split()]
    return bool(words) and all(w and w in got for w in words)


def _letters(text: str) -> str:
    return re.sub(r"[^A-Z0-9]", "", text.upper())


@cache
def _ocr():
    from zsip.extras import require

    engine = require("rapidocr_onnxruntime")
    # one thread: the benchmark runs an episode per core already
    return engine.RapidOCR(intra_op_num_threads=1, inter_op_num_threads=1)


def ocr(rgb: np.ndarray) -> str:
    """What the OCR reads in ``rgb`` (H x W x 3, uint8): its readings scoring at least ``OCR_MIN_SCORE``, joined."""
    result, _ = _ocr()(np.ascontiguousarray(rgb[..., ::-1]))  # RapidOCR takes OpenCV's BGR order
    return " ".join(str(text) for _, text, score in (result or []) if float(score) >= OCR_MIN_SCORE)


def read_text(rgb: np.ndarray, mask: np.ndarray):
    """What the OCR reads around the text face ``mask``: the crop as it is, then turned upright both ways.

    Yields one reading per try (the caller stops at the one it needs). The
    crop keeps the image's own pixels: a margin of ``OCR_MARGIN`` of the
    face's size (at least ``OCR_MARGIN_PX``); the turned crops are rotated
    about the face's centre by the angle of its long axis, and by that plus
    180 degrees, at scale 1 (no detail is added).
    """
    ys, xs = np.nonzero(mask)
    x0, x1, y0, y1 = xs.min(), xs.max() + 1, ys.min(), ys.max() + 1
    m = int(max(OCR_MARGIN_PX, OCR_MARGIN * max(x1 - x0, y1 - y0)))
    h, w = mask.shape
    yield ocr(rgb[max(0, y0 - m):min(h, y1 + m), max(0, x0 - m):min(w, x1 + m)])
    (cx, cy), (rw, rh), angle = cv2.minAreaRect(np.stack([xs, ys], 1).astype(np.float32))
    if rw < rh:
        angle, rw, rh = angle + 90.0, rh, rw
    out_w = int(rw * (1 + OCR_MARGIN) + 2 * OCR_MARGIN_PX)
    out_h = int(rh * (1 + 2 * OCR_MARGIN) + 2 * OCR_MARGIN_PX)
    for turn in (0.0, 180.0):
        M = cv2.getRotationMatrix2D((cx, cy), angle + turn, 1.0)
        M[0, 2] += out_w / 2 - cx
        M[1, 2] += out_h / 2 - cy
        yield ocr(cv2.warpAffine(rgb, M, (out_w, out_h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE))

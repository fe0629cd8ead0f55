"""What an action did, in words a model can use: measured from the images before and after, as a real system would.

The text says what happened to the target (moved 12 cm towards the top-left
of the image, turned about 30°, lifted, shown to the fixed camera and put
back), what else moved among the objects the analyser listed, and for a
failure its cause by name. It is measured from what any RGB-D camera and a
text-prompted segmenter give (each object's mask before and after, its
pixels deprojected through depth into the base frame), never from the
simulator's state, so a real lab gets the same words. The gripper's path
length stays in the metrics, not in the text the model reads.
"""

from __future__ import annotations

import numpy as np

from zsip.errors import ZsipError
from zsip.perception.geometry import deproject
from zsip.perception.zoom import region_box
from zsip.robot.base import MotionResult
from zsip.types import Frame

MOVED_M = 0.015  # less than this is "did not move" (depth noise, settling)
TURNED_DEG = 10.0

FAILURE_WORDS = {
    "out_of_bounds": "the target point is outside the area the arm may reach",
    "unreachable": "the arm cannot reach that pose",
    "planning_failed": "no collision-free path was found",
    "collision": "the motion would have hit something",
    "grasp_failed": "the fingers closed on nothing or the object slipped out",
    "execution_failed": "the arm was stopped before it got there",
}


def _points(frame: Frame, mask: np.ndarray, n: int = 300) -> np.ndarray | None:
    """Base-frame points of a mask's pixels with valid depth (a subsample)."""
    ys, xs = np.nonzero(mask)
    if frame.depth is None or len(xs) < 12:
        return None
    k = max(1, len(xs) // n)
    pts = [deproject((x, y), frame.depth[y, x], frame.camera) for x, y in zip(xs[::k], ys[::k])
           if np.isfinite(frame.depth[y, x]) and frame.depth[y, x] > 0]
    return np.array(pts) if len(pts) >= 6 else None


def _heading(pts: np.ndarray) -> float | None:
    """Direction (deg, mod 180) of the footprint's long axis in the table plane; None for a round footprint."""
    xy = pts[:, :2] - pts[:, :2].mean(axis=0)
    w, v = np.linalg.eigh(np.cov(xy.T))
    if w[1] < 1.5 * max(w[0], 1e-12):
        return None
    return float(np.degrees(np.arctan2(v[1, 1], v[0, 1])) % 180.0)


def image_direction(frame: Frame, start, end) -> str:
    """Which way the base-frame displacement start -> end runs in ``frame``'s image ("towards the top-left")."""
    uv = frame.camera.project(np.array([start, end], float))
    if not np.all(np.isfinite(uv)):
        return ""
    dx, dy = uv[1] - uv[0]
    words = []
    if abs(dy) > 0.4 * abs(dx):
        words.append("top" if dy < 0 else "bottom")
    if abs(dx) > 0.4 * abs(dy):
        words.append("left" if dx < 0 else "right")
    return "towards the " + "-".join(words) + " of the image"


def target_box(segmenter, frame: Frame, name: str):
    """The bounding box of ``name``'s mask in ``frame`` (None when it is not found)."""
    try:
        segs = segmenter.segment(frame, name)
    except ZsipError:
        return None
    return region_box(segs[0].mask) if segs and segs[0].mask.any() else None


def _where(segmenter, frame: Frame, name: str) -> tuple[str, np.ndarray, int] | None:
    """(the segment's label, its base-frame points, its pixel count) of ``name`` in ``frame``; None if not found."""
    try:
        segs = segmenter.segment(frame, name)
    except ZsipError:
        return None
    pts = _points(frame, segs[0].mask) if segs and segs[0].mask.any() else None
    return None if pts is None else (segs[0].label, pts, int(segs[0].mask.sum()))


def movement(segmenter, before: Frame, after: Frame, name: str,
             same_size: bool = False) -> tuple[float, str, float | None, str] | None:
    """(distance m, image direction, turn deg or None, label) of ``name`` from ``before`` to ``after``.

    None when it is not found in both images, or found as two different things
    (a phrase the segmenter grounds on one object before and another after);
    with ``same_size``, also when much more or less of it is in view (its
    centre then moves with what covers it, not with it).
    """
    found_a, found_b = _where(segmenter, before, name), _where(segmenter, after, name)
    if found_a is None or found_b is None or found_a[0] != found_b[0]:
        return None
    a, b = found_a[1], found_b[1]
    if same_size and min(found_a[2], found_b[2]) < 0.7 * max(found_a[2], found_b[2]):
        return None
    ca, cb = np.median(a, axis=0), np.median(b, axis=0)
    dist = float(np.linalg.norm((cb - ca)[:2]))
    ha, hb = _heading(a), _heading(b)
    turn = None if ha is None or hb is None else float(min(abs(ha - hb), 180 - abs(ha - hb)))
    return dist, image_direction(before, ca, cb), turn, found_a[0]


def _moved_words(what: str, m: tuple[float, str, float | None] | None) -> str:
    if m is None:
        return f"the {what} is not seen in the new image"
    dist, way, turn, _ = m
    words = f"the {what} moved {dist * 100:.0f} cm {way}" if dist >= MOVED_M else f"the {what} did not move"
    if turn is not None and turn >= TURNED_DEG:
        words += f" and turned about {turn:.0f}°"
    return words


def describe_outcome(kind: str, detail: str, result: MotionResult, segmenter, before: Frame, after: Frame | None,
                     target: str | None, others: list[str] = ()) -> str:
    """One paragraph for memory: what was done, what became of the target and of the other listed objects."""
    if not result.ok:
        cause = result.failure.value if result.failure else "failed"
        return f"{detail}: failed — {FAILURE_WORDS.get(cause, cause)} ({result.reason})"
    if kind == "observe" or after is None:
        return f"{detail}: done; the wrist camera now looks from there, and the next image is taken from that view"
    parts = []
    if kind == "lift":
        parts.append("the object was lifted, its underside shown to the fixed camera (image attached), and it was "
                     "put back down")
    reported = set()  # one line per thing seen, however many phrases name it
    if target:
        m = movement(segmenter, before, after, target)
        back = kind == "lift" and m is not None and m[0] < MOVED_M
        parts.append(f"the {target} is back where it was" if back else _moved_words(target, m))
        reported.add(m[3] if m else None)
    for name in others:
        m = movement(segmenter, before, after, name, same_size=True) if name and name != target else None
        if m is not None and m[0] >= MOVED_M and m[3] not in reported:
            reported.add(m[3])
            parts.append(_moved_words(name, m))
    return f"{detail}: done; " + "; ".join(parts)

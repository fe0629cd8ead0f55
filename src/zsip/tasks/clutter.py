"""Desk clutter: the unrelated objects a task's seeded layout adds, placed where they hide and block nothing
the task needs.

The paper's scenes are real desks with other things on them; a task here gets
``clutter`` as its most distractors (:data:`DEFAULT_CLUTTER`, 5: between 2 and
5 a scene; ``clutter`` N draws between ``max(1, N - 3)`` and N; 0 gives the
bare scene of the task's own objects). A distractor is a desk object of the
library (``zsip.sim.objects.DISTRACTORS``: a pencil, a stapler, a mug, a pad
of sticky notes, two coins, a wooden block of a colour the task does not use);
its kind, colours, place and heading come from the seed, from a random stream
of their own, so a scene's own objects are where they are at any clutter.

Where a distractor may not go (:func:`keep_out`), each as a zone with the
height of what may still stand in it:

* on or within 2 cm of any of the task's objects, or within 3.5 cm of the ArUco marker's paper;
* where the expert's action moves: a push's fingers and the pushed object's
  sweep (nothing), the hand's 24 cm width above them (nothing taller than 2.5
  cm below the hand); a grasp's fingers (nothing) and hand (as above); a
  place's spot and the object set down there; the line of sight of a camera
  move (nothing taller than 2 cm);
* nowhere it would hide, from cam1 at home or from the expert's camera pose, a
  part of any task object (every corner and centre of their collision shapes
  must see the camera past it), nor, in a task with rendered shadows, throw its
  shadow on the goal (Task II's screw must come out into the light).

One distractor in two is first tried 5-12 cm from the object the expert moves
first (then anywhere), so a push or a grasp sometimes has something close by;
the zones still keep it off the action's path. A distractor that finds no
place in 80 tries is left out.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from zsip.sim import objects as lib
from zsip.sim.world import HOME_CAM1_POS, MARKER_BORDER, MARKER_POS, MARKER_SIZE, SUN_DIR, Placed
from zsip.types import Lift, MoveCamera, PickPlace, Pose, Push

#: the paper-like level: 2 to 5 distractors a scene
DEFAULT_CLUTTER = 5
#: where a distractor's centre may be: inside cam1's view from home, clear of the robot's base
REGION_X = (0.22, 0.69)
REGION_Y = (-0.32, 0.30)
#: the footprint must also stay inside this (the view's edges, and clear of where Task.reveal puts occluders)
BOUNDS_X = (0.19, 0.73)
BOUNDS_Y = (-0.36, 0.34)
MARGIN = 0.02  # m, from the task's objects and the marker
GAP = 0.01  # m, between two distractors
#: the hand is about 24 cm across its fingers' closing axis; its lowest part is about 4.5 cm above the TCP
HAND_HALF = (0.12, 0.05)
UNDER_HAND = 0.025
FINGERS_HALF = (0.065, 0.025)
TRIES = 80


@dataclass(frozen=True)
class Zone:
    """A convex region of the table (``polygon``, N x 2, base frame) where nothing taller than
    ``max_height`` may stand (negative: nothing at all); ``why`` says what it keeps free."""

    polygon: np.ndarray
    max_height: float
    why: str


def rect(centre, half, yaw: float = 0.0) -> np.ndarray:
    """The corners (4 x 2, counter-clockwise) of a rectangle of ``half`` sizes turned by ``yaw``."""
    c, s = np.cos(yaw), np.sin(yaw)
    R = np.array([[c, -s], [s, c]])
    pts = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * np.asarray(half, float)
    return pts @ R.T + np.asarray(centre, float)[:2]


def hull(points: np.ndarray) -> np.ndarray:
    """The convex hull (N x 2) of 2-D ``points``."""
    pts = np.asarray(points, np.float64)[:, :2]
    return cv2.convexHull(pts.astype(np.float32)).reshape(-1, 2).astype(np.float64)


def grow(poly: np.ndarray, by: float) -> np.ndarray:
    """``poly`` pushed out by ``by`` (the hull of its corners moved out along 8 directions: a safe superset)."""
    if by <= 0:
        return poly
    a = np.linspace(0, 2 * np.pi, 8, endpoint=False)
    ring = by / np.cos(np.pi / 8) * np.stack([np.cos(a), np.sin(a)], 1)
    return hull((poly[:, None, :] + ring[None, :, :]).reshape(-1, 2))


def overlap(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether two convex polygons overlap (separating axis test, every edge normal of both at once)."""
    if a[:, 0].max() < b[:, 0].min() or b[:, 0].max() < a[:, 0].min() or a[:, 1].max() < b[:, 1].min() \
            or b[:, 1].max() < a[:, 1].min():
        return False
    edges = np.concatenate([np.roll(a, -1, 0) - a, np.roll(b, -1, 0) - b])
    normals = np.stack([-edges[:, 1], edges[:, 0]], 1)
    pa, pb = a @ normals.T, b @ normals.T  # (vertices, axes)
    return not bool(np.any((pa.max(0) < pb.min(0)) | (pb.max(0) < pa.min(0))))


def yaw_quat(yaw: float) -> tuple[float, float, float, float]:
    """The quaternion (w, x, y, z) of heading ``yaw`` (closed form: this runs for every candidate spot)."""
    return (float(np.cos(yaw / 2)), 0.0, 0.0, float(np.sin(yaw / 2)))


def _matrix(q) -> np.ndarray:
    w, x, y, z = np.asarray(q, float) / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def world_corners(spec: lib.ObjectSpec, pos, quat) -> np.ndarray:
    """The object's collision-box corners (N x 3) in the base frame."""
    return lib.footprint_corners(spec) @ _matrix(quat).T + np.asarray(pos, float)


def footprint(spec: lib.ObjectSpec, pos, quat) -> np.ndarray:
    """The table area the object covers (its corners' convex hull, N x 2)."""
    return hull(world_corners(spec, pos, quat))


class PlannedScene:
    """The objects of a layout where they will be built: what a task's ``annotate`` reads before the world
    exists (``object_pose``, ``objects``), so the expert's action is known when the clutter is placed."""

    def __init__(self, placed: list[Placed]):
        self.placed = {p.spec.name: p for p in placed}
        self.objects = {n: p.spec for n, p in self.placed.items()}

    def object_pose(self, name: str) -> Pose:
        p = self.placed[name]
        q = np.asarray(p.orientation, float)
        return Pose(tuple(float(v) for v in p.pos), tuple(float(v) for v in q / np.linalg.norm(q)))


def keep_out(placed: list[Placed], steps, margin: float = MARGIN) -> list[Zone]:
    """The zones no distractor may cover (see the module docstring): the task's objects, the marker and the
    expert's ``steps`` (its annotation, read off the planned scene)."""
    zones = [Zone(grow(footprint(p.spec, p.pos, p.orientation), margin), -1.0, f"the {p.spec.name}")
             for p in placed]
    # the marker keeps 3.5 cm of bare table round its paper: a contact shadow on its edge hides it from the detector
    zones.append(Zone(rect(MARKER_POS, (MARKER_SIZE / 2 + MARKER_BORDER + 0.035,) * 2), -1.0, "the marker"))
    by_name = {p.spec.name: p for p in placed}
    for step in steps:
        if isinstance(step, Push):
            s, e = np.asarray(step.start, float), np.asarray(step.end, float)
            d = (e - s)[:2]
            length = float(np.linalg.norm(d))
            d /= max(length, 1e-9)
            yaw = float(np.arctan2(d[1], d[0]))
            mid = (s[:2] + e[:2]) / 2
            sweep = [rect(s, (0.02, 0.02))]
            if step.object in by_name:
                p = by_name[step.object]
                fp = footprint(p.spec, p.pos, p.orientation)
                sweep += [fp, fp + d * (length + 0.02)]
            zones.append(Zone(grow(hull(np.concatenate(sweep)), 0.03), -1.0, f"the push of the {step.object}"))
            zones.append(Zone(rect(mid, (length / 2 + 0.05, HAND_HALF[0]), yaw), s[2] + UNDER_HAND,
                              f"the hand pushing the {step.object}"))
        elif isinstance(step, (PickPlace, Lift)):
            spots = []
            if step.grasp is not None:
                spots.append((np.asarray(step.grasp, float), step.yaw))
            elif step.object in by_name:  # grasped wherever it is then: around where it is and a push away
                p = by_name[step.object]
                fp = footprint(p.spec, p.pos, p.orientation)
                zones.append(Zone(grow(fp, 0.15), UNDER_HAND, f"the grasp of the {step.object}"))
            if isinstance(step, PickPlace):
                place = np.asarray(step.place, float)
                spots.append((place + [0, 0, 0.02], step.yaw))
                if step.object in by_name:
                    p = by_name[step.object]
                    fp = footprint(p.spec, p.pos, p.orientation)
                    moved = fp - np.asarray(p.pos[:2]) + place[:2]
                    zones.append(Zone(grow(moved, 0.03), -1.0, f"where the {step.object} is put down"))
            for point, yaw in spots:
                yaw = 0.0 if yaw is None else float(yaw)
                zones.append(Zone(rect(point, FINGERS_HALF, yaw), -1.0, f"the fingers at the {step.object}"))
                zones.append(Zone(rect(point, HAND_HALF, yaw), point[2] + UNDER_HAND, f"the hand at the {step.object}"))
        elif isinstance(step, MoveCamera):
            cam = np.asarray(step.pose.pos, float)
            look = np.asarray(step.look_at if step.look_at is not None else cam - [0, 0, cam[2]], float)
            d = (look - cam)[:2]
            length = float(np.linalg.norm(d))
            yaw = float(np.arctan2(d[1], d[0])) if length > 1e-6 else 0.0
            zones.append(Zone(rect((cam[:2] + look[:2]) / 2, (length / 2 + 0.04, 0.07), yaw), 0.02,
                              "the moved camera's view"))
    return zones


def _sample_points(placed: list[Placed]) -> np.ndarray:
    """Points of the task's objects a camera must keep seeing: every collision-box corner and each centre."""
    pts = []
    for p in placed:
        c = world_corners(p.spec, p.pos, p.orientation)
        pts += [c, c.mean(0, keepdims=True), c.mean(0, keepdims=True) + [0, 0, (c[:, 2].max() - c[:, 2].mean())]]
    return np.concatenate(pts)


def _blocks(points: np.ndarray, towards: np.ndarray, box_centre, box_half, yaw: float, is_direction: bool) -> bool:
    """Whether a box (``box_half``, turned by ``yaw`` about z) cuts any segment from ``points`` to ``towards``
    (a point, or a direction when ``is_direction``: the sun): slab test in the box's frame."""
    c, s = np.cos(yaw), np.sin(yaw)
    R = np.array([[c, s, 0], [-s, c, 0], [0, 0, 1.0]])  # base -> box
    o = (points - np.asarray(box_centre, float)) @ R.T
    if is_direction:
        d = np.broadcast_to(np.asarray(towards, float) @ R.T * 3.0, o.shape)  # 3 m along the direction
    else:
        d = (np.asarray(towards, float) - np.asarray(box_centre, float)) @ R.T - o
    h = np.asarray(box_half, float)
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (-h - o) / d
        t2 = (h - o) / d
    tmin = np.where(np.abs(d) < 1e-12, np.where(np.abs(o) <= h, -np.inf, np.inf), np.minimum(t1, t2))
    tmax = np.where(np.abs(d) < 1e-12, np.where(np.abs(o) <= h, np.inf, -np.inf), np.maximum(t1, t2))
    enter = np.maximum(tmin.max(1), 1e-6)
    leave = np.minimum(tmax.min(1), 1.0)
    return bool(np.any(enter <= leave))


def place_distractors(placed: list[Placed], steps, rng: np.random.Generator, clutter: int, *,
                      exclude_kinds=(), exclude_colours=(), shadows: bool = False,
                      views=()) -> list[Placed]:
    """Up to ``clutter`` distractors for the scene of ``placed`` whose expert runs ``steps``.

    ``exclude_kinds`` are distractor kinds the task has no room for (a mug
    beside Task VIII's cup); ``exclude_colours`` are colour words a block may
    not take; ``shadows``: the scene renders shadows, so none may fall on the
    task's objects; ``views`` are further camera positions that must see the
    task's objects (the expert's camera move).
    """
    if clutter <= 0:
        return []
    n = int(rng.integers(max(1, clutter - 3), clutter + 1))
    kinds = [k for k in lib.DISTRACTORS if k not in exclude_kinds]
    order = [kinds[int(i)] for i in rng.permutation(len(kinds))]
    while len(order) < n:
        order += [kinds[int(i)] for i in rng.permutation(len(kinds))]
    zones = keep_out(placed, steps)
    points = _sample_points(placed)
    viewpoints = [np.asarray(HOME_CAM1_POS, float), *[np.asarray(v, float) for v in views]]
    first = next((getattr(s, "object", None) for s in steps if getattr(s, "object", None)), None)
    target = next((p for p in placed if p.spec.name == first), None)
    taken: list[np.ndarray] = []
    names = {p.spec.name for p in placed}
    out: list[Placed] = []
    for k, kind in enumerate(order[:n]):
        specs = lib.distractor(kind, rng, exclude_colours)
        specs = [_unique(s, names) for s in specs]
        near = target is not None and rng.random() < 0.5
        anchor = None
        for spec in specs:
            pose = _find_spot(spec, rng, zones, taken, points, viewpoints, shadows, target if near else None, anchor)
            if pose is None:
                break
            pos, yaw = pose
            fp = footprint(spec, pos, yaw_quat(yaw))
            taken.append(fp)
            names.add(spec.name)
            out.append(Placed(spec, pos, yaw))
            anchor = np.asarray(pos[:2])  # a second coin goes near the first
    return out


def _unique(spec: lib.ObjectSpec, names: set[str]) -> lib.ObjectSpec:
    if spec.name not in names:
        return spec
    k = 2
    while f"{spec.name}_{k}" in names:
        k += 1
    from dataclasses import replace

    return replace(spec, name=f"{spec.name}_{k}")


def _find_spot(spec, rng, zones, taken, points, viewpoints, shadows, near: Placed | None, anchor):
    """A free pose (pos, yaw) for ``spec``, or None after :data:`TRIES` draws."""
    boxes = np.array([[*z.polygon.min(0), *z.polygon.max(0)] for z in zones]).reshape(-1, 4)
    heights = np.array([z.max_height for z in zones])
    corners = lib.footprint_corners(spec)
    lo, hi = corners.min(0), corners.max(0)
    half = (hi - lo) / 2
    centre_local = (hi + lo) / 2
    height = float(spec.height)
    for attempt in range(TRIES):
        yaw = float(rng.uniform(-np.pi, np.pi))
        if anchor is not None and attempt < TRIES // 2:
            a = rng.uniform(0, 2 * np.pi)
            xy = anchor + rng.uniform(0.03, 0.06) * np.array([np.cos(a), np.sin(a)])
        elif near is not None and attempt < TRIES // 2:
            a = rng.uniform(0, 2 * np.pi)
            xy = np.asarray(near.pos[:2]) + rng.uniform(0.05, 0.12) * np.array([np.cos(a), np.sin(a)])
        else:
            xy = np.array([rng.uniform(*REGION_X), rng.uniform(*REGION_Y)])
        pos = (float(xy[0]), float(xy[1]), 0.0)
        fp = footprint(spec, pos, yaw_quat(yaw))
        if fp[:, 0].min() < BOUNDS_X[0] or fp[:, 0].max() > BOUNDS_X[1] or fp[:, 1].min() < BOUNDS_Y[0] \
                or fp[:, 1].max() > BOUNDS_Y[1]:
            continue
        lo2, hi2 = fp.min(0), fp.max(0)
        close = np.flatnonzero((boxes[:, 0] <= hi2[0]) & (boxes[:, 2] >= lo2[0]) & (boxes[:, 1] <= hi2[1])
                               & (boxes[:, 3] >= lo2[1]) & (heights < height))
        if any(overlap(zones[i].polygon, fp) for i in close):
            continue
        if any(overlap(grow(t, GAP), fp) for t in taken):
            continue
        c, s = np.cos(yaw), np.sin(yaw)
        box_c = (xy[0] + c * centre_local[0] - s * centre_local[1], xy[1] + s * centre_local[0] + c * centre_local[1],
                 (lo[2] + hi[2]) / 2)
        box_h = half + 0.004
        if any(_blocks(points, v, box_c, box_h, yaw, False) for v in viewpoints):
            continue
        if shadows and _blocks(points, -np.asarray(SUN_DIR, float), box_c, box_h, yaw, True):
            continue
        return pos, yaw
    return None

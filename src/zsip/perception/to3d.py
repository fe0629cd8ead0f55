"""From a choice made on the image to a point or pose in the base frame, through depth and the camera pose.

Shared by every method (ZS-IP, MOKA-style, PIVOT-style), so that they differ
in what they ask, never in how a pixel becomes a robot target:

* :func:`push_to_3d` — a push runs on the horizontal plane 1.2 cm below the
  target's top (read from depth), kept between 1.5 and 3.5 cm above the
  table (the fingertips end 9 mm below the TCP: low enough to catch the
  object, high enough to clear what it lies on); a target taller than the
  hand's underside (a mug) is pushed at 1.5 cm: the palm, 2 cm ahead of the
  fingers, meets it first, and meets it lower so (at 3.5 cm the palm's edge
  hit a mug 7 cm up and tipped it under the hand). :func:`plan_push` /
  :func:`push_plans` check that the closed fingers can come straight down at
  the line's start P (nothing there, a neighbour or the target, higher than
  the fingertips; nothing under the hand higher than it), slide P along the
  line towards the target where something is in the way, and leave out a
  line with no room at all (:class:`UnpushableError` when no line has any).
* :func:`plan_grasp` / :func:`grasp_to_3d` — a top-down grasp that the open
  fingers can really close on, measured only from what an RGB-D camera gives
  (the target's mask and the depth image as base-frame points; never the
  simulator's state or its segmentation of other objects):

  - a boundary keypoint is first moved 1.5 cm into the object (a grasp on the
    very edge closes one finger on air);
  - the closing axis is chosen among 12 (every 15 degrees, the one across the
    narrower side of the mask's minimum-area rectangle first); for each, the
    object's extent across the fingers (within the fingers' 2.1 cm width) must
    fit the 8 cm opening with 6 mm to spare on each side, the TCP is centred
    on that chord, the object's sides where the fingers meet them must face
    the fingers (within 25 degrees: a round tin's off-centre chord slips), and
    the open fingers' footprints (2.7 cm deep, 2.1 cm wide, 3 mm margin) must
    come down on nothing higher than the fingertips — neither a neighbour nor
    the target itself (that is "too wide"). The table, and anything lower than
    3 mm on it (a sheet, the marker), may be touched;
  - the TCP goes 1.2 cm below the object's top there (the 1.7 cm finger pads
    then grip its side just under the top edge), and no lower than 9.5 mm
    above the table (the fingertips 0.5 mm above it: a 1 cm brick or a 2.5 cm
    eraser is gripped from its foot); where the pads would meet its sides at
    a point only (a rim, a step's corner), the TCP is tried lower (the
    object's median and low heights there), and each pad must meet a side
    along 8 mm of its width and 5 mm up from the fingertips; between the open fingers and those sides nothing
    (a sloping part of the target, a thin neighbour) may stand above the
    fingertips, or the closing fingers would catch on it;
  - a grasp holds the object within 3 cm of its middle (the mean of its points
    seen from above) where it can: a keypoint at the end of a long object is
    moved in towards its middle (a stapler held by its end turns out of the
    fingers); where no grasp near the middle fits (the eraser between two
    blocks), the nearest grasp found is kept;
  - the object's middle must lie between the fingers: a grip on one wall of a
    mug or an open box (its middle far along the closing axis) tips out;
  - when no axis works at the keypoint, the nearest point of the object where
    one does is taken (5 mm steps); when there is none, the plan says why
    (:attr:`GraspPlan.reason`) and :func:`keypoint_grasps` leaves the keypoint
    out — an object with no graspable point is not offered at all
    (:class:`UngraspableError`).

* :func:`surface_point` — a place or camera point: the surface seen at a
  pixel (the table, or a low box's floor; a reading off a tall object is not
  a place to put things, so it falls back to the table).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import cv2
import numpy as np

from zsip.errors import ZsipError
from zsip.perception.geometry import deproject, mask_depth, metres_to_pixels, point_on_object, point_on_plane
from zsip.perception.pushlines import mask_frame
from zsip.types import Frame, Push

PLACE_MAX_HEIGHT_M = 0.15  # a surface seen higher than this is an object's top, not a place

# the Panda hand (Menagerie's geometry, TCP between the fingertip pads)
MAX_OPENING_M = 0.08  # between the open fingers' inner faces
FINGER_DEPTH_M = 0.027  # each finger's thickness across the closing axis
FINGER_HALF_WIDTH_M = 0.0105  # each finger's half-width along the other horizontal axis
FINGERTIP_BELOW_TCP_M = 0.009
PALM_BELOW_TCP_M = -0.037  # the hand's underside is 3.7 cm above the TCP
PALM_HALF_M = (0.032, 0.104)  # its half-extent (along, across)
# grasp rules (module docstring)
GRASP_BELOW_TOP_M = 0.012
MIN_GRASP_TCP_M = 0.0095  # the robot's own floor for grasps: SafetyLimits.min_grasp_tcp_height
WIDTH_MARGIN_M = 0.006
FOOTPRINT_MARGIN_M = 0.003
TABLE_LEVEL_M = 0.003  # surfaces this low are the table (a sheet, the marker): fingertips may touch them
ANTIPODAL_MAX_DEG = 25.0
MIN_CONTACT_M = 0.008  # each pad must meet the object's side along this much of its 2.1 cm width
MIN_GRIP_M = 0.005  # and this far up from the fingertips (a 4.6 mm stack of coins is too flat to hold)
CONTACT_DEPTH_M = 0.002  # a side "meets" the pad within this of the outermost point
CONTACT_BIN_M = 0.002
YAW_STEPS = 12
SEARCH_STEP_M = 0.005
SEARCH_MAX = 80  # candidate points tried beyond the keypoint
#: a grasp holds the object no further than this from its middle (seen from above) where it can: held far off
#: its middle, a heavy object (a stapler by its end) turns about the closing axis, out of the fingers
MAX_LEVER_M = 0.03
#: and its middle lies between the fingers (within this of the part they close on): a grip on the wall of a mug
#: or an open box, its middle far along the closing axis, tips out of them
RIM_MARGIN_M = 0.01
NEAR_CAMERA_M = 0.15  # depth nearer than this is the robot's own fingers in view, not the scene


class UngraspableError(ZsipError):
    """No point of the object can be grasped top-down (too wide everywhere, or boxed in by neighbours)."""


def object_top(frame: Frame, mask: np.ndarray) -> float:
    """Height (m) of the object's top surface above the table, from the depth of its pixels."""
    ys, xs = np.nonzero(mask)
    step = max(1, len(xs) // 400)
    pts = [deproject((x, y), frame.depth[y, x], frame.camera) for x, y in zip(xs[::step], ys[::step])]
    return float(np.percentile([p[2] for p in pts], 90))


def push_height(top: float) -> float:
    """TCP height of a push of an object whose top is ``top`` (module docstring)."""
    z = float(np.clip(top - 0.012, 0.015, 0.035))
    if top > z - PALM_BELOW_TCP_M:  # taller than the hand's underside: the palm, 2 cm ahead of the fingers, meets
        return 0.015  # it first; as low as the fingers go, so that it meets it as low as it can (less tipping)
    return z


def push_to_3d(start_px, end_px, frame: Frame, mask: np.ndarray, obj: str | None = None) -> Push:
    """The straight push from pixel ``start_px`` to ``end_px`` at the target's push height."""
    z = push_height(object_top(frame, mask))
    start = point_on_plane(start_px, frame.camera, z)
    end = point_on_plane(end_px, frame.camera, z)
    return Push(tuple(float(v) for v in start), tuple(float(v) for v in end), obj)


class UnpushableError(ZsipError):
    """No push line of the object has a place where the pusher can come down before it."""


@dataclass(frozen=True)
class PushPlan:
    """A push line's 3-D push, and whether the closed fingers can come down at its start (P)."""

    ok: bool
    push: Push
    start_px: tuple[float, float]
    moved_m: float = 0.0
    reason: str = ""


#: the closed fingers side by side, the pusher: half-extents along the push and across it
PUSHER_HALF_M = (FINGER_HALF_WIDTH_M, FINGER_DEPTH_M)
MIN_PUSH_CLEARANCE_M = 0.015  # P no nearer the target than this (the pusher's half-depth and a margin)
MAX_PUSH_BACK_M = 0.03  # nor further back along the line than this beyond where it was drawn


def _pusher_blocked(cloud: _Cloud, start, d, z: float) -> str:
    """Why the closed fingers cannot come straight down to ``start`` (TCP at height ``z``, pushing along ``d``), or ""."""
    yaw = float(np.arctan2(d[1], d[0]))  # the push direction, the pusher's "along"
    tip = z - FINGERTIP_BELOW_TCP_M
    limit = max(tip - 0.002, TABLE_LEVEL_M)
    for pts, what in ((cloud.target, "the target"), (cloud.other, "a neighbour")):
        if not len(pts):
            continue
        q = _rot(pts, start, yaw)
        fingers = (np.abs(q[:, 0]) <= PUSHER_HALF_M[0] + FOOTPRINT_MARGIN_M) & (
            np.abs(q[:, 1]) <= PUSHER_HALF_M[1] + FOOTPRINT_MARGIN_M)
        hand = (np.abs(q[:, 0]) <= PALM_HALF_M[0]) & (np.abs(q[:, 1]) <= PALM_HALF_M[1])
        high = pts[:, 2]
        if (fingers & (high > limit)).any():
            return f"the fingers would come down on {what} ({100 * float(high[fingers & (high > limit)].max()):.1f} cm high)"
        if (hand & (high > z - PALM_BELOW_TCP_M - 0.003)).any():
            return f"the hand would come down on {what} ({100 * float(high[hand].max()):.1f} cm high)"
    return ""


def plan_push(line, frame: Frame, mask: np.ndarray, obj: str | None = None) -> PushPlan:
    """The push of a push line, with its start moved along the line to where the pusher can come down.

    The closed fingers (and the hand above them) come straight down at P:
    nothing there may stand higher than the fingertips (from depth, the
    target included; nothing under the hand higher than the hand). Where
    something does, P slides along the line to the nearest free place, towards
    the target (no nearer than :data:`MIN_PUSH_CLEARANCE_M`) or back (at most
    :data:`MAX_PUSH_BACK_M`); where no place is free, the plan is not ``ok``
    and says why.
    """
    push = push_to_3d(line.start, line.end, frame, mask, obj)
    start, end = np.asarray(push.start, float), np.asarray(push.end, float)
    d = (end - start)[:2]
    d /= max(np.linalg.norm(d), 1e-9)
    z = float(start[2])
    cloud = _Cloud(frame, mask, start)
    why = _pusher_blocked(cloud, start, d, z)
    if not why:
        return PushPlan(True, push, tuple(line.start))
    contact = point_on_plane(line.contact, frame.camera, z) if getattr(line, "contact", None) is not None else start
    room = float((np.asarray(contact)[:2] - start[:2]) @ d)  # from P forward to where the line meets the target
    ahead = list(np.arange(0.0025, max(room - MIN_PUSH_CLEARANCE_M, 0.0) + 1e-9, 0.0025))
    back = list(-np.arange(0.0025, MAX_PUSH_BACK_M + 1e-9, 0.0025))
    for shift in sorted(ahead + back, key=abs):  # the nearest free place on the line, either way
        p = start.copy()
        p[:2] += d * shift
        if not _pusher_blocked(cloud, p, d, z):
            px = frame.camera.project(p[None])[0]
            moved = replace(push, start=tuple(float(v) for v in p))
            return PushPlan(True, moved, (float(px[0]), float(px[1])), float(abs(shift)))
    return PushPlan(False, push, tuple(line.start), 0.0, why)


def push_plans(lines, frame: Frame, mask: np.ndarray, obj: str | None = None):
    """The push lines the pusher can start, each with its :class:`Push`, renumbered 1..n; P moved where needed.

    Raises :class:`UnpushableError`, saying why, when none can.
    """
    out = []
    reasons = []
    for ln in lines:
        plan = plan_push(ln, frame, mask, obj)
        if not plan.ok:
            reasons.append(plan.reason)
            continue
        out.append((replace(ln, index=len(out) + 1, start=plan.start_px), plan.push))
    if not out:
        raise UnpushableError(f"no push line has room to start: {reasons[0] if reasons else 'no line'}")
    return out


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


# ------------------------------------------------------------------ grasp planning
@dataclass(frozen=True)
class GraspPlan:
    """A top-down grasp: TCP ``point`` (base frame), closing-axis ``yaw``, and what it rests on.

    ``ok`` False: nothing on the object can be grasped near the keypoint;
    ``point``/``yaw`` are then the unchecked grasp at the keypoint and
    ``reason`` says why. ``pixel`` is where the TCP is seen in the image (the
    keypoint drawn there); ``moved_m`` how far the grasp moved from the
    keypoint; ``width_m`` the object's extent across the fingers.
    """

    ok: bool
    point: tuple[float, float, float]
    yaw: float
    pixel: tuple[float, float]
    width_m: float = 0.0
    moved_m: float = 0.0
    reason: str = ""


class _Cloud:
    """The depth image as base-frame points near a keypoint: the target's and everything else's (the table's too)."""

    def __init__(self, frame: Frame, mask: np.ndarray, centre_xy, radius: float = 0.14, stride: int = 2):
        from zsip.perception.obstacles import base_points

        pts = base_points(frame)[::stride, ::stride]
        m = np.asarray(mask, bool)[::stride, ::stride]
        depth = np.asarray(frame.depth, float)[::stride, ::stride]
        ok = np.isfinite(pts).all(axis=-1) & (depth > NEAR_CAMERA_M)
        near = ok & (np.hypot(pts[..., 0] - centre_xy[0], pts[..., 1] - centre_xy[1]) < radius)
        h, w = m.shape
        ys, xs = np.mgrid[0:h, 0:w]
        border = (xs < 2) | (ys < 2) | (xs >= w - 2) | (ys >= h - 2)  # an object cut by the image's edge
        self.target = pts[near & m]
        self.target_at_border = border[near & m]
        whole = pts[ok & m]  # all of the target in view: its middle, seen from above (where its weight is)
        self.middle = whole[:, :2].mean(axis=0) if len(whole) else np.asarray(centre_xy[:2], float)
        self.other = pts[near & ~m]
        self.other = self.other[self.other[:, 2] > TABLE_LEVEL_M]  # the table may be touched: only what stands on it


def _mask_normals(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Outward normal field (gx, gy) of the mask's edge, from the gradient of a blurred copy."""
    blur = cv2.GaussianBlur(mask.astype(np.float32), (0, 0), 2.5)
    return -cv2.Sobel(blur, cv2.CV_32F, 1, 0, ksize=3), -cv2.Sobel(blur, cv2.CV_32F, 0, 1, ksize=3)


def _edge_normal_ok(mask, normals, px, direction_px, max_deg: float) -> bool:
    """Whether, walking from ``px`` along ``direction_px`` to where the mask ends, the edge there faces that way."""
    h, w = mask.shape
    d = direction_px / max(np.linalg.norm(direction_px), 1e-9)
    p = np.asarray(px, float)
    last = None
    for _ in range(400):
        x, y = round(p[0]), round(p[1])
        if not (0 <= x < w and 0 <= y < h):
            break
        if mask[y, x]:
            last = (x, y)
        elif last is not None:
            break
        p = p + d
    if last is None:
        return False
    gx, gy = normals[0][last[1], last[0]], normals[1][last[1], last[0]]
    n = np.array([gx, gy], float)
    if np.linalg.norm(n) < 1e-6:
        return True  # a flat plateau at the edge: no evidence against
    cos = float(n @ d / np.linalg.norm(n))
    return cos >= np.cos(np.radians(max_deg))


def _rot(points: np.ndarray, origin, yaw: float) -> np.ndarray:
    """Points' (across, along) coordinates in a grasp frame at ``origin`` whose closing axis is at ``yaw``."""
    c, s = np.cos(yaw), np.sin(yaw)
    d = points[:, :2] - np.asarray(origin[:2])
    return np.column_stack([d @ np.array([c, s]), d @ np.array([-s, c])])


def _contact_m(t: np.ndarray, side: float, extreme: float) -> float:
    """Length (along the fingers' width) over which the object reaches within 2 mm of ``extreme`` on one side."""
    near = (side * t[:, 0]) >= side * extreme - CONTACT_DEPTH_M
    if not near.any():
        return 0.0
    bins = np.unique(np.floor(t[near, 1] / CONTACT_BIN_M))
    return float(len(bins) * CONTACT_BIN_M)


def _try(cloud: _Cloud, mask, normals, frame: Frame, c_xy, yaw: float):
    """The grasp at ``c_xy`` with axis ``yaw`` re-centred on the object's chord, or (None, why).

    The TCP height is tried from the object's top in the fingers' band (its
    90th percentile), then lower (median, 10th percentile: the low part of a
    stepped object), until the pads, 1.7 cm tall about the TCP, meet a wall on
    each side along at least :data:`MIN_CONTACT_M` of their width (a round
    rim or a step's corner, touched at a point, lets the object turn out).
    """
    t = _rot(cloud.target, c_xy, yaw)
    band = np.abs(t[:, 1]) <= FINGER_HALF_WIDTH_M
    if band.sum() < 3:
        return None, "the point is off the object"
    heights = cloud.target[band, 2]
    axis = np.array([np.cos(yaw), np.sin(yaw)])
    why = (f"too flat to grip: {1000 * float(heights.max()):.1f} mm high, the pads need "
           f"{1000 * (MIN_GRASP_TCP_M - FINGERTIP_BELOW_TCP_M + MIN_GRIP_M):.1f} mm")
    for pct in (90, 50, 10):
        top = float(np.percentile(heights, pct))
        z = max(top - GRASP_BELOW_TOP_M, MIN_GRASP_TCP_M)
        tip = z - FINGERTIP_BELOW_TCP_M
        wall = band & (cloud.target[:, 2] >= tip + MIN_GRIP_M)  # what the pads can grip (solid below its top)
        if wall.sum() < 3:
            continue
        if cloud.target_at_border[wall].any():
            return None, "it runs out of the image there (how wide it is cannot be seen)"
        lo, hi = float(t[wall, 0].min()), float(t[wall, 0].max())
        width = hi - lo
        if width > MAX_OPENING_M - 2 * WIDTH_MARGIN_M:
            return None, (f"too wide: {100 * width:.1f} cm across the fingers (the gripper opens "
                          f"{100 * MAX_OPENING_M:.0f} cm and needs {100 * WIDTH_MARGIN_M:.1f} cm of room on each "
                          f"side: at most {100 * (MAX_OPENING_M - 2 * WIDTH_MARGIN_M):.1f} cm)")
        extent = float(np.ptp(t[wall, 1]))
        need = min(MIN_CONTACT_M, 0.6 * extent)
        if min(_contact_m(t[wall], -1.0, lo), _contact_m(t[wall], 1.0, hi)) < need:
            why = "the fingers would touch it at a point only (an edge or a rim: it would turn out of them)"
            continue
        # the closing fingers sweep from the open width in to the walls: nothing there may stand above the tips
        # (a sloping or stepped part of the target, a thin neighbour beside it)
        mid = (lo + hi) / 2
        inner = MAX_OPENING_M / 2 - FOOTPRINT_MARGIN_M
        in_way = ""
        for pts, q, what in ((cloud.target, t, "a lower part of the target"), (cloud.other, None, "a neighbour")):
            if not len(pts):
                continue
            q = _rot(pts, c_xy, yaw) if q is None else q
            off = np.abs(q[:, 0] - mid)
            sweep = ((np.abs(q[:, 1]) <= FINGER_HALF_WIDTH_M + FOOTPRINT_MARGIN_M) & (off > width / 2 + 0.001)
                     & (off < inner) & (pts[:, 2] > max(tip, TABLE_LEVEL_M) + 0.001))
            if sweep.any():
                in_way = f"{what} is in the way of the closing fingers ({1000 * float(pts[sweep, 2].max()):.0f} mm high)"
                break
        if in_way:
            why = in_way
            continue
        break
    else:
        return None, why
    centre = np.asarray(c_xy[:2], float) + axis * (lo + hi) / 2
    across = float((cloud.middle - centre) @ axis)
    if abs(across) > width / 2 + RIM_MARGIN_M:
        return None, (f"the fingers would close on a wall of it {100 * abs(across):.1f} cm from its middle (a rim: it "
                      "would tip out of them)")
    limit = max(tip - 0.002, TABLE_LEVEL_M)
    inner, outer = MAX_OPENING_M / 2 - FOOTPRINT_MARGIN_M, MAX_OPENING_M / 2 + FINGER_DEPTH_M + FOOTPRINT_MARGIN_M
    half = FINGER_HALF_WIDTH_M + FOOTPRINT_MARGIN_M
    for pts, what in ((cloud.target, "the target itself"), (cloud.other, "a neighbour")):
        if not len(pts):
            continue
        q = _rot(pts, centre, yaw)
        finger = (np.abs(q[:, 0]) >= inner) & (np.abs(q[:, 0]) <= outer) & (np.abs(q[:, 1]) <= half)
        palm = (np.abs(q[:, 0]) <= PALM_HALF_M[1]) & (np.abs(q[:, 1]) <= PALM_HALF_M[0])
        if (finger & (pts[:, 2] > limit)).any():
            hit = float(pts[finger & (pts[:, 2] > limit), 2].max())
            return None, (f"a finger would land on {what} ({100 * hit:.1f} cm high, the fingertips come down to "
                          f"{100 * tip:.1f} cm)")
        if (palm & (pts[:, 2] > z - PALM_BELOW_TCP_M - 0.003)).any():
            return None, f"the hand would hit {what}"
    # the sides the fingers meet must face them (antipodal), seen in the image
    px = frame.camera.project(np.array([[*centre, top], [*(centre + 0.01 * axis), top]]))
    if np.isfinite(px).all():
        u = px[1] - px[0]
        if not (_edge_normal_ok(mask, normals, px[0], u, ANTIPODAL_MAX_DEG)
                and _edge_normal_ok(mask, normals, px[0], -u, ANTIPODAL_MAX_DEG)):
            return None, "the object's sides there do not face the fingers (it would slip)"
    return (float(centre[0]), float(centre[1]), float(z), width, px[0] if np.isfinite(px).all() else None), ""


def plan_grasp(xy, kind: str, frame: Frame, mask: np.ndarray, inward_m: float = 0.015) -> GraspPlan:
    """The grasp for a keypoint at pixel ``xy`` (``kind`` "boundary" is moved ``inward_m`` in): see the module docstring."""
    mask = np.asarray(mask, bool)
    p = np.asarray(xy, float)
    if kind == "boundary":
        c = mask_frame(mask).centroid
        d = mask_depth(p, frame.depth, mask)
        step = metres_to_pixels(inward_m, d, frame.camera)
        gap = np.linalg.norm(c - p)
        p = p + (c - p) * min(1.0, step / max(gap, 1e-6))
    top = object_top(frame, mask)
    surface = point_on_object(p, frame.depth, mask, frame.camera)
    preferred = grasp_yaw(frame, mask, top)
    fallback = GraspPlan(False, (float(surface[0]), float(surface[1]), float(max(top - GRASP_BELOW_TOP_M,
                                                                                  MIN_GRASP_TCP_M))),
                         preferred, (float(p[0]), float(p[1])))
    cloud = _Cloud(frame, mask, surface)
    if len(cloud.target) < 3:
        return replace(fallback, reason="the object has no depth")
    normals = _mask_normals(mask)
    yaws = [preferred + k * np.pi / YAW_STEPS for k in range(YAW_STEPS)]
    yaws.sort(key=lambda y: abs((y - preferred + np.pi / 2) % np.pi - np.pi / 2))
    # candidate points: the keypoint, then the object's points nearest it, about 5 mm apart
    cands = [surface[:2]]
    grid = np.round(cloud.target[:, :2] / SEARCH_STEP_M)
    _, first = np.unique(grid, axis=0, return_index=True)
    pool = cloud.target[first, :2]
    order = np.argsort(np.linalg.norm(pool - surface[:2], axis=1))
    cands += [pool[i] for i in order[:SEARCH_MAX]]
    first_reason = None
    off_middle: GraspPlan | None = None  # the nearest grasp found that holds the object far from its middle
    for k, c in enumerate(cands):
        if off_middle is not None and np.linalg.norm(c - cloud.middle) > MAX_LEVER_M + SEARCH_STEP_M:
            continue  # only a grasp nearer the middle can do better than the one in hand
        for yaw in yaws:
            got, reason = _try(cloud, mask, normals, frame, c, yaw)
            if got is None:
                if k == 0 and first_reason is None:
                    first_reason = reason
                continue
            x, y, z, width, pix = got
            pix = (float(pix[0]), float(pix[1])) if pix is not None else (float(p[0]), float(p[1]))
            moved = float(np.hypot(x - surface[0], y - surface[1]))
            plan = GraspPlan(True, (x, y, z), float((yaw + np.pi / 2) % np.pi - np.pi / 2), pix, width, moved)
            if np.hypot(x - cloud.middle[0], y - cloud.middle[1]) <= MAX_LEVER_M:
                return plan
            off_middle = off_middle or plan
            break
    if off_middle is not None:  # nothing nearer the middle can be grasped (the eraser between two blocks)
        return off_middle
    return replace(fallback, reason=f"{first_reason or 'nothing fits'}, here and at every point of the object "
                                    "near it")


def grasp_to_3d(xy, kind: str, frame: Frame, mask: np.ndarray, inward_m: float = 0.015):
    """Grasp TCP point and yaw for a keypoint (:func:`plan_grasp`; its unchecked grasp where nothing fits)."""
    plan = plan_grasp(xy, kind, frame, mask, inward_m)
    return plan.point, plan.yaw


def keypoint_grasps(keypoints, frame: Frame, mask: np.ndarray, inward_m: float = 0.015, min_apart_m: float = 0.012):
    """The keypoints that can be grasped, each moved to where its grasp is, with its :class:`GraspPlan`.

    A keypoint whose grasp moved onto another's (within ``min_apart_m``) is
    left out, and the rest renumbered 1..n. Raises :class:`UngraspableError`,
    saying why, when none can be grasped.
    """
    from zsip.perception.keypoints import Keypoint

    out: list[tuple[Keypoint, GraspPlan]] = []
    reasons = []
    for kp in keypoints:
        plan = plan_grasp(kp.xy, kp.kind, frame, mask, inward_m)
        if not plan.ok:
            reasons.append(plan.reason)
            continue
        if any(np.hypot(plan.point[0] - g.point[0], plan.point[1] - g.point[1]) < min_apart_m for _, g in out):
            continue
        moved = Keypoint(len(out) + 1, plan.pixel if plan.moved_m > 0.002 else kp.xy, kp.kind)
        out.append((moved, plan))
    if not out:
        raise UngraspableError(reasons[0] if reasons else "no keypoint")
    return out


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

"""Push lines (the paper's EO_P): candidate straight pushes drawn on the image for the VLM to choose from.

From the target's mask: PCA gives the centroid and the two principal axes.
Lines 1 and 2 run through the centroid along the minor and the major axis
(pushing across the object's long side, and lengthwise); lines 3-6 run
parallel to them through points near the mask's edges (offset along the
other axis by ``edge_fraction`` of the mask's half-extent there). Each line
is marched from outside the mask at half-pixel steps: P (pre-contact) lies
``clearance`` before the first mask pixel met, D (post-contact) lies
``push`` beyond it, so every P is off the object and every P->D crosses it.

Lengths can be given in pixels or in metres (then converted with the depth
of the mask's pixels and the camera's focal length). The default clearance
fits the Panda's closed fingers (about 2 cm across) with 1 cm to spare.
A line points towards the side where the pushed object would run into fewer
other objects (given their mask), else away from the image centre;
``both_directions`` offers each line both ways (lines 1-6 as above, 7-12 the
reverse).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from zsip.perception.geometry import check_mask, metres_to_pixels
from zsip.types import CameraInfo

GRIPPER_CLEARANCE_M = 0.03
PUSH_M = 0.10
MIN_PIXELS = 12


@dataclass(frozen=True)
class PushLine:
    index: int  # 1-based: the N of PN / DN
    start: tuple[float, float]  # P, pre-contact pixel
    end: tuple[float, float]  # D, post-contact pixel
    kind: str  # "principal" | "edge"
    contact: tuple[float, float]  # where the line first meets the mask
    axis: str  # "minor" (across the long side) | "major" (lengthwise)

    @property
    def direction(self) -> np.ndarray:
        d = np.subtract(self.end, self.start)
        return d / np.linalg.norm(d)


@dataclass(frozen=True)
class MaskFrame:
    """Centroid and principal axes of a mask (major first), and its half-extents along them."""

    centroid: np.ndarray
    major: np.ndarray
    minor: np.ndarray
    half_major: float
    half_minor: float


def mask_frame(mask: np.ndarray) -> MaskFrame:
    ys, xs = np.nonzero(mask)
    pts = np.column_stack([xs, ys]).astype(float)
    c = pts.mean(axis=0)
    cov = np.cov((pts - c).T) if len(pts) > 2 else np.eye(2)
    vals, vecs = np.linalg.eigh(cov)
    major, minor = vecs[:, 1], vecs[:, 0]
    if major[0] < 0 or (major[0] == 0 and major[1] < 0):
        major = -major
    minor = np.array([-major[1], major[0]])
    rel = pts - c
    return MaskFrame(c, major, minor, float(np.abs(rel @ major).max()), float(np.abs(rel @ minor).max()))


def _march(mask: np.ndarray, origin: np.ndarray, u: np.ndarray, reach: float, step: float = 0.5):
    """Parameters t (from -reach) of the first sample on the line origin + t u that lands on a mask pixel."""
    h, w = mask.shape
    ts = np.arange(-reach, reach + step, step)
    pts = origin[None, :] + ts[:, None] * u[None, :]
    xi, yi = np.rint(pts[:, 0]).astype(int), np.rint(pts[:, 1]).astype(int)
    inside = (xi >= 0) & (xi < w) & (yi >= 0) & (yi < h)
    hit = np.zeros(len(ts), bool)
    hit[inside] = mask[yi[inside], xi[inside]]
    if not hit.any():
        return None
    return ts[int(np.argmax(hit))]


def compute_pushlines(
    mask,
    *,
    push_px: float | None = None,
    clearance_px: float | None = None,
    push_m: float = PUSH_M,
    clearance_m: float = GRIPPER_CLEARANCE_M,
    depth: np.ndarray | None = None,
    camera: CameraInfo | None = None,
    edge_fraction: float = 0.6,
    both_directions: bool = False,
    obstacles: np.ndarray | None = None,
) -> list[PushLine]:
    """The six push lines of ``mask`` (twelve with ``both_directions``); see the module docstring.

    Give ``push_px``/``clearance_px`` directly, or ``depth`` (HxW metres) and
    ``camera`` to convert ``push_m``/``clearance_m``. With neither, 60 px and
    25 px are used (about 10 cm and 4 cm on the table seen from home).
    ``obstacles`` (a mask of the other objects) turns each line towards the
    side where the pushed object meets fewer of them.
    """
    mask = check_mask(mask, MIN_PIXELS)
    push_px, clearance_px = _lengths_px(mask, push_px, clearance_px, push_m, clearance_m, depth, camera)
    f = mask_frame(mask)
    h, w = mask.shape
    reach = float(np.hypot(h, w)) + clearance_px + 2
    obs_pts = None
    if obstacles is not None:
        oy, ox = np.nonzero(np.asarray(obstacles, bool) & ~mask)
        obs_pts = np.column_stack([ox, oy]).astype(float)
    away = f.centroid - np.array([(w - 1) / 2, (h - 1) / 2])  # from the image centre
    if np.linalg.norm(away) < 1e-6:
        away = np.array([1.0, -1.0])
    lines: list[PushLine] = []
    for reverse in ([False, True] if both_directions else [False]):
        for axis, off_axis, offset, kind, name in _line_specs(f, edge_fraction):
            along, across = (f.half_minor, f.half_major) if name == "minor" else (f.half_major, f.half_minor)
            u = _orient(axis, f.centroid + off_axis * offset, along + push_px, across, obs_pts, away)
            u = -u if reverse else u
            contact = _entry(mask, f.centroid, off_axis * offset, u, reach)
            if contact is None:
                continue
            start = contact - u * (np.ceil(clearance_px / 0.5) * 0.5)
            end = contact + u * push_px
            lines.append(PushLine(len(lines) + 1, (float(start[0]), float(start[1])), (float(end[0]), float(end[1])),
                                  kind, (float(contact[0]), float(contact[1])), name))
    return lines


def _lengths_px(mask, push_px, clearance_px, push_m, clearance_m, depth, camera) -> tuple[float, float]:
    """Push and clearance lengths in pixels: as given, else from metres at the mask's depth, else 60 and 25."""
    if (push_px is None or clearance_px is None) and depth is not None and camera is not None:
        vals = depth[mask & np.isfinite(depth)]
        z = float(np.median(vals)) if vals.size else 0.5
        push_px = metres_to_pixels(push_m, z, camera) if push_px is None else push_px
        clearance_px = metres_to_pixels(clearance_m, z, camera) if clearance_px is None else clearance_px
    push_px = 60.0 if push_px is None else float(push_px)
    clearance_px = 25.0 if clearance_px is None else float(clearance_px)
    if push_px <= 0 or clearance_px <= 0:
        raise ValueError(f"push and clearance lengths must be positive, got {push_px} px and {clearance_px} px")
    return push_px, clearance_px


def _line_specs(f: MaskFrame, edge_fraction: float) -> list[tuple[np.ndarray, np.ndarray, float, str, str]]:
    """The six lines as (axis the push runs along, offset axis, offset, kind, name of the push axis)."""
    return [
        (f.minor, f.major, 0.0, "principal", "minor"),
        (f.major, f.minor, 0.0, "principal", "major"),
        (f.minor, f.major, +edge_fraction * f.half_major, "edge", "minor"),
        (f.minor, f.major, -edge_fraction * f.half_major, "edge", "minor"),
        (f.major, f.minor, +edge_fraction * f.half_minor, "edge", "major"),
        (f.major, f.minor, -edge_fraction * f.half_minor, "edge", "major"),
    ]


def _orient(u: np.ndarray, origin: np.ndarray, reach: float, half_across: float, obs_pts: np.ndarray | None,
            away: np.ndarray) -> np.ndarray:
    """``u`` or ``-u``: towards fewer obstacle pixels within ``reach`` in the object's lane, else along ``away``."""
    if obs_pts is not None and len(obs_pts):
        rel = obs_pts - origin
        t, side = rel @ u, np.abs(rel @ np.array([-u[1], u[0]]))
        lane = side < half_across + 10
        ahead = int((lane & (t > 0) & (t < reach)).sum())
        behind = int((lane & (t < 0) & (t > -reach)).sum())
        if ahead != behind:
            return u if ahead < behind else -u
    return u if u @ away >= 0 else -u


def _entry(mask: np.ndarray, centroid: np.ndarray, offset: np.ndarray, u: np.ndarray, reach: float) -> np.ndarray | None:
    """Where the line through ``centroid + offset`` along ``u`` first meets the mask; None if it never does.

    A concave mask may not reach the full edge offset: it is shrunk towards the centroid until the line meets it.
    """
    for shrink in (1.0, 0.75, 0.5, 0.25, 0.0):
        origin = centroid + offset * shrink
        t_in = _march(mask, origin, u, reach)
        if t_in is not None:
            return origin + t_in * u
    return None

"""Triangle meshes made in code for the object library's visible parts (no mesh files, no downloads).

A :class:`Mesh` is vertices, triangles (counter-clockwise seen from outside),
per-vertex normals and texture coordinates, in the frame of the part that
shows it. The builders are the few shapes real desk objects are made of:

* :func:`lathe` — a profile turned about z (a cup, a tin, a strawberry, a
  screw: ``rmod`` varies the radius with the angle, for a thread or a
  hexagonal pencil);
* :func:`box` — a box whose six faces map to chosen rectangles of one
  texture (a printed lid, a book's page edges);
* :func:`tube` — a circle swept along a polyline (a mug's handle);
* :func:`plate` — a flat outline extruded, optionally with a round hole
  (a pen drive's key-ring end);
* :func:`merge` — many meshes as one (one draw call: a brick and its studs).

Texture coordinates follow MuJoCo's: ``(0, 0)`` is the first pixel of the
image's first row, ``v`` grows down the rows.
"""

from __future__ import annotations

import functools
import hashlib
from dataclasses import dataclass

import numpy as np


def _cached(fn):
    """Memoise a builder on its arguments (arrays and lists by value): the library builds the same shapes for
    every scene, and a scene build must stay fast."""
    cache: dict = {}

    def freeze(a):
        if isinstance(a, np.ndarray):
            return ("nd", a.shape, a.tobytes())
        if isinstance(a, (list, tuple)):
            return tuple(freeze(x) for x in a)
        return a

    @functools.wraps(fn)
    def wrapper(*args, **kw):
        try:
            key = (freeze(args), tuple(sorted((k, freeze(v)) for k, v in kw.items())))
            hash(key)
        except TypeError:
            return fn(*args, **kw)
        if key not in cache:
            if len(cache) > 4096:
                cache.clear()
            cache[key] = fn(*args, **kw)
        return cache[key]

    return wrapper


@dataclass(frozen=True, eq=False)
class Mesh:
    vertices: np.ndarray  # (n, 3) m
    faces: np.ndarray  # (m, 3) vertex indices, counter-clockwise from outside
    normals: np.ndarray  # (n, 3) unit
    uv: np.ndarray  # (n, 2) texture coordinates

    @functools.cached_property
    def key(self) -> str:
        """A content hash: meshes with the same key are one MuJoCo asset."""
        h = hashlib.blake2b(digest_size=10)
        for a in (self.vertices, self.faces, self.normals, self.uv):
            h.update(np.ascontiguousarray(a).tobytes())
        return h.hexdigest()

    @property
    def lo(self) -> np.ndarray:
        return self.vertices.min(0)

    @property
    def hi(self) -> np.ndarray:
        return self.vertices.max(0)

    @property
    def half_extents(self) -> tuple[float, float, float]:
        return tuple(float(v) for v in (self.hi - self.lo) / 2)

    @property
    def centre(self) -> tuple[float, float, float]:
        return tuple(float(v) for v in (self.hi + self.lo) / 2)

    def moved(self, R=None, t=(0.0, 0.0, 0.0)) -> Mesh:
        """The mesh turned by ``R`` (3x3) about its origin, then shifted by ``t``."""
        R = np.eye(3) if R is None else np.asarray(R, float)
        return Mesh(self.vertices @ R.T + np.asarray(t, float), self.faces, self.normals @ R.T, self.uv)

    def scaled(self, s) -> Mesh:
        s = np.broadcast_to(np.asarray(s, float), (3,))
        n = self.normals / s
        return Mesh(self.vertices * s, self.faces, n / np.linalg.norm(n, axis=1, keepdims=True), self.uv)

    def flipped(self) -> Mesh:
        """Inside out: the other face of a thin sheet."""
        return Mesh(self.vertices, self.faces[:, ::-1].copy(), -self.normals, self.uv)

    def uv_to(self, u0: float, v0: float, u1: float, v1: float) -> Mesh:
        """Texture coordinates squeezed from the unit square into the rectangle (u0, v0)-(u1, v1) of an atlas."""
        uv = self.uv * [u1 - u0, v1 - v0] + [u0, v0]
        return Mesh(self.vertices, self.faces, self.normals, uv)


def merge(*meshes: Mesh) -> Mesh:
    meshes = [m for m in meshes if m is not None]
    offsets = np.cumsum([0] + [len(m.vertices) for m in meshes[:-1]])
    return Mesh(np.concatenate([m.vertices for m in meshes]),
                np.concatenate([m.faces + o for m, o in zip(meshes, offsets)]).astype(np.int32),
                np.concatenate([m.normals for m in meshes]),
                np.concatenate([m.uv for m in meshes]))


def _unit(a: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(a, axis=-1, keepdims=True)
    return a / np.where(n > 1e-12, n, 1.0)


def vertex_normals(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Area-weighted average of the faces' normals at each vertex (shared vertices shade smoothly)."""
    fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    n = np.zeros_like(v)
    for k in range(3):
        np.add.at(n, f[:, k], fn)
    return _unit(n)


# ------------------------------------------------------------------ lathe
@_cached
def lathe(profile, n: int = 24, *, rmod=None, phase: float = 0.0, close_bottom: bool = False,
          close_top: bool = False, v_range=(0.0, 1.0)) -> Mesh:
    """A surface of revolution about z through ``profile`` [(r, z), ...] from the bottom up.

    ``n`` segments round (6 makes a hexagonal prism); a repeated profile
    point is a crease (a rim's sharp edge). ``rmod(theta, z)`` scales the
    radius at each vertex (a screw's thread). ``close_bottom``/``close_top``
    add flat discs where the profile ends off the axis. Texture: ``u`` goes
    once round, ``v`` along the profile's length within ``v_range``.
    """
    p = np.asarray(profile, float)
    r, z = p[:, 0], p[:, 1]
    k = len(p)
    theta = phase + np.linspace(0.0, 2 * np.pi, n + 1)
    # tangent along the profile at each ring; a crease takes the side it belongs to
    same_next = np.r_[np.all(np.isclose(p[1:], p[:-1]), axis=1), False]
    same_prev = np.r_[False, same_next[:-1]]
    nxt = np.minimum(np.arange(k) + 1, k - 1)
    prv = np.maximum(np.arange(k) - 1, 0)
    nxt = np.where(same_next, np.arange(k), nxt)
    prv = np.where(same_prev, np.arange(k), prv)
    tang = p[nxt] - p[prv]
    seg = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))]
    vcoord = v_range[0] + (v_range[1] - v_range[0]) * seg / max(seg[-1], 1e-12)
    T, _ = np.meshgrid(theta, np.arange(k))  # k x (n+1)
    R = np.repeat(r[:, None], n + 1, 1)
    Z = np.repeat(z[:, None], n + 1, 1)
    if rmod is not None:
        R = R * rmod(T, Z)
    verts = np.stack([R * np.cos(T), R * np.sin(T), Z], -1).reshape(-1, 3)
    dr, dz = tang[:, 0][:, None], tang[:, 1][:, None]
    nrm = np.stack([dz * np.cos(T), dz * np.sin(T), -dr * np.ones_like(T)], -1)
    if rmod is not None:  # a modulated radius: the surface's own normals
        nrm = None
    uv = np.stack(np.meshgrid(np.linspace(0, 1, n + 1), vcoord), -1).reshape(-1, 2)
    faces = []
    idx = np.arange(k * (n + 1)).reshape(k, n + 1)
    for i in range(k - 1):
        if same_next[i]:
            continue
        a, b = idx[i, :-1], idx[i, 1:]
        c, d = idx[i + 1, 1:], idx[i + 1, :-1]
        if r[i] > 1e-9:
            faces.append(np.stack([a, b, c], 1))
        if r[i + 1] > 1e-9:
            faces.append(np.stack([a, c, d], 1))
    f = np.concatenate(faces).astype(np.int32)
    if nrm is None:
        normals = vertex_normals(verts, f)
        # the seam's two copies of a vertex: one normal for both
        seam = normals[idx[:, 0]] + normals[idx[:, -1]]
        normals[idx[:, 0]] = normals[idx[:, -1]] = _unit(seam)
    else:
        normals = _unit(nrm.reshape(-1, 3))
    mesh = Mesh(verts, f, normals, uv)
    caps = [mesh]
    if close_bottom and r[0] > 1e-9:
        caps.append(disc(verts.reshape(k, n + 1, 3)[0, :-1], up=False))
    if close_top and r[-1] > 1e-9:
        caps.append(disc(verts.reshape(k, n + 1, 3)[-1, :-1], up=True))
    return merge(*caps) if len(caps) > 1 else mesh


@_cached
def disc(ring: np.ndarray, up: bool = True) -> Mesh:
    """A flat fan closing ``ring`` (points in order round z), facing +z (``up``) or -z; planar texture."""
    ring = np.asarray(ring, float)
    c = ring.mean(0)
    v = np.vstack([c, ring])
    m = len(ring)
    i = np.arange(m)
    f = np.stack([np.zeros(m, int), 1 + i, 1 + (i + 1) % m], 1)
    if not up:
        f = f[:, ::-1]
    rad = max(float(np.max(np.linalg.norm(ring[:, :2] - c[:2], axis=1))), 1e-9)
    uv = 0.5 + (v[:, :2] - c[:2]) / (2 * rad) * [1, -1]
    nrm = np.tile([0.0, 0.0, 1.0 if up else -1.0], (m + 1, 1))
    return Mesh(v, f.astype(np.int32), nrm, uv)


# ------------------------------------------------------------------ box
#: face name -> (outward normal, image right, image up), so that each face's picture reads from outside
_FACES = {
    "+z": ((0, 0, 1), (1, 0, 0), (0, 1, 0)),
    "-z": ((0, 0, -1), (1, 0, 0), (0, -1, 0)),
    "+x": ((1, 0, 0), (0, 1, 0), (0, 0, 1)),
    "-x": ((-1, 0, 0), (0, -1, 0), (0, 0, 1)),
    "+y": ((0, 1, 0), (-1, 0, 0), (0, 0, 1)),
    "-y": ((0, -1, 0), (1, 0, 0), (0, 0, 1)),
}


@_cached
def box(half, uv: dict[str, tuple[float, float, float, float]] | None = None, centre=(0.0, 0.0, 0.0),
        faces=tuple(_FACES)) -> Mesh:
    """A box of half-sizes ``half``; ``uv`` maps a face ("+z", "-x", ...) to its rectangle (u0, v0, u1, v1)
    of the texture, which reads upright from outside: the top with +x to the right and +y up, a side with +z
    up. A face not in ``uv`` gets the whole texture."""
    h = np.asarray(half, float)
    out = []
    for name in faces:
        n, r, u = (np.asarray(a, float) for a in _FACES[name])
        corners = np.array([n * h + s1 * r * h + s2 * u * h for s1, s2 in ((-1, -1), (1, -1), (1, 1), (-1, 1))])
        uvs = np.array([[0.0, 1.0], [1.0, 1.0], [1.0, 0.0], [0.0, 0.0]])
        if uv and name in uv:
            u0, v0, u1, v1 = uv[name]
            uvs = uvs * [u1 - u0, v1 - v0] + [u0, v0]
        f = np.array([[0, 1, 2], [0, 2, 3]], np.int32)
        out.append(Mesh(corners + np.asarray(centre, float), f, np.tile(n, (4, 1)), uvs))
    return merge(*out)


@_cached
def rounded_box(half, radius: float, n: int = 4, centre=(0.0, 0.0, 0.0)) -> Mesh:
    """A box with its vertical edges rounded (``radius``), flat top and bottom; planar texture on the top."""
    hx, hy, hz = half
    radius = min(radius, hx, hy)
    pts = []
    for cx, cy, a0 in ((hx - radius, hy - radius, 0.0), (-hx + radius, hy - radius, 0.5 * np.pi),
                       (-hx + radius, -hy + radius, np.pi), (hx - radius, -hy + radius, 1.5 * np.pi)):
        for a in np.linspace(a0, a0 + 0.5 * np.pi, n + 1):
            pts.append((cx + radius * np.cos(a), cy + radius * np.sin(a)))
    return plate(np.array(pts), 2 * hz, z0=-hz).moved(t=centre)


# ------------------------------------------------------------------ plate
@_cached
def plate(outline, thickness: float, *, z0: float = 0.0, hole: tuple[float, float, float] | None = None,
          hole_n: int = 16, extent=None) -> Mesh:
    """A flat outline (2-D points counter-clockwise, star-shaped about its centroid or the hole) extruded
    from ``z0`` up by ``thickness``; ``hole`` = (x, y, r) cuts a round hole through it.

    Texture: the top and bottom map the outline's bounding box (or ``extent``
    = (x0, y0, x1, y1)) to the whole image; the rim runs once along ``u``.
    """
    o = np.asarray(outline, float)
    m = len(o)
    x0, y0, x1, y1 = extent or (o[:, 0].min(), o[:, 1].min(), o[:, 0].max(), o[:, 1].max())

    def tex(p):
        return np.stack([(p[:, 0] - x0) / (x1 - x0), (y1 - p[:, 1]) / (y1 - y0)], 1)

    parts = []
    for z, up in ((z0 + thickness, True), (z0, False)):
        if hole is None:
            c = o.mean(0)
            v2 = np.vstack([c, o])
            i = np.arange(m)
            f = np.stack([np.zeros(m, int), 1 + i, 1 + (i + 1) % m], 1)
        else:
            hx, hy, hr = hole
            ang = np.arctan2(o[:, 1] - hy, o[:, 0] - hx)
            inner = np.stack([hx + hr * np.cos(ang), hy + hr * np.sin(ang)], 1)
            v2 = np.vstack([o, inner])
            i = np.arange(m)
            j = (i + 1) % m
            f = np.concatenate([np.stack([i, j, m + j], 1), np.stack([i, m + j, m + i], 1)])
        if not up:
            f = f[:, ::-1]
        v = np.column_stack([v2, np.full(len(v2), z)])
        parts.append(Mesh(v, f.astype(np.int32), np.tile([0, 0, 1.0 if up else -1.0], (len(v), 1)), tex(v2)))
    # the rim: one quad per outline edge, its own vertices so the edges stay sharp where they turn
    parts.append(_wall(o, z0, thickness, outward=True))
    if hole is not None:
        hx, hy, hr = hole
        a = np.linspace(0, 2 * np.pi, hole_n, endpoint=False)
        parts.append(_wall(np.stack([hx + hr * np.cos(a), hy + hr * np.sin(a)], 1), z0, thickness, outward=False,
                           smooth=True))
    return merge(*parts)


def _wall(loop: np.ndarray, z0: float, h: float, outward: bool, smooth: bool = False) -> Mesh:
    m = len(loop)
    a = loop
    b = np.roll(loop, -1, 0)
    length = np.r_[0.0, np.cumsum(np.linalg.norm(b - a, axis=1))]
    verts, faces, norms, uvs = [], [], [], []
    for k in range(m):
        p, q = a[k], b[k]
        e = q - p
        nrm = np.array([e[1], -e[0], 0.0])
        nrm /= max(np.linalg.norm(nrm), 1e-12)
        if not outward:
            nrm = -nrm
        base = len(verts)
        verts += [(p[0], p[1], z0), (q[0], q[1], z0), (q[0], q[1], z0 + h), (p[0], p[1], z0 + h)]
        u0, u1 = length[k] / length[-1], length[k + 1] / length[-1]
        uvs += [(u0, 1), (u1, 1), (u1, 0), (u0, 0)]
        if smooth:  # the normals of a round hole point to its axis
            c = loop.mean(0)
            for pt in (p, q, q, p):
                d = np.array([pt[0] - c[0], pt[1] - c[1], 0.0])
                norms.append(d / np.linalg.norm(d) * (1 if outward else -1))
        else:
            norms += [nrm] * 4
        f = [[base, base + 1, base + 2], [base, base + 2, base + 3]]
        faces += f if outward else [x[::-1] for x in f]
    return Mesh(np.array(verts), np.array(faces, np.int32), np.array(norms), np.array(uvs, float))


# ------------------------------------------------------------------ tube
@_cached
def tube(path, radius: float, n: int = 10, closed: bool = False) -> Mesh:
    """A circle of ``radius`` swept along ``path`` (N x 3 points), open ends (hidden in what they join)."""
    P = np.asarray(path, float)
    T = np.gradient(P, axis=0)
    T = _unit(T)
    ref = np.array([0.0, 0.0, 1.0]) if abs(T[0, 2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    N0 = _unit(np.cross(T[0], ref))
    rings = []
    N = N0
    for t in T:  # parallel transport keeps the rings from twisting
        N = _unit(N - t * (N @ t))
        B = np.cross(t, N)
        a = np.linspace(0, 2 * np.pi, n + 1)
        rings.append(np.cos(a)[:, None] * N + np.sin(a)[:, None] * B)
    rings = np.array(rings)  # len(P) x (n+1) x 3 (unit directions)
    verts = (P[:, None, :] + radius * rings).reshape(-1, 3)
    normals = rings.reshape(-1, 3)
    k = len(P)
    idx = np.arange(k * (n + 1)).reshape(k, n + 1)
    rows = k if closed else k - 1
    faces = []
    for i in range(rows):
        j = (i + 1) % k
        a, b, c, d = idx[i, :-1], idx[i, 1:], idx[j, 1:], idx[j, :-1]
        faces += [np.stack([a, c, b], 1), np.stack([a, d, c], 1)]
    uv = np.stack(np.meshgrid(np.linspace(0, 1, n + 1), np.linspace(0, 1, k)), -1).reshape(-1, 2)
    f = np.concatenate(faces).astype(np.int32)
    # orient outward: the normal of the first face should agree with the ring direction there
    v = verts
    fn = np.cross(v[f[0, 1]] - v[f[0, 0]], v[f[0, 2]] - v[f[0, 0]])
    if fn @ normals[f[0, 0]] < 0:
        f = f[:, ::-1]
    return Mesh(verts, f, normals, uv)


def arc(centre, radius: float, a0: float, a1: float, n: int = 12, plane: str = "xz") -> np.ndarray:
    """Points on a circular arc from angle ``a0`` to ``a1`` in ``plane`` about ``centre`` (for :func:`tube`)."""
    a = np.linspace(a0, a1, n)
    c = np.asarray(centre, float)
    pts = np.zeros((n, 3))
    i, j = {"xz": (0, 2), "yz": (1, 2), "xy": (0, 1)}[plane]
    pts[:, i] = radius * np.cos(a)
    pts[:, j] = radius * np.sin(a)
    return pts + c

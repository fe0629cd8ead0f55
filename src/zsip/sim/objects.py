"""The object library: the paper's table-top objects and desk clutter, as procedural MuJoCo bodies.

Each object is an :class:`ObjectSpec`: named parts in a body frame whose
origin is the **centre of the object's footprint at its bottom**, so an object
rests on a surface at height ``z`` when its body is placed at ``z``, and on
top of another object at that object's ``height``. Sizes are those of the real
things in the paper's photos; masses and friction are plausible for their
materials.

How a part looks and how it collides are kept apart:

* **collision shapes** are MuJoCo primitives (boxes, cylinders, an ellipsoid)
  with the measured contact settings; where the object's look is made of
  meshes they are invisible (``visible=False``: drawn in no image, labelled in
  no segmentation) — the same sizes the grasps and pushes were tuned on;
* **visible parts** are triangle meshes generated in code
  (:mod:`zsip.sim.meshes`) and textures drawn with NumPy and Pillow
  (:mod:`zsip.sim.textures`): a strawberry with seeds and a calyx, a pen drive
  with a USB plug and a key-ring hole, a threaded screw, a labelled tin, Lego
  bricks with studs, an eraser in a printed sleeve, a book with page edges, a
  cup with a handle, a cardboard box with flaps; ``finish`` says how they
  shine (matte, paper, wood, plastic, glossy, metal).

Parts with a ``label`` are segmented as ``"<object>/<label>"`` (text faces:
``"eraser/text"``, ``"paper/text"``); ``face_normal`` is the outward normal of
the labelled face in the body frame, used by the visibility test to tell a
readable face from its edge. ``description`` is the phrases a model (and the
segmenter, and the oracle) names the object by; where a seed changes an
object's colour its description says the colour it has.

Desk clutter for the tasks' distractors (:data:`DISTRACTORS`): a pencil, a
stapler, a mug, a pad of sticky notes, coins, a wooden block of another
colour; :func:`distractor` makes one with seeded colours.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from zsip.sim import meshes as M
from zsip.sim import textures
from zsip.sim.poses import matrix_from_quat, quat_about, yaw_quat


@dataclass(frozen=True)
class Part:
    shape: str  # box | cylinder | ellipsoid | sphere | capsule | mesh
    size: tuple[float, ...]  # MuJoCo half-sizes (a mesh: half its bounding box, for bookkeeping)
    pos: tuple[float, float, float] = (0.0, 0.0, 0.0)
    quat: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    rgba: tuple[float, float, float, float] = (0.5, 0.5, 0.5, 1.0)
    image: np.ndarray | None = field(default=None, compare=False, repr=False)
    label: str | None = None
    face_normal: tuple[float, float, float] | None = None
    collide: bool = True
    mesh: M.Mesh | None = field(default=None, compare=False, repr=False)
    visible: bool = True  # False: a collision shape only, the mesh parts show the object
    finish: str = "matte"  # how it shines: matte | paper | wood | plastic | glossy | metal


@dataclass(frozen=True)
class ObjectSpec:
    name: str
    description: str  # words a VLM might use for it; the segmenter grounds text against these
    parts: tuple[Part, ...]
    mass: float  # kg
    height: float  # m, top of the object above its body origin
    friction: float = 0.8
    static: bool = False  # fixed to the table (a taped sheet, the marker)


def _rgb(r: int, g: int, b: int, a: float = 1.0) -> tuple[float, float, float, float]:
    return (r / 255, g / 255, b / 255, a)


def _u8(rgba) -> tuple[int, int, int]:
    return tuple(round(c * 255) for c in rgba[:3])


BLACK = _rgb(25, 25, 28)
RED = _rgb(200, 30, 30)
GREEN = _rgb(40, 160, 60)
BLUE = _rgb(30, 70, 200)
YELLOW = _rgb(235, 200, 30)
WHITE = _rgb(240, 240, 236)
BROWN = _rgb(110, 70, 40)
CARDBOARD = _rgb(185, 140, 90)
ALUMINIUM = _rgb(190, 192, 198)
STEEL = _rgb(165, 165, 172)

#: Lego's own colours (name, rgba), as a seed draws a brick's
LEGO = {
    "red": _rgb(201, 26, 9), "blue": _rgb(0, 85, 191), "yellow": _rgb(245, 205, 47), "green": _rgb(35, 120, 65),
    "orange": _rgb(254, 138, 24), "white": _rgb(244, 244, 244), "lime": _rgb(165, 202, 24),
    "azure": _rgb(54, 174, 191), "grey": _rgb(160, 165, 169), "tan": _rgb(228, 205, 158),
}


def visual(mesh: M.Mesh, rgba=WHITE, *, image: np.ndarray | None = None, finish: str = "matte",
           label: str | None = None, face_normal=None) -> Part:
    """A visible mesh part (no collision)."""
    return Part("mesh", mesh.half_extents, rgba=tuple(rgba), image=image, label=label, face_normal=face_normal,
                collide=False, mesh=mesh, finish=finish)


def proxy(shape: str, size, pos=(0.0, 0.0, 0.0), quat=(1.0, 0.0, 0.0, 0.0), rgba=WHITE) -> Part:
    """An invisible collision shape; its colour is the object's colour word (what the segmenter matches)."""
    return Part(shape, tuple(size), tuple(pos), tuple(quat), tuple(rgba), visible=False)


def _Ry(angle: float) -> np.ndarray:
    return matrix_from_quat(quat_about((0.0, 1.0, 0.0), angle))


def _Rz(angle: float) -> np.ndarray:
    return matrix_from_quat(yaw_quat(angle))


def _Rx(angle: float) -> np.ndarray:
    return matrix_from_quat(quat_about((1.0, 0.0, 0.0), angle))


def _pick(rng: np.random.Generator | None, options, default_index: int = 0):
    """One of ``options``: the first without a generator (the look the tests were tuned on), else a draw."""
    options = list(options)
    return options[default_index] if rng is None else options[int(rng.integers(len(options)))]


# ------------------------------------------------------------------ paper's objects
ERASER_BRANDS = ("Boardex", "Wipeo", "Clearline", "Markmate", "Slate&Co")
SLEEVE_COLOURS = ((30, 60, 140), (170, 30, 40), (20, 110, 70), (230, 120, 20))


def eraser(text: str = "", *, name: str = "eraser", rng: np.random.Generator | None = None) -> ObjectSpec:
    """A black whiteboard eraser, 12 x 5 x 2.5 cm: a felt pad, a black plastic back in a printed paper
    sleeve (brand and colour per seed); ``text`` printed on its underside."""
    L, W, H, slab = 0.12, 0.05, 0.025, 0.002
    felt = 0.006
    brand = _pick(rng, ERASER_BRANDS)
    band = _pick(rng, SLEEVE_COLOURS)
    parts = [proxy("box", (L / 2, W / 2, (H - slab) / 2), (0, 0, slab + (H - slab) / 2), rgba=BLACK)]
    parts.append(
        Part(
            "box",
            (L / 2, W / 2, slab / 2),
            (0, 0, slab / 2),
            rgba=(1, 1, 1, 1),
            image=textures.text_image(text or " ", (L, W), paper=(225, 225, 225), mirror=True),
            label="text",
            face_normal=(0.0, 0.0, -1.0),
        )
    )
    parts.append(visual(M.box((L / 2, W / 2, felt / 2), centre=(0, 0, slab + felt / 2)), _rgb(70, 70, 74)))
    back = M.rounded_box((L / 2, W / 2, (H - slab - felt) / 2), 0.006, centre=(0, 0, slab + felt + (H - slab - felt) / 2))
    parts.append(visual(back, BLACK, finish="plastic"))
    # the sleeve: one band over the top and down both long sides, 0.3 mm proud of the back
    sl, e = 0.032, 0.0003
    z0, z1 = slab + felt + 0.002, H + e
    side_h = (z1 - z0) / 2
    sleeve = M.merge(
        M.box((sl, W / 2 + e, 0.0001), centre=(0, 0, z1), faces=("+z",)).uv_to(0, 0.25, 1, 0.75),
        M.box((sl, 0.0001, side_h), centre=(0, -(W / 2 + e), z0 + side_h), faces=("-y",)).uv_to(0, 0.75, 1, 1.0),
        M.box((sl, 0.0001, side_h), centre=(0, W / 2 + e, z0 + side_h), faces=("+y",)).uv_to(0, 0.0, 1, 0.25),
    )
    parts.append(visual(sleeve, image=textures.eraser_sleeve(brand, band), finish="paper"))
    return ObjectSpec(name, "black eraser, whiteboard cleaner, felt board wiper", tuple(parts), 0.06, H)


PAPERCLIP_COLOURS = {"red": (200, 40, 40), "blue": (30, 80, 170), "yellow": (240, 200, 40), "green": (30, 130, 70)}


def paperclip_box(name: str = "paperclip_box", *, rng: np.random.Generator | None = None) -> ObjectSpec:
    """A flat box of paper clips, 9 x 4 x 1.4 cm: a printed lid with a window of clips (colour per seed)."""
    L, W, H = 0.09, 0.04, 0.014
    colour = _pick(rng, PAPERCLIP_COLOURS)
    rgb = PAPERCLIP_COLOURS[colour]
    atlas = textures.paperclip_atlas(rgb, (L, W, H))
    top = W / (W + H)
    side = {"+z": (0, 0, 1, top), "-z": (0, top, 1, 1), "+y": (0, top, 1, 1), "-y": (0, top, 1, 1),
            "+x": (0, top, 0.3, 1), "-x": (0, top, 0.3, 1)}
    parts = (proxy("box", (L / 2, W / 2, H / 2), (0, 0, H / 2), rgba=_rgb(*rgb)),
             visual(M.box((L / 2, W / 2, H / 2), side, centre=(0, 0, H / 2)), image=atlas, finish="paper"))
    return ObjectSpec(name, f"box of paper clips, small {colour} cardboard box, paperclips", parts, 0.04, H)


TIN_BRANDS = ("MINTS", "TEA", "PASTILLES", "COCOA", "TOFFEE")
TIN_COLOURS = ((30, 90, 60), (150, 30, 40), (30, 60, 130), (40, 40, 44))


def tin(name: str = "tin", *, rng: np.random.Generator | None = None) -> ObjectSpec:
    """A round aluminium tin, 8 cm across and 6 cm tall: a rolled base, a printed band round it, a lid with
    a rim and a round sticker (brand and colour per seed)."""
    r, H = 0.04, 0.06
    brand = _pick(rng, TIN_BRANDS)
    colour = _pick(rng, TIN_COLOURS)
    lid_z = H - 0.006
    parts = [
        proxy("cylinder", (r, lid_z / 2), (0, 0, lid_z / 2), rgba=ALUMINIUM),
        proxy("cylinder", (r + 0.002, 0.003), (0, 0, H - 0.003), rgba=_rgb(205, 207, 212)),
    ]
    n = 40
    metal = M.merge(
        M.lathe([(r - 0.0015, 0.0), (r, 0.0015), (r, 0.0015), (r, 0.012)], n),
        M.lathe([(r, 0.044), (r, lid_z - 0.0005), (r, lid_z - 0.0005), (r + 0.002, lid_z), (r + 0.002, lid_z),
                 (r + 0.002, H - 0.0008), (r + 0.0012, H), (r + 0.0012, H)], n),
        M.disc(np.stack([(r - 0.0015) * np.cos(a := np.linspace(0, 2 * np.pi, n, endpoint=False)),
                         (r - 0.0015) * np.sin(a), np.zeros(n)], 1), up=False),
    )
    parts.append(visual(metal, ALUMINIUM, finish="metal"))
    band = M.lathe([(r + 0.0002, 0.012), (r + 0.0002, 0.044)], n, v_range=(1.0, 0.0))
    parts.append(visual(band, image=textures.tin_label(brand, colour), finish="glossy"))
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    lid = M.disc(np.stack([(r + 0.0012) * np.cos(a), (r + 0.0012) * np.sin(a), np.full(n, H)], 1))
    parts.append(visual(lid, image=textures.tin_lid(brand, colour), finish="metal"))
    return ObjectSpec(name, "aluminium tin, round metal can, silver tin box", tuple(parts), 0.09, H)


def screw(name: str = "screw") -> ObjectSpec:
    """A 3.5 cm steel wood screw lying on its side, resting on its head rim and thread tip: a pan head
    with a cross slot, a thread along the shank, a pointed tip."""
    r_head, t_head, r_shaft, l_shaft = 0.0045, 0.0015, 0.0022, 0.015
    # tilt the axis so the head's rim and the far end of the shaft both touch z = 0
    tilt = np.arctan((r_head - r_shaft) / (t_head / 2 + 2 * l_shaft))
    ax = np.array([np.cos(tilt), 0.0, -np.sin(tilt)])  # head -> tip, dipping down
    ang = np.pi / 2 + tilt  # rotation about y taking the cylinder axis z onto ax
    q = quat_about((0.0, 1.0, 0.0), ang)
    head_c = np.array([-l_shaft, 0.0, r_head * np.cos(tilt)])
    shaft_c = head_c + ax * (t_head / 2 + l_shaft)
    parts = [
        proxy("cylinder", (r_head, t_head / 2), tuple(head_c), q, rgba=STEEL),
        proxy("cylinder", (r_shaft, l_shaft), tuple(shaft_c), q, rgba=STEEL),
    ]
    # the look, built along +z from the head's face (z = 0) to the tip
    length = t_head + 2 * l_shaft
    pitch, core = 0.0013, 0.70

    def thread(theta, z):
        s = z - t_head
        phase = (s / pitch - theta / (2 * np.pi)) % 1.0
        tooth = core + (1 - core) * (1 - np.abs(2 * phase - 1))
        return np.where(s > 0.0008, tooth, 1.0)

    head = M.lathe([(0.0, 0.0), (r_head * 0.6, 0.0), (r_head * 0.93, 0.0003), (r_head, t_head * 0.6),
                    (r_head * 0.96, t_head), (r_head * 0.96, t_head), (r_shaft, t_head)], 28)
    zs = np.linspace(t_head, length, 90)
    taper = np.clip((length - zs) / 0.005, 0.0, 1.0) ** 0.8
    shank = M.lathe(np.stack([r_shaft * np.maximum(taper, 0.02), zs], 1), 16, rmod=thread)
    slot = M.merge(M.box((r_head * 0.75, 0.00035, 0.0002), centre=(0, 0, -0.0001), faces=("-z",)),
                   M.box((0.00035, r_head * 0.75, 0.0002), centre=(0, 0, -0.0001), faces=("-z",)))
    start = head_c - ax * t_head / 2
    R = matrix_from_quat(q)
    parts.append(visual(M.merge(head, shank).moved(R, start), STEEL, finish="metal"))
    parts.append(visual(slot.moved(R, start), _rgb(60, 60, 66), finish="matte"))
    return ObjectSpec(name, "small metal screw, bolt", tuple(parts), 0.005, 2 * r_head)


_PITCH, _BRICK_H = 0.008, 0.0096


def _studs_mesh(studs: tuple[int, int], top: float, origin=(0.0, 0.0), skip=None) -> M.Mesh | None:
    """A brick's studs (4.8 mm across, 1.8 mm tall) as one mesh; ``skip(x, y)`` leaves covered ones out."""
    one = M.lathe([(0.0024, 0.0), (0.0024, 0.0018), (0.0024, 0.0018), (0.0019, 0.0018), (0.0, 0.0018)], 12)
    at = []
    for i in range(studs[0]):
        for j in range(studs[1]):
            x = origin[0] + (i - (studs[0] - 1) / 2) * _PITCH
            y = origin[1] + (j - (studs[1] - 1) / 2) * _PITCH
            if skip is None or not skip(x, y):
                at.append((x, y, top))
    if not at:
        return None
    at = np.asarray(at)
    k, nv = len(at), len(one.vertices)
    return M.Mesh((one.vertices[None] + at[:, None]).reshape(-1, 3),
                  (one.faces[None] + nv * np.arange(k)[:, None, None]).reshape(-1, 3).astype(np.int32),
                  np.tile(one.normals, (k, 1)), np.tile(one.uv, (k, 1)))


@M._cached
def _brick_mesh(studs: tuple[int, int], layers: int, centre=(0.0, 0.0, 0.0), skip=None, stud: bool = True) -> M.Mesh:
    """One Lego brick (``studs`` along x, y; ``layers`` tall) centred at ``centre`` (its bottom's centre):
    a body 0.1 mm in from the grid on every side, so bricks side by side show their seam."""
    L, W, H = studs[0] * _PITCH, studs[1] * _PITCH, layers * _BRICK_H
    cx, cy, cz = centre
    body = M.box((L / 2 - 0.0001, W / 2 - 0.0001, H / 2), centre=(cx, cy, cz + H / 2))
    s = _studs_mesh(studs, cz + H, (cx, cy), skip) if stud else None
    return M.merge(body, s) if s is not None else body


def lego_brick(color, name: str, studs: tuple[int, int] = (4, 2), layers: int = 1,
               description: str = "lego block, toy brick") -> ObjectSpec:
    """A Lego brick of ``studs`` (along x, along y), ``layers`` bricks tall."""
    L, W, H = studs[0] * _PITCH, studs[1] * _PITCH, layers * _BRICK_H
    parts = (proxy("box", (L / 2, W / 2, H / 2), (0, 0, H / 2), rgba=color),
             visual(_brick_mesh(studs, layers), color, finish="plastic"))
    return ObjectSpec(name, description, parts, 0.0025 * studs[0] * studs[1] * layers, H)


@functools.lru_cache(maxsize=1)
def _bridge_bricks() -> tuple[M.Mesh, ...]:
    """The nine bricks of :func:`lego_bridge`, in its frame: piers, deck, the two on top."""
    pitch, h = _PITCH, _BRICK_H
    L = 12 * pitch
    pier = 2 * pitch
    deck_z = 2 * h
    px = (L - pier) / 2
    top_a = ((-2 * pitch, -pitch), (4, 2))  # the 4x2 on the deck: centre, studs
    top_b = ((3 * pitch, pitch), (2, 4))

    def covered(x, y):
        return any(abs(x - c[0]) < s[0] * pitch / 2 and abs(y - c[1]) < s[1] * pitch / 2 for c, s in (top_a, top_b))

    bricks = [
        _brick_mesh((2, 6), 1, (-px, 0, 0), stud=False), _brick_mesh((2, 6), 1, (-px, 0, h), stud=False),
        _brick_mesh((2, 6), 1, (px, 0, 0), stud=False), _brick_mesh((2, 6), 1, (px, 0, h), stud=False),
    ]
    bricks += [_brick_mesh((4, 6), 1, (x * pitch, 0, deck_z), skip=covered) for x in (-4, 0, 4)]
    bricks += [_brick_mesh(s, 1, (c[0], c[1], deck_z + h)) for c, s in (top_a, top_b)]
    return tuple(bricks)


def lego_bridge(name: str = "lego_blocks", *, rng: np.random.Generator | None = None) -> ObjectSpec:
    """Nine Lego bricks built into a bridge, so a pen drive fits under it: two piers of two 2x6 bricks, a
    12x6 deck of three 4x6 bricks, a 4x2 and a 2x4 on top (colours per seed, Lego's own).

    It collides as the five boxes the pushes were tuned on (two piers, the deck, the two top bricks).
    """
    pitch, h = _PITCH, _BRICK_H
    L, W = 12 * pitch, 6 * pitch
    pier = 2 * pitch
    deck_z = 2 * h
    if rng is None:
        colours = [LEGO[c] for c in ("yellow", "yellow", "green", "green", "red", "red", "red", "blue", "yellow")]
    else:
        names = list(LEGO)
        colours = [LEGO[names[int(k)]] for k in rng.integers(len(names), size=9)]
    parts = [
        proxy("box", (pier / 2, W / 2, h), (-(L - pier) / 2, 0, h), rgba=YELLOW),
        proxy("box", (pier / 2, W / 2, h), ((L - pier) / 2, 0, h), rgba=GREEN),
        proxy("box", (L / 2, W / 2, h / 2), (0, 0, deck_z + h / 2), rgba=RED),
        proxy("box", (2 * pitch, pitch, h / 2), (-pitch * 2, -pitch, deck_z + 1.5 * h), rgba=BLUE),
        proxy("box", (pitch, 2 * pitch, h / 2), (pitch * 3, pitch, deck_z + 1.5 * h), rgba=YELLOW),
    ]
    for mesh, colour in zip(_bridge_bricks(), colours):
        parts.append(visual(mesh, colour, finish="plastic"))
    return ObjectSpec(name, "lego blocks, colourful toy bricks, lego structure", tuple(parts), 0.035, deck_z + 2 * h)


PEN_DRIVE_COLOURS = {"blue": (30, 40, 120), "black": (28, 28, 32), "red": (170, 30, 36), "grey": (120, 124, 130),
                     "green": (30, 110, 60)}


def pen_drive(name: str = "pen_drive", *, rng: np.random.Generator | None = None) -> ObjectSpec:
    """A USB pen drive, 5.5 x 2 x 0.9 cm: a plastic body with a key-ring hole and the capacity printed on
    it (colour per seed), and a metal USB-A plug with its two holes and tongue."""
    colour = _pick(rng, PEN_DRIVE_COLOURS)
    body_rgb = PEN_DRIVE_COLOURS[colour]
    capacity = _pick(rng, ("32GB", "16GB", "64GB", "8GB"))
    parts = [
        proxy("box", (0.0205, 0.01, 0.0045), (-0.0065, 0, 0.0045), rgba=_rgb(*body_rgb)),
        proxy("box", (0.0065, 0.0065, 0.0025), (0.0205, 0, 0.0025), rgba=STEEL),
    ]
    x0, x1, hw, rr = -0.027, 0.014, 0.0098, 0.0095  # the body's outline: round at the back, square-ish at the plug
    pts = []
    for a in np.linspace(np.pi / 2, 3 * np.pi / 2, 13):
        pts.append((x0 + rr + rr * np.cos(a), 0.0098 * np.sin(a)))
    for x, y in ((x1 - 0.002, -hw), (x1, -hw + 0.002), (x1, hw - 0.002), (x1 - 0.002, hw)):
        pts.append((x, y))
    outline = np.array(pts)
    body = M.plate(outline, 0.0088, z0=0.0001, hole=(x0 + 0.0055, 0.0, 0.0022),
                   extent=(x0, -hw, x1, hw))
    parts.append(visual(body, image=textures.pen_drive_top(capacity, body_rgb), finish="plastic"))
    plug = M.box((0.0064, 0.0062, 0.0022), {"+z": (0, 0, 1, 0.5), "+x": (0, 0.5, 1, 1), "-z": (0, 0.6, 0.05, 0.65),
                                           "+y": (0, 0.6, 0.05, 0.65), "-y": (0, 0.6, 0.05, 0.65),
                                           "-x": (0, 0.6, 0.05, 0.65)}, centre=(0.0205, 0, 0.0024))
    parts.append(visual(plug, image=textures.usb_plug(), finish="metal"))
    return ObjectSpec(name, "pen drive, usb stick, flash drive", tuple(parts), 0.01, 0.009)


def block(name: str, color, size=(0.05, 0.05, 0.05), description: str = "") -> ObjectSpec:
    """A painted wooden block of ``size`` (x, y, z extents): its paint, a faint grain, worn edges."""
    L, W, H = size
    img = textures.painted_wood(_u8(color), seed=sum(map(ord, name)))
    return ObjectSpec(name, description or f"{name.replace('_', ' ')}, wooden block",
                      (Part("box", (L / 2, W / 2, H / 2), (0, 0, H / 2), rgba=color, image=img, finish="wood"),),
                      700 * L * W * H, H)


def paper_sheet(text: str, name: str = "paper", text_size=(0.045, 0.022)) -> ObjectSpec:
    """An A5 sheet taped to the table with ``text`` printed in a patch at its centre."""
    L, W, T = 0.21, 0.148, 0.0006
    patch = 0.0003
    parts = (
        Part("box", (L / 2, W / 2, T / 2), (0, 0, T / 2), rgba=_rgb(248, 248, 244),
             image=textures.paper((L, W)), finish="paper"),
        Part("box", (text_size[0] / 2, text_size[1] / 2, patch / 2), (0, 0, T + patch / 2), rgba=(1, 1, 1, 1),
             image=textures.text_image(text, text_size, paper=(248, 248, 244), fill=0.92),
             label="text", face_normal=(0.0, 0.0, 1.0), finish="paper"),
    )
    return ObjectSpec(name, "sheet of paper, white paper with printed text", parts, 0.005, T + patch,
                      static=True)


def green_structure(name: str = "green_structure") -> ObjectSpec:
    """Green Lego bricks built into a step, 6.4 x 4.8 x 3.8 cm: a two-brick 8x6 base and a two-brick 4x6
    tower on one half of it, in two greens."""
    pitch, h = _PITCH, _BRICK_H
    bright, dark = _rgb(35, 150, 60), _rgb(24, 110, 48)
    parts = [
        proxy("box", (4 * pitch, 3 * pitch, h), (0, 0, h), rgba=GREEN),
        proxy("box", (2 * pitch, 3 * pitch, h), (-2 * pitch, 0, 3 * h), rgba=_rgb(30, 130, 50)),
    ]
    a = M.merge(*[_brick_mesh((8, 2), 1, (0, y * pitch, 0), stud=False) for y in (-2, 0, 2)],
                _brick_mesh((4, 6), 1, (-2 * pitch, 0, 2 * h)))
    b = M.merge(_brick_mesh((4, 6), 1, (2 * pitch, 0, h)), _brick_mesh((4, 6), 1, (-2 * pitch, 0, h), stud=False),
                *[_brick_mesh((4, 2), 1, (-2 * pitch, y * pitch, 3 * h)) for y in (-2, 0, 2)])
    parts += [visual(a, bright, finish="plastic"), visual(b, dark, finish="plastic")]
    return ObjectSpec(name, "green block structure, green lego bricks", tuple(parts), 0.04, 4 * h)


def cardboard_box(name: str = "cardboard_box", inner=(0.20, 0.15), height=0.06, wall=0.006) -> ObjectSpec:
    """An open cardboard box (no lid) with ``inner`` floor size and ``height`` walls: kraft board with the
    corrugation showing at the cut edges, a shipping label and arrows printed outside, four flaps folded out."""
    Li, Wi = inner
    parts = [proxy("box", ((Li + 2 * wall) / 2, (Wi + 2 * wall) / 2, wall / 2), (0, 0, wall / 2), rgba=CARDBOARD)]
    hz = height / 2
    for sx in (-1, 1):
        parts.append(proxy("box", (wall / 2, Wi / 2 + wall, hz), (sx * (Li + wall) / 2, 0, hz), rgba=CARDBOARD))
    for sy in (-1, 1):
        parts.append(proxy("box", (Li / 2, wall / 2, hz), (0, sy * (Wi + wall) / 2, hz), rgba=CARDBOARD))
    board = []
    edges = []
    board.append(M.box(((Li + 2 * wall) / 2, (Wi + 2 * wall) / 2, wall / 2), centre=(0, 0, wall / 2),
                       faces=("+z", "-z")).uv_to(0, 0.5, 1, 1))
    for sx in (-1, 1):
        c = (sx * (Li + wall) / 2, 0, hz)
        half = (wall / 2, Wi / 2 + wall, hz)
        board.append(M.box(half, {"+x" if sx > 0 else "-x": (0, 0, 1, 0.5)}, centre=c,
                           faces=("+x", "-x", "+y", "-y")).uv_to(0, 0, 1, 1))
        edges.append(M.box(half, centre=c, faces=("+z",)))
    for sy in (-1, 1):
        c = (0, sy * (Wi + wall) / 2, hz)
        half = (Li / 2, wall / 2, hz)
        board.append(M.box(half, {"+y" if sy > 0 else "-y": (0, 0, 1, 0.5)}, centre=c,
                           faces=("+y", "-y")).uv_to(0, 0, 1, 1))
        edges.append(M.box(half, centre=c, faces=("+z",)))
    # the flaps: hinged at each wall's outer top edge, folded out and down 40 degrees past horizontal-ish
    flap, t = 0.045, 0.002
    for axis, s, span in ((0, -1, Wi + 2 * wall), (0, 1, Wi + 2 * wall), (1, -1, Li), (1, 1, Li)):
        lean = np.radians(55.0)  # from vertical, outwards
        half = (t / 2, span / 2 - 0.002, flap / 2) if axis == 0 else (span / 2 - 0.002, t / 2, flap / 2)
        m = M.box(half, {}, centre=(0, 0, flap / 2)).uv_to(0, 0.5, 1, 1)
        R = _Ry(s * lean) if axis == 0 else _Rx(-s * lean)
        hinge = [0.0, 0.0, height]
        hinge[axis] = s * ((Li if axis == 0 else Wi) / 2 + wall)
        board.append(m.moved(R, hinge))
    img = textures.cardboard()
    parts.append(visual(M.merge(*board), image=img, finish="paper"))
    parts.append(visual(M.merge(*edges), image=textures.corrugated_edge(), finish="paper"))
    return ObjectSpec(name, "open cardboard box, brown carton", tuple(parts), 0.2, height)


CUP_COLOURS = {"white": (240, 240, 236), "blue": (120, 160, 214), "green": (150, 190, 150), "yellow": (238, 208, 96)}


def cup(name: str = "cup", radius: float = 0.042, height: float = 0.065, wall: float = 0.004, n: int = 20,
        *, colour: str = "white") -> ObjectSpec:
    """A glazed ceramic cup with a handle (``colour``: one of :data:`CUP_COLOURS`). It collides as a floor
    disc and ``n`` wall staves (so things fit inside it) and a handle block; it looks turned, with a rounded
    rim."""
    rgba = _rgb(*CUP_COLOURS[colour])
    parts = [proxy("cylinder", (radius, wall / 2), (0, 0, wall / 2), rgba=rgba)]
    stave = np.pi * radius / n * 1.08
    for k in range(n):
        a = 2 * np.pi * k / n
        c = (radius - wall / 2) * np.array([np.cos(a), np.sin(a)])
        q = yaw_quat(a)
        # staves stand on the floor disc, so only the disc touches the table (4 contacts, not 4 per stave)
        hz = (height - wall) / 2
        parts.append(proxy("box", (wall / 2, stave, hz), (c[0], c[1], wall + hz), q, rgba=rgba))
    parts.append(proxy("box", (0.006, 0.004, 0.02), (0, -(radius + 0.006), height * 0.55), rgba=rgba))
    ri = radius - wall
    body = M.lathe([(0.0, 0.0), (radius - 0.004, 0.0), (radius - 0.001, 0.001), (radius, 0.004),
                    (radius, height - 0.002), (radius - wall / 2, height), (ri, height - 0.002), (ri, wall + 0.003),
                    (ri - 0.003, wall), (0.0, wall)], 40)
    handle = _handle(radius, height)
    parts += [visual(body, rgba, finish="glossy"), visual(handle, rgba, finish="glossy")]
    return ObjectSpec(name, f"{colour} cup, mug", tuple(parts), 0.18, height)


def _handle(radius: float, height: float, reach: float = 0.02, span: float = 0.042) -> M.Mesh:
    """A C-shaped handle on the cup's -y side, from a third of its height to near its rim."""
    a = np.linspace(-np.pi / 2, np.pi / 2, 16)
    zc = height * 0.55
    y = -(radius - 0.002) - reach * np.cos(a)
    z = zc + span / 2 * np.sin(a)
    return M.tube(np.stack([np.zeros_like(a), y, z], 1), 0.0038, 10)


def strawberry(name: str = "strawberry") -> ObjectSpec:
    """A strawberry, 4 cm long and 3.4 cm across, lying on its side: a tapering red body with yellow seeds
    in pits, a green calyx of seven sepals and a short stalk at its shoulder (+x)."""
    R, L = 0.017, 0.04
    parts = [proxy("ellipsoid", (L / 2, R, R), (0, 0, R), rgba=_rgb(210, 25, 35))]
    t = np.linspace(0.0, 1.0, 18)
    f = t ** 0.75 * (1 - t) ** 0.16  # a cone rounding into a broad shoulder
    f[-1] = 0.0
    prof = np.stack([R * f / f.max(), t * L], 1)
    prof[-1] = (0.0, L * 0.98)
    body = M.lathe(prof, 28).moved(_Ry(np.pi / 2), (-L / 2, 0, R))
    parts.append(visual(body, image=textures.strawberry_skin(), finish="glossy"))
    sepals = []
    for k in range(7):
        a = 2 * np.pi * k / 7 + 0.2
        u = np.array([0.0, np.cos(a), np.sin(a)])  # out from the axis, lying back over the shoulder
        s = np.linspace(0, 1, 9)[:, None]
        # the leaf lies back over the shoulder on the skin (1 mm out, its tip lifting off a little): its spine
        # follows the body's radius at each x, so no part of it is inside the berry
        x = L / 2 - 0.0005 - 0.011 * s[:, 0]
        r = np.interp(x + L / 2, prof[:, 1], prof[:, 0]) + 0.0009 + 0.0015 * s[:, 0] ** 2
        spine = np.stack([x, np.zeros_like(x), np.full_like(x, R)], 1) + r[:, None] * u[None, :]
        wdt = 0.0034 * (1 - s[:, 0]) ** 0.9 * np.clip(s[:, 0] * 5 + 0.3, 0, 1)  # pointed, widest near its base
        side = np.cross(u, [1.0, 0, 0])
        verts = np.concatenate([spine + side * wdt[:, None], spine - side * wdt[:, None]])
        n6 = len(s)
        faces = [[i, i + 1, n6 + i + 1] for i in range(n6 - 1)] + [[i, n6 + i + 1, n6 + i] for i in range(n6 - 1)]
        faces = np.array(faces, np.int32)
        nrm = np.tile(u + np.array([0.5, 0, 0]), (len(verts), 1))
        leaf = M.Mesh(verts + u * 0.0006, faces, nrm / np.linalg.norm(nrm, axis=1, keepdims=True),
                      np.zeros((len(verts), 2)))
        sepals += [leaf, leaf.flipped()]
    stalk = M.lathe([(0.0012, 0.0), (0.0012, 0.007), (0.0, 0.0075)], 8).moved(_Ry(np.pi / 2 - 0.35),
                                                                             (L / 2 - 0.002, 0, R))
    parts.append(visual(M.merge(*sepals, stalk), _rgb(60, 140, 45), finish="matte"))
    return ObjectSpec(name, "strawberry, red fruit, berry", tuple(parts), 0.015, 2 * R)


BOOK_COLOURS = {"brown": (110, 70, 40), "red": (130, 30, 36), "blue": (30, 50, 100), "green": (30, 80, 50)}
BOOK_TITLES = (("Field Notes", "A. Moreau"), ("Tides", "J. Okafor"), ("The Atlas", "L. Brandt"),
               ("Quiet Rooms", "M. Sato"), ("Northwind", "E. Lund"))


def book(name: str = "book", size=(0.22, 0.15, 0.028), *, colour: str = "brown",
         rng: np.random.Generator | None = None) -> ObjectSpec:
    """A hardback book (x along its length, the spine on its -y side): cloth-covered boards (``colour``, one
    of :data:`BOOK_COLOURS`) with the title and author (per seed), cream page edges showing on three sides."""
    L, W, T = size
    cover_rgb = BOOK_COLOURS[colour]
    title, author = _pick(rng, BOOK_TITLES)
    atlas = textures.book_atlas(title, author, cover_rgb)
    board = 0.0025
    cover = M.merge(
        M.box((L / 2, W / 2, board / 2), {"+z": (0, 0, 1, 0.6)}, centre=(0, 0, T - board / 2)),
        M.box((L / 2, W / 2, board / 2), {"-z": (0, 0.86, 1, 1.0)}, centre=(0, 0, board / 2)),
        M.box((L / 2, board / 2, T / 2), {"-y": (0, 0.85, 1, 1.0)}, centre=(0, -W / 2 + board / 2, T / 2),
              faces=("-y", "+x", "-x")),
    )
    pages = M.box((L / 2 - 0.003, W / 2 - 0.003, T / 2 - board), {"+x": (0, 0.6, 1, 0.85), "-x": (0, 0.6, 1, 0.85),
                                                              "+y": (0, 0.6, 1, 0.85)},
                  centre=(0, -0.003 + board / 2 * 0, T / 2), faces=("+x", "-x", "+y"))
    parts = (
        proxy("box", (L / 2, W / 2, T / 2), (0, 0, T / 2), rgba=_rgb(*cover_rgb)),
        visual(cover, image=atlas, finish="matte"),
        visual(pages, image=atlas, finish="paper"),
    )
    return ObjectSpec(name, f"{colour} book, hardback", parts, 0.35, T)


def aruco_marker(marker_id: int = 0, size: float = 0.08, border: float = 0.01, name: str = "marker") -> ObjectSpec:
    """The printed ArUco marker (DICT_4X4_50) lying flat: ``size`` is the black square's side."""
    side = size + 2 * border
    T = 0.0005
    return ObjectSpec(
        name,
        "aruco marker, printed fiducial",
        (Part("box", (side / 2, side / 2, T / 2), (0, 0, T / 2), rgba=(1, 1, 1, 1),
              image=textures.aruco_image(marker_id, size, border), finish="paper"),),
        0.002,
        T,
        static=True,
    )


# ------------------------------------------------------------------ desk clutter
PENCIL_COLOURS = {"yellow": (240, 190, 30), "red": (190, 40, 40), "green": (40, 120, 60), "blue": (40, 70, 160),
                  "black": (35, 35, 38)}


def pencil(name: str = "pencil", *, rng: np.random.Generator | None = None) -> ObjectSpec:
    """A hexagonal pencil, 17.5 cm: painted facets with the grade stamped on one, a sharpened wooden cone
    with a graphite point, a metal ferrule and a pink rubber at the end."""
    colour = _pick(rng, PENCIL_COLOURS)
    rgb = PENCIL_COLOURS[colour]
    Lp, flat = 0.175, 0.007
    rc = flat / 2 / np.cos(np.pi / 6)  # the hexagon's corner radius
    parts = [proxy("box", (Lp / 2, rc, flat / 2), (0, 0, flat / 2), rgba=_rgb(*rgb))]
    R = _Ry(np.pi / 2)  # the lathe's axis (z) along +x; its angle 0 then points down: a flat face at the bottom
    at = (-Lp / 2, 0.0, flat / 2)
    hexa = {"n": 6, "phase": -np.pi / 6}
    graphite = M.lathe([(0.0, 0.0), (0.0011, 0.0035)], 6, phase=-np.pi / 6)
    wood = M.lathe([(0.0011, 0.0035), (rc, 0.021)], **hexa)
    body = M.lathe([(rc, 0.021), (rc, 0.155)], **hexa)
    ferrule = M.lathe([(rc * 0.95, 0.155), (rc * 0.95, 0.166)], 16)
    rubber = M.lathe([(rc * 0.9, 0.166), (rc * 0.9, 0.173), (rc * 0.6, 0.175), (0.0, 0.175)], 16)
    parts += [
        visual(graphite.moved(R, at), _rgb(50, 50, 54), finish="metal"),
        visual(wood.moved(R, at), _rgb(222, 186, 140), finish="wood"),
        visual(body.moved(R, at), image=textures.pencil_paint(rgb), finish="glossy"),
        visual(ferrule.moved(R, at), _rgb(200, 190, 140), finish="metal"),
        visual(rubber.moved(R, at), _rgb(236, 140, 150), finish="matte"),
    ]
    return ObjectSpec(name, f"{colour} pencil, wooden pencil", tuple(parts), 0.006, flat, friction=0.6)


STAPLER_COLOURS = {"red": (190, 30, 36), "black": (36, 36, 40), "blue": (40, 70, 150), "grey": (150, 152, 158)}


def stapler(name: str = "stapler", *, rng: np.random.Generator | None = None) -> ObjectSpec:
    """A desk stapler, 13.5 x 3.6 x 4.8 cm: a black base, a coloured arm curving down to the front (colour
    per seed), a steel strip along the top, the hinge at the back."""
    colour = _pick(rng, STAPLER_COLOURS)
    rgb = _rgb(*STAPLER_COLOURS[colour])
    Ls, Ws, Hs, base_h = 0.135, 0.036, 0.048, 0.012
    parts = [proxy("box", (Ls / 2, Ws / 2, base_h / 2), (0, 0, base_h / 2), rgba=BLACK),
             proxy("box", (Ls / 2 - 0.004, Ws / 2 - 0.003, (Hs - base_h) / 2), (0.002, 0, base_h + (Hs - base_h) / 2),
                   rgba=rgb)]
    parts.append(visual(M.rounded_box((Ls / 2, Ws / 2, base_h / 2), 0.012, centre=(0, 0, base_h / 2)), BLACK,
                        finish="plastic"))
    # the arm's side profile (x forward, z up), extruded across the width
    xs = np.linspace(-Ls / 2 + 0.006, Ls / 2 - 0.002, 14)
    top = Hs - 0.012 * ((xs - xs[0]) / (xs[-1] - xs[0])) ** 2
    prof = np.concatenate([np.stack([xs, top], 1), [[Ls / 2 - 0.002, base_h + 0.010], [-Ls / 2 + 0.006, base_h + 0.004]]])
    arm = M.plate(prof, Ws - 0.006, z0=-(Ws - 0.006) / 2).moved(_Rx(np.pi / 2))
    parts.append(visual(arm, rgb, finish="plastic"))
    strip = M.box((0.04, 0.006, 0.0006), centre=(0.02, 0, Hs - 0.004 + 0.0006))
    hinge = M.lathe([(0.006, -Ws / 2 + 0.002), (0.006, Ws / 2 - 0.002)], 16, close_bottom=True,
                    close_top=True).moved(_Rx(np.pi / 2), (-Ls / 2 + 0.010, 0, base_h + 0.006))
    parts += [visual(strip, STEEL, finish="metal"), visual(hinge, _rgb(60, 60, 64), finish="metal")]
    return ObjectSpec(name, f"{colour} stapler, office stapler", tuple(parts), 0.25, Hs)


MUG_COLOURS = {"blue": (40, 90, 160), "red": (170, 40, 40), "white": (236, 236, 232), "green": (60, 130, 90),
               "yellow": (230, 190, 60)}


def mug(name: str = "mug", *, rng: np.random.Generator | None = None) -> ObjectSpec:
    """A coffee mug, 8 cm across and 9.5 cm tall, glazed (colour and pattern per seed), with a handle."""
    colour = _pick(rng, MUG_COLOURS)
    rgb = MUG_COLOURS[colour]
    rgba = _rgb(*rgb)
    pattern = 0 if rng is None else int(rng.integers(3))
    r, H, wall = 0.04, 0.095, 0.005
    parts = [proxy("cylinder", (r, H / 2), (0, 0, H / 2), rgba=rgba),
             proxy("box", (0.005, 0.012, 0.03), (0, -(r + 0.01), H * 0.55), rgba=rgba)]
    outer = M.lathe([(r, 0.006), (r, H - 0.003)], 40, v_range=(1.0, 0.0))
    rest = M.lathe([(0.0, 0.0), (r - 0.004, 0.0), (r - 0.001, 0.0012), (r, 0.006), (r, 0.006), (r, H - 0.003),
                    (r - wall / 2, H), (r - wall, H - 0.003), (r - wall, 0.012), (0.0, 0.012)], 40)
    parts += [visual(outer, image=textures.mug_print(rgb, pattern), finish="glossy"),
              visual(rest, rgba, finish="glossy"), visual(_handle(r, H, 0.024, 0.056), rgba, finish="glossy")]
    return ObjectSpec(name, f"{colour} mug, coffee mug", tuple(parts), 0.3, H)


STICKY_COLOURS = {"yellow": (252, 232, 110), "pink": (250, 160, 190), "green": (170, 230, 140),
                  "blue": (150, 210, 240), "orange": (252, 180, 90)}


def sticky_notes(name: str = "sticky_notes", *, rng: np.random.Generator | None = None) -> ObjectSpec:
    """A pad of sticky notes, 7.6 x 7.6 x 1.2 cm (colour per seed): a doodled top sheet, stacked edges."""
    colour = _pick(rng, STICKY_COLOURS)
    rgb = STICKY_COLOURS[colour]
    S, H = 0.076, 0.012
    uv = {"+z": (0, 0, 1, 0.8), **{f: (0, 0.8, 1, 1) for f in ("+x", "-x", "+y", "-y", "-z")}}
    parts = (proxy("box", (S / 2, S / 2, H / 2), (0, 0, H / 2), rgba=_rgb(*rgb)),
             visual(M.box((S / 2, S / 2, H / 2), uv, centre=(0, 0, H / 2)), image=textures.sticky_atlas(rgb),
                    finish="paper"))
    return ObjectSpec(name, f"{colour} sticky notes, pad of post-it notes", parts, 0.05, H)


#: the coins' metals: brass and copper, not silver, which would make "the silver can" (the tin) ambiguous
COIN_METALS = {"gold": ((200, 170, 90), "1"), "brass": ((214, 186, 110), "50"), "copper": ((184, 115, 70), "5")}


def coin(name: str = "coin", *, rng: np.random.Generator | None = None) -> ObjectSpec:
    """Two coins stacked, 23 mm across, the upper one a little off-centre (metal and value per seed): a raised
    rim, a ring of dots, the value. Two, not one: a single coin (2.3 mm) is thinner than the fingertips'
    lowest pass over the table (3 mm), so no push could move it."""
    metal = _pick(rng, COIN_METALS)
    rgb, value = COIN_METALS[metal]
    r, H = 0.0116, 0.0023
    dx, dy = (0.0015, 0.001) if rng is None else tuple(rng.uniform(-0.002, 0.002, 2))
    parts = [proxy("cylinder", (r, H / 2), (0, 0, H / 2), rgba=_rgb(*rgb)),
             proxy("cylinder", (r, H / 2), (dx, dy, 1.5 * H), rgba=_rgb(*rgb))]
    edge = M.lathe([(r - 0.0005, 0.0), (r, 0.0004), (r, H - 0.0004), (r - 0.0005, H)], 32)
    a = np.linspace(0, 2 * np.pi, 32, endpoint=False)
    face = M.disc(np.stack([(r - 0.0005) * np.cos(a), (r - 0.0005) * np.sin(a), np.full(32, H)], 1))
    back = M.disc(np.stack([(r - 0.0005) * np.cos(a), (r - 0.0005) * np.sin(a), np.zeros(32)], 1), up=False)
    parts += [visual(M.merge(edge, back, edge.moved(t=(dx, dy, H))), _rgb(*rgb), finish="metal"),
              visual(M.merge(face, face.moved(t=(dx, dy, H))), image=textures.coin_face(value, rgb), finish="metal")]
    return ObjectSpec(name, f"{metal} coins, two coins", tuple(parts), 0.015, 2 * H)


#: colours a distractor block may take: (word, rgba); a task's own colours are left out (:func:`distractor`)
BLOCK_COLOURS = {"orange": _rgb(235, 120, 30), "purple": _rgb(120, 60, 160), "green": _rgb(60, 150, 70),
                 "yellow": _rgb(235, 200, 40), "red": _rgb(190, 40, 40), "blue": _rgb(40, 80, 190),
                 "pink": _rgb(230, 120, 160), "white": _rgb(236, 234, 228)}


def _distractor_block(name: str, *, rng=None, exclude_colours=()) -> ObjectSpec:
    options = [c for c in BLOCK_COLOURS if c not in exclude_colours] or ["purple"]
    colour = _pick(rng, options)
    side = 0.04 if rng is None else float(rng.uniform(0.035, 0.05))
    return block(f"{colour}_block", BLOCK_COLOURS[colour], (side, side, side),
                 f"{colour} block, {colour} wooden cube")


#: the desk clutter a task's layout may add: kind -> factory of its objects (coins come in twos)
DISTRACTORS: dict[str, Callable[..., list[ObjectSpec]]] = {
    "pencil": lambda rng=None, exclude_colours=(): [pencil(rng=rng)],
    "stapler": lambda rng=None, exclude_colours=(): [stapler(rng=rng)],
    "mug": lambda rng=None, exclude_colours=(): [mug(rng=rng)],
    "sticky_notes": lambda rng=None, exclude_colours=(): [sticky_notes(rng=rng)],
    "coins": lambda rng=None, exclude_colours=(): [coin("coin_1", rng=rng), coin("coin_2", rng=rng)],
    "block": lambda rng=None, exclude_colours=(): [_distractor_block("block", rng=rng, exclude_colours=exclude_colours)],
}


def distractor(kind: str, rng: np.random.Generator | None = None, exclude_colours=()) -> list[ObjectSpec]:
    """The objects of one distractor ``kind`` (two for ``"coins"``), colours drawn from ``rng``; a block
    takes none of ``exclude_colours`` (the colour words of the task's query and objects)."""
    from zsip.errors import UnknownNameError

    if kind not in DISTRACTORS:
        raise UnknownNameError("distractor", kind, DISTRACTORS)
    return DISTRACTORS[kind](rng=rng, exclude_colours=tuple(exclude_colours))


def library() -> dict[str, ObjectSpec]:
    """One of every object the library makes, by name (for the tests and the contact sheet)."""
    objs = [
        eraser("HELLO"), paperclip_box(), tin(), screw(), lego_brick(LEGO["blue"], "lego_brick"), lego_bridge(),
        pen_drive(), block("blue_block", BLUE, (0.06, 0.06, 0.04), "blue block"), paper_sheet("WORD"),
        green_structure(), cardboard_box(), cup(), strawberry(), book(), pencil(), stapler(), mug(), sticky_notes(),
        coin(), _distractor_block("block"),
    ]
    return {o.name: o for o in objs}


def footprint_corners(spec: ObjectSpec) -> np.ndarray:
    """Corners (N x 3, body frame) of the boxes bounding each collision shape: what the object occupies."""
    return _corners(tuple((p.shape, p.size, p.pos, p.quat) for p in spec.parts if p.collide)).copy()


@functools.lru_cache(maxsize=1024)
def _corners(solids) -> np.ndarray:
    out = []
    for shape, size, pos, quat in solids:
        p = Part(shape, size, pos, quat)
        s = p.size
        if p.shape == "box":
            half = np.array(s[:3])
        elif p.shape in ("cylinder", "capsule"):
            half = np.array([s[0], s[0], s[1] + (s[0] if p.shape == "capsule" else 0.0)])
        elif p.shape == "ellipsoid":
            half = np.array(s[:3])
        else:
            half = np.array([s[0]] * 3)
        R = matrix_from_quat(p.quat)
        corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * half
        out.append(corners @ R.T + np.asarray(p.pos))
    return np.concatenate(out)

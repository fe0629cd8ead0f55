"""The object library: the paper's table-top objects as procedural MuJoCo bodies.

Each object is an :class:`ObjectSpec`: named parts (boxes, cylinders,
ellipsoids) in a body frame whose origin is the **centre of the object's
footprint at its bottom**, so an object rests on a surface at height ``z`` when
its body is placed at ``z``, and on top of another object at that object's
``height``. Sizes are those of the real things in the paper's photos; masses
and friction are plausible for their materials.

Parts with a ``label`` are segmented as ``"<object>/<label>"`` (text faces:
``"eraser/text"``, ``"paper/text"``); ``face_normal`` is the outward normal of
the labelled face in the body frame, used by the visibility test to tell a
readable face from its edge.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from zsip.sim import textures
from zsip.sim.poses import quat_about, yaw_quat


@dataclass(frozen=True)
class Part:
    shape: str  # box | cylinder | ellipsoid | sphere | capsule
    size: tuple[float, ...]  # MuJoCo half-sizes
    pos: tuple[float, float, float] = (0.0, 0.0, 0.0)
    quat: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    rgba: tuple[float, float, float, float] = (0.5, 0.5, 0.5, 1.0)
    image: np.ndarray | None = field(default=None, compare=False, repr=False)
    label: str | None = None
    face_normal: tuple[float, float, float] | None = None
    collide: bool = True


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



# ------------------------------------------------------------------ objects
def eraser(text: str = "", *, name: str = "eraser") -> ObjectSpec:
    """A black whiteboard eraser, 12 x 5 x 2.5 cm; ``text`` printed on its underside."""
    L, W, H, slab = 0.12, 0.05, 0.025, 0.002
    parts = [Part("box", (L / 2, W / 2, (H - slab) / 2), (0, 0, slab + (H - slab) / 2), rgba=BLACK)]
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
    return ObjectSpec(name, "black eraser, whiteboard cleaner, felt board wiper", tuple(parts), 0.06, H)


def paperclip_box(name: str = "paperclip_box") -> ObjectSpec:
    """A flat box of paper clips, 9 x 4 x 1.4 cm, with a printed lid."""
    L, W, H = 0.09, 0.04, 0.014
    return ObjectSpec(
        name,
        "box of paper clips, small red cardboard box, paperclips",
        (Part("box", (L / 2, W / 2, H / 2), (0, 0, H / 2), rgba=(1, 1, 1, 1),
              image=textures.paperclip_label((L, W))),),
        0.04,
        H,
    )


def tin(name: str = "tin") -> ObjectSpec:
    """A round aluminium tin, 8 cm across and 6 cm tall, with a slightly wider lid."""
    r, H = 0.04, 0.06
    parts = (
        Part("cylinder", (r, (H - 0.006) / 2), (0, 0, (H - 0.006) / 2), rgba=ALUMINIUM),
        Part("cylinder", (r + 0.002, 0.003), (0, 0, H - 0.003), rgba=_rgb(205, 207, 212)),
    )
    return ObjectSpec(name, "aluminium tin, round metal can, silver tin box", parts, 0.09, H)


def screw(name: str = "screw") -> ObjectSpec:
    """A 3.5 cm steel screw lying on its side, resting on its head rim and thread tip."""
    r_head, t_head, r_shaft, l_shaft = 0.0045, 0.0015, 0.0022, 0.015
    # tilt the axis so the head's rim and the far end of the shaft both touch z = 0
    tilt = np.arctan((r_head - r_shaft) / (t_head / 2 + 2 * l_shaft))
    ax = np.array([np.cos(tilt), 0.0, -np.sin(tilt)])  # head -> tip, dipping down
    ang = np.pi / 2 + tilt  # rotation about y taking the cylinder axis z onto ax
    q = quat_about((0.0, 1.0, 0.0), ang)
    head_c = np.array([-l_shaft, 0.0, r_head * np.cos(tilt)])
    shaft_c = head_c + ax * (t_head / 2 + l_shaft)
    parts = (
        Part("cylinder", (r_head, t_head / 2), tuple(head_c), q, rgba=STEEL),
        Part("cylinder", (r_shaft, l_shaft), tuple(shaft_c), q, rgba=STEEL),
    )
    return ObjectSpec(name, "small metal screw, bolt", parts, 0.005, 2 * r_head)


def lego_brick(color, name: str, studs: tuple[int, int] = (4, 2), layers: int = 1) -> ObjectSpec:
    """A Lego-like brick of ``studs`` (along x, along y), ``layers`` bricks tall."""
    pitch, h = 0.008, 0.0096
    L, W, H = studs[0] * pitch, studs[1] * pitch, layers * h
    parts = [Part("box", (L / 2, W / 2, H / 2), (0, 0, H / 2), rgba=color)]
    parts += _studs(studs, H, color)
    return ObjectSpec(name, "lego block, toy brick", tuple(parts), 0.0025 * studs[0] * studs[1] * layers, H)


def _studs(studs: tuple[int, int], top: float, color, origin=(0.0, 0.0)) -> list[Part]:
    pitch = 0.008
    out = []
    for i in range(studs[0]):
        for j in range(studs[1]):
            x = origin[0] + (i - (studs[0] - 1) / 2) * pitch
            y = origin[1] + (j - (studs[1] - 1) / 2) * pitch
            out.append(Part("cylinder", (0.0024, 0.0009), (x, y, top + 0.0009), rgba=color, collide=False))
    return out


def lego_bridge(name: str = "lego_blocks") -> ObjectSpec:
    """Lego blocks built into a bridge (two two-brick piers and a 12x6 deck), so a pen drive fits under it."""
    pitch, h = 0.008, 0.0096
    L, W = 12 * pitch, 6 * pitch
    pier = 2 * pitch
    deck_z = 2 * h
    parts = [
        Part("box", (pier / 2, W / 2, h), (-(L - pier) / 2, 0, h), rgba=YELLOW),
        Part("box", (pier / 2, W / 2, h), ((L - pier) / 2, 0, h), rgba=GREEN),
        Part("box", (L / 2, W / 2, h / 2), (0, 0, deck_z + h / 2), rgba=RED),
        Part("box", (2 * pitch, pitch, h / 2), (-pitch * 2, -pitch, deck_z + 1.5 * h), rgba=BLUE),
        Part("box", (pitch, 2 * pitch, h / 2), (pitch * 3, pitch, deck_z + 1.5 * h), rgba=YELLOW),
    ]
    # studs only where the loose bricks do not cover the deck's ends; 72 stud cylinders cost 25 ms a frame
    parts += _studs((2, 6), deck_z + h, RED, origin=(-5 * pitch, 0))
    return ObjectSpec(name, "lego blocks, colourful toy bricks, lego structure", tuple(parts), 0.035, deck_z + 2 * h)


def pen_drive(name: str = "pen_drive") -> ObjectSpec:
    """A USB pen drive, 5.5 x 2 x 0.9 cm: a black body and a metal plug."""
    parts = (
        Part("box", (0.0205, 0.01, 0.0045), (-0.0065, 0, 0.0045), rgba=_rgb(30, 30, 120)),
        Part("box", (0.0065, 0.0065, 0.0025), (0.0205, 0, 0.0025), rgba=STEEL),
    )
    return ObjectSpec(name, "pen drive, usb stick, flash drive", parts, 0.01, 0.009)


def block(name: str, color, size=(0.05, 0.05, 0.05), description: str = "") -> ObjectSpec:
    """A painted wooden block of ``size`` (x, y, z extents)."""
    L, W, H = size
    return ObjectSpec(name, description or f"{name.replace('_', ' ')}, wooden block",
                      (Part("box", (L / 2, W / 2, H / 2), (0, 0, H / 2), rgba=color),), 700 * L * W * H, H)


def paper_sheet(text: str, name: str = "paper", text_size=(0.045, 0.022)) -> ObjectSpec:
    """An A5 sheet taped to the table with ``text`` printed in a patch at its centre."""
    L, W, T = 0.21, 0.148, 0.0006
    patch = 0.0003
    parts = (
        Part("box", (L / 2, W / 2, T / 2), (0, 0, T / 2), rgba=_rgb(248, 248, 244)),
        Part("box", (text_size[0] / 2, text_size[1] / 2, patch / 2), (0, 0, T + patch / 2), rgba=(1, 1, 1, 1),
             image=textures.text_image(text, text_size, paper=(248, 248, 244), fill=0.92),
             label="text", face_normal=(0.0, 0.0, 1.0)),
    )
    return ObjectSpec(name, "sheet of paper, white paper with printed text", parts, 0.005, T + patch,
                      static=True)


def green_structure(name: str = "green_structure") -> ObjectSpec:
    """Three green bricks built into an L, 6.4 x 4.8 x 3.8 cm."""
    pitch, h = 0.008, 0.0096
    parts = [
        Part("box", (4 * pitch, 3 * pitch, h), (0, 0, h), rgba=GREEN),
        Part("box", (2 * pitch, 3 * pitch, h), (-2 * pitch, 0, 3 * h), rgba=_rgb(30, 130, 50)),
    ]
    parts += _studs((4, 6), 4 * h, GREEN, origin=(-2 * pitch, 0))
    return ObjectSpec(name, "green block structure, green lego bricks", tuple(parts), 0.04, 4 * h)


def cardboard_box(name: str = "cardboard_box", inner=(0.20, 0.15), height=0.06, wall=0.006) -> ObjectSpec:
    """An open cardboard box (no lid) with ``inner`` floor size and ``height`` walls."""
    Li, Wi = inner
    parts = [Part("box", ((Li + 2 * wall) / 2, (Wi + 2 * wall) / 2, wall / 2), (0, 0, wall / 2), rgba=CARDBOARD)]
    hz = height / 2
    for sx in (-1, 1):
        parts.append(Part("box", (wall / 2, Wi / 2 + wall, hz), (sx * (Li + wall) / 2, 0, hz), rgba=CARDBOARD))
    for sy in (-1, 1):
        parts.append(Part("box", (Li / 2, wall / 2, hz), (0, sy * (Wi + wall) / 2, hz), rgba=CARDBOARD))
    return ObjectSpec(name, "open cardboard box, brown carton", tuple(parts), 0.2, height)


def cup(name: str = "cup", radius: float = 0.042, height: float = 0.065, wall: float = 0.004, n: int = 20) -> ObjectSpec:
    """A white ceramic cup: a floor and ``n`` wall staves, with a handle."""
    parts = [Part("cylinder", (radius, wall / 2), (0, 0, wall / 2), rgba=WHITE)]
    stave = np.pi * radius / n * 1.08
    for k in range(n):
        a = 2 * np.pi * k / n
        c = (radius - wall / 2) * np.array([np.cos(a), np.sin(a)])
        q = yaw_quat(a)
        # staves stand on the floor disc, so only the disc touches the table (4 contacts, not 4 per stave)
        hz = (height - wall) / 2
        parts.append(Part("box", (wall / 2, stave, hz), (c[0], c[1], wall + hz), q, rgba=WHITE))
    parts.append(Part("box", (0.006, 0.004, 0.02), (0, -(radius + 0.006), height * 0.55), rgba=WHITE))
    return ObjectSpec(name, "white cup, mug", tuple(parts), 0.18, height)


def strawberry(name: str = "strawberry") -> ObjectSpec:
    """A strawberry, 3.4 cm across, with green leaves on top."""
    r, hz = 0.017, 0.02
    parts = (
        Part("ellipsoid", (r, r, hz), (0, 0, hz), rgba=_rgb(210, 25, 35)),
        Part("ellipsoid", (0.012, 0.012, 0.003), (0, 0, 2 * hz - 0.001), rgba=_rgb(40, 140, 40), collide=False),
    )
    return ObjectSpec(name, "strawberry, red fruit, berry", parts, 0.015, 2 * hz)


def book(name: str = "book", size=(0.22, 0.15, 0.028)) -> ObjectSpec:
    """A brown hardback book (x along its length)."""
    L, W, T = size
    parts = (
        Part("box", (L / 2, W / 2, T / 2), (0, 0, T / 2), rgba=BROWN),
        Part("box", (L / 2 - 0.004, W / 2 + 0.0005, T / 2 - 0.003), (0.0, 0, T / 2), rgba=_rgb(235, 228, 210),
             collide=False),
    )
    return ObjectSpec(name, "brown book, hardback", parts, 0.35, T)


def aruco_marker(marker_id: int = 0, size: float = 0.08, border: float = 0.01, name: str = "marker") -> ObjectSpec:
    """The printed ArUco marker (DICT_4X4_50) lying flat: ``size`` is the black square's side."""
    side = size + 2 * border
    T = 0.0005
    return ObjectSpec(
        name,
        "aruco marker, printed fiducial",
        (Part("box", (side / 2, side / 2, T / 2), (0, 0, T / 2), rgba=(1, 1, 1, 1),
              image=textures.aruco_image(marker_id, size, border)),),
        0.002,
        T,
        static=True,
    )

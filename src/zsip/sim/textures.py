"""Images drawn at build time and put on geoms: printed text, the ArUco marker, labels.

Text is drawn with Pillow's bundled scalable font, so every machine draws the
same pixels (no system fonts are looked up).
"""

from __future__ import annotations

import functools

import cv2
import numpy as np
from PIL import Image, ImageDraw, ImageFont

#: pixels per metre of texture; 1 mm = 4 px keeps 1 cm letters crisp in a close-up
PX_PER_M = 4000

ARUCO_DICT = cv2.aruco.DICT_4X4_50


def _canvas(size_m: tuple[float, float], background) -> Image.Image:
    w = max(8, int(round(size_m[0] * PX_PER_M)))
    h = max(8, int(round(size_m[1] * PX_PER_M)))
    return Image.new("RGB", (w, h), background)


def text_image(
    text: str,
    size_m: tuple[float, float],
    *,
    ink=(20, 20, 20),
    paper=(245, 245, 240),
    fill: float = 0.8,
    mirror: bool = False,
) -> np.ndarray:
    """``text`` centred on a ``size_m`` (width, height in metres) patch, as large as fits ``fill`` of it.

    ``mirror`` pre-flips the image for a geom's *bottom* face, which MuJoCo maps
    with the same texture coordinates as the top face (so it reads mirrored
    from below unless flipped here).
    """
    img = _canvas(size_m, paper)
    draw = ImageDraw.Draw(img)
    size = img.height
    while size > 6:
        font = ImageFont.load_default(size=size)
        box = draw.multiline_textbbox((0, 0), text, font=font, align="center")
        if box[2] - box[0] <= fill * img.width and box[3] - box[1] <= fill * img.height:
            break
        size = int(size * 0.92)
    box = draw.multiline_textbbox((0, 0), text, font=font, align="center")
    x = (img.width - (box[2] - box[0])) / 2 - box[0]
    y = (img.height - (box[3] - box[1])) / 2 - box[1]
    draw.multiline_text((x, y), text, fill=ink, font=font, align="center")
    arr = np.asarray(img)
    return np.ascontiguousarray(arr[:, ::-1] if mirror else arr)


def aruco_image(marker_id: int, size_m: float, border_m: float) -> np.ndarray:
    """A printed ArUco marker (black square of ``size_m``) on white paper with a ``border_m`` margin."""
    side_px = int(round(size_m * PX_PER_M))
    marker = cv2.aruco.generateImageMarker(cv2.aruco.getPredefinedDictionary(ARUCO_DICT), marker_id, side_px)
    pad = int(round(border_m * PX_PER_M))
    sheet = np.full((side_px + 2 * pad, side_px + 2 * pad), 255, np.uint8)
    sheet[pad : pad + side_px, pad : pad + side_px] = marker
    return np.ascontiguousarray(np.repeat(sheet[:, :, None], 3, axis=2))


def paperclip_label(size_m: tuple[float, float]) -> np.ndarray:
    """The lid of a box of paper clips: a few drawn clips and the words PAPER CLIPS."""
    img = _canvas(size_m, (200, 40, 40))
    draw = ImageDraw.Draw(img)
    w, h = img.size
    for i in range(4):
        x0 = int(w * (0.08 + 0.1 * i))
        draw.rounded_rectangle([x0, int(h * 0.2), x0 + int(w * 0.06), int(h * 0.8)], radius=int(w * 0.03),
                               outline=(230, 230, 235), width=max(2, w // 120))
        draw.rounded_rectangle([x0 + int(w * 0.015), int(h * 0.3), x0 + int(w * 0.045), int(h * 0.7)],
                               radius=int(w * 0.015), outline=(230, 230, 235), width=max(2, w // 160))
    font = ImageFont.load_default(size=int(h * 0.28))
    draw.text((int(w * 0.5), int(h * 0.32)), "PAPER", fill=(255, 255, 255), font=font, anchor="lm")
    draw.text((int(w * 0.5), int(h * 0.68)), "CLIPS", fill=(255, 255, 255), font=font, anchor="lm")
    return np.asarray(img)


# ------------------------------------------------------------------ materials drawn in code
# Everything below is drawn from a fixed seed with NumPy and Pillow, so a texture is the same on every
# machine, and cached: a scene build after the first pays nothing for it.

def _noise(shape: tuple[int, int], cells: tuple[int, int], seed: int) -> np.ndarray:
    """Smooth value noise in [0, 1] of ``shape`` (h, w) from a ``cells`` (rows, cols) grid of random values."""
    rng = np.random.default_rng(seed)
    coarse = rng.random((cells[0] + 1, cells[1] + 1)).astype(np.float32)
    return cv2.resize(coarse, (shape[1], shape[0]), interpolation=cv2.INTER_CUBIC).clip(0, 1)


def _mix(a, b, t) -> np.ndarray:
    a, b = np.asarray(a, np.float32), np.asarray(b, np.float32)
    return a + (b - a) * np.asarray(t, np.float32)[..., None]


def _u8(img) -> np.ndarray:
    return np.ascontiguousarray(np.clip(img, 0, 255).astype(np.uint8))


#: table finishes: (name, light, dark, kind) — wood has planks and grain, laminate a fine speckle
TABLE_FINISHES = {
    "oak": ((201, 164, 116), (160, 118, 74), "wood"),
    "walnut": ((132, 92, 62), (86, 56, 36), "wood"),
    "birch": ((226, 204, 168), (196, 168, 128), "wood"),
    "white_laminate": ((232, 231, 226), (214, 212, 206), "laminate"),
    "grey_laminate": ((158, 160, 160), (138, 140, 141), "laminate"),
}


@functools.lru_cache(maxsize=8)
def table_top(finish: str, size: tuple[int, int] = (1024, 1024)) -> np.ndarray:
    """The table top's picture (rows along the table's y, columns along x): planks of grain, or laminate."""
    light, dark, kind = TABLE_FINISHES[finish]
    if size[0] > 512:  # drawn at half size and enlarged: the grain is soft, a scene build must stay fast
        small = table_top(finish, (size[0] // 2, size[1] // 2))
        return np.ascontiguousarray(cv2.resize(small, (size[1], size[0]), interpolation=cv2.INTER_LINEAR))
    h, w = size
    seed = sum(map(ord, finish))
    if kind == "laminate":
        speck = _noise((h, w), (h // 3, w // 3), seed)
        cloud = _noise((h, w), (6, 6), seed + 1)
        img = _mix(light, dark, 0.55 * cloud + 0.45 * speck ** 2)
        return _u8(img)
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    plank = h // 8  # planks run along the table's x: about 16 cm wide
    warp = _noise((h, w), (64, 3), seed) * 40.0 * h / 1024
    streak = _noise((h, w), (h // 10, 10), seed + 3)  # soft streaks, nothing a detector takes for an edge
    k = (np.arange(h) // plank)[:, None]  # each row's plank
    n = int(k.max()) + 1
    freq, phase, slope, tone = (rng.uniform(0.06, 0.11, n), rng.uniform(0, 100, n), rng.uniform(-1, 1, n),
                                rng.uniform(-0.12, 0.12, n))
    px = 1024 / h  # the grain's frequencies are given for a 1024-pixel table
    rings = 0.5 + 0.5 * np.sin((yy * px + warp * px + phase[k]) * freq[k] + 0.004 * xx * px * slope[k])
    t = 0.5 * rings ** 3 + 0.3 * streak + tone[k]
    img = _mix(light, dark, np.clip(t, 0, 1))
    img[(np.arange(h) % plank) < 1] *= 0.93  # the joint between planks (faint: a dark line beside the marker hides it)
    return _u8(img)


def painted_wood(rgb, size: tuple[int, int] = (128, 128), seed: int = 0) -> np.ndarray:
    """A painted wooden block's face: the paint's colour, a faint grain through it, darker worn edges."""
    return _painted(tuple(int(c) for c in rgb), size, seed)


@functools.lru_cache(maxsize=64)
def _painted(rgb, size, seed) -> np.ndarray:
    h, w = size
    grain = _noise((h, w), (h // 6, 3), seed + 11)
    img = _mix(rgb, np.asarray(rgb) * 0.9, grain * 0.6)
    yy, xx = np.mgrid[0:h, 0:w]
    edge = np.minimum(np.minimum(xx, w - 1 - xx), np.minimum(yy, h - 1 - yy)) / (0.06 * w)
    img *= (0.86 + 0.14 * np.clip(edge, 0, 1))[..., None]
    return _u8(img)


def paper(size_m: tuple[float, float], rgb=(248, 248, 244), seed: int = 0) -> np.ndarray:
    """Plain paper: its colour with a fibre noise too faint to read as marks."""
    w = max(8, int(round(size_m[0] * PX_PER_M / 4)))
    h = max(8, int(round(size_m[1] * PX_PER_M / 4)))
    n = _noise((h, w), (h // 2, w // 2), seed + 5)
    return _u8(_mix(rgb, np.asarray(rgb) * 0.975, n))


def _font(px: int):
    return ImageFont.load_default(size=max(6, int(px)))


def _fit_text(draw, text: str, box_w: float, box_h: float, bold: bool = False):
    size = int(box_h)
    while size > 6:
        font = _font(size)
        b = draw.textbbox((0, 0), text, font=font, stroke_width=1 if bold else 0)
        if b[2] - b[0] <= box_w and b[3] - b[1] <= box_h:
            return font
        size = int(size * 0.9)
    return _font(6)


def _text_at(draw, xy, text, font, fill, anchor="mm", bold=False):
    draw.text(xy, text, font=font, fill=fill, anchor=anchor, stroke_width=1 if bold else 0, stroke_fill=fill)


@functools.lru_cache(maxsize=16)
def paperclip_atlas(body_rgb=(200, 40, 40), size_m=(0.09, 0.04, 0.014)) -> np.ndarray:
    """A box of paper clips: the lid (top 70 % of the image: a window of clips, PAPER CLIPS, the count) and
    the printed side band (bottom 30 %)."""
    L, W, H = size_m
    w = int(L * PX_PER_M)
    h_top = int(W * PX_PER_M)
    h_side = int(H * PX_PER_M)
    img = Image.new("RGB", (w, h_top + h_side), tuple(body_rgb))
    d = ImageDraw.Draw(img)
    ink = (255, 255, 255) if sum(body_rgb) < 500 else (30, 30, 30)
    # the lid's window: silver clips on white
    win = [int(w * 0.05), int(h_top * 0.14), int(w * 0.45), int(h_top * 0.86)]
    d.rounded_rectangle(win, radius=8, fill=(236, 238, 240), outline=ink, width=3)
    rng = np.random.default_rng(3)
    for _ in range(9):
        cx = rng.uniform(win[0] + 25, win[2] - 25)
        cy = rng.uniform(win[1] + 18, win[3] - 18)
        ang = rng.uniform(0, 180)
        clip = Image.new("RGBA", (70, 26), (0, 0, 0, 0))
        cd = ImageDraw.Draw(clip)
        cd.rounded_rectangle([2, 2, 67, 23], radius=10, outline=(120, 124, 132), width=3)
        cd.rounded_rectangle([10, 7, 55, 18], radius=5, outline=(150, 154, 160), width=3)
        clip = clip.rotate(ang, expand=True, resample=Image.BICUBIC)
        img.paste(clip, (int(cx - clip.width / 2), int(cy - clip.height / 2)), clip)
    f = _fit_text(d, "PAPER", w * 0.46, h_top * 0.3, bold=True)
    _text_at(d, (int(w * 0.73), int(h_top * 0.3)), "PAPER", f, ink, bold=True)
    _text_at(d, (int(w * 0.73), int(h_top * 0.6)), "CLIPS", f, ink, bold=True)
    small = _fit_text(d, "100 pcs  28 mm", w * 0.44, h_top * 0.13)
    _text_at(d, (int(w * 0.73), int(h_top * 0.84)), "100 pcs  28 mm", small, ink)
    # the side band
    d.rectangle([0, h_top, w, h_top + h_side], fill=tuple(int(c * 0.85) for c in body_rgb))
    fs = _fit_text(d, "PAPER CLIPS - 100", w * 0.8, h_side * 0.55, bold=True)
    _text_at(d, (w // 2, h_top + h_side // 2), "PAPER CLIPS - 100", fs, ink, bold=True)
    return np.asarray(img)


@functools.lru_cache(maxsize=16)
def eraser_sleeve(brand: str, band_rgb=(30, 60, 140), size=(600, 400)) -> np.ndarray:
    """The paper sleeve round a whiteboard eraser, unrolled: side (top quarter), top (middle half), side."""
    w, h = size
    img = Image.new("RGB", size, (244, 244, 240))
    d = ImageDraw.Draw(img)
    q = h // 4
    for y0 in (0, 3 * q):  # the sides: a coloured band with the brand
        d.rectangle([0, y0, w, y0 + q], fill=tuple(band_rgb))
        f = _fit_text(d, brand.upper(), w * 0.7, q * 0.6, bold=True)
        _text_at(d, (w // 2, y0 + q // 2), brand.upper(), f, (250, 250, 250), bold=True)
    d.rectangle([0, q, w, q + 10], fill=tuple(band_rgb))
    d.rectangle([0, 3 * q - 10, w, 3 * q], fill=tuple(band_rgb))
    f = _fit_text(d, brand, w * 0.8, q * 0.75, bold=True)
    _text_at(d, (w // 2, int(q * 1.75)), brand, f, tuple(band_rgb), bold=True)
    f2 = _fit_text(d, "WHITEBOARD ERASER", w * 0.85, q * 0.34)
    _text_at(d, (w // 2, int(q * 2.5)), "WHITEBOARD ERASER", f2, (40, 40, 40))
    return np.asarray(img)


@functools.lru_cache(maxsize=16)
def tin_label(text: str, rgb=(30, 90, 60), size=(1024, 160)) -> np.ndarray:
    """The band printed round a tin's side: the colour, two thin rules, the brand repeated twice round."""
    w, h = size
    img = Image.new("RGB", size, tuple(rgb))
    d = ImageDraw.Draw(img)
    gold = (222, 190, 90)
    d.rectangle([0, 8, w, 14], fill=gold)
    d.rectangle([0, h - 14, w, h - 8], fill=gold)
    f = _fit_text(d, text, w * 0.36, h * 0.5, bold=True)
    for cx in (w * 0.25, w * 0.75):
        _text_at(d, (int(cx), h // 2), text, f, (250, 246, 230), bold=True)
    return np.asarray(img)


@functools.lru_cache(maxsize=16)
def tin_lid(text: str, rgb=(30, 90, 60), metal=(196, 198, 204), size: int = 320) -> np.ndarray:
    """A tin's lid from above: brushed metal, pressed rings, and a round printed sticker with the brand."""
    yy, xx = np.mgrid[0:size, 0:size].astype(np.float32)
    r = np.hypot(xx - size / 2, yy - size / 2) / (size / 2)
    brushed = _noise((size, size), (size // 2, 6), 17)
    img = _mix(metal, np.asarray(metal) * 0.9, brushed * 0.7)
    for ring, shade in ((0.93, 0.72), (0.86, 1.12), (0.80, 0.8)):
        band = np.abs(r - ring) < 0.018
        img[band] *= shade
    pil = Image.fromarray(_u8(img))
    d = ImageDraw.Draw(pil)
    s = size * 0.3
    d.ellipse([size / 2 - s, size / 2 - s, size / 2 + s, size / 2 + s], fill=tuple(rgb))
    f = _fit_text(d, text, 1.5 * s, 0.45 * s, bold=True)
    _text_at(d, (size // 2, size // 2), text, f, (250, 246, 230), bold=True)
    return np.asarray(pil)


@functools.lru_cache(maxsize=4)
def strawberry_skin(size=(384, 192)) -> np.ndarray:
    """A strawberry's skin unrolled (u round, v from the tip to the calyx): deep red, small yellow seeds in
    darker pits, scattered on a staggered grid, paler towards the shoulder."""
    w, h = size
    v = np.linspace(0, 1, h)[:, None]
    base = _mix((160, 12, 24), (214, 30, 38), np.clip(v * 1.3, 0, 1) * np.ones((1, w)))
    shoulder = np.clip((v - 0.88) / 0.12, 0, 1) * np.ones((1, w))
    base = _mix(base, (230, 120, 100), shoulder)
    spots = _noise((h, w), (12, 20), 23)
    base *= (0.9 + 0.16 * spots)[..., None]
    img = Image.fromarray(_u8(base))
    d = ImageDraw.Draw(img)
    rng = np.random.default_rng(29)
    rows = 16
    for i in range(rows):
        y = (i + 0.6) / rows * h * 0.88
        n = 22
        for j in range(n):
            x = (j + 0.5 * (i % 2) + rng.uniform(-0.15, 0.15)) / n * w
            yy = y + rng.uniform(-1.5, 1.5)
            d.ellipse([x - 3.2, yy - 2.6, x + 3.2, yy + 2.6], fill=(130, 8, 20))  # the pit
            d.ellipse([x - 1.4, yy - 1.9, x + 1.4, yy + 0.9], fill=(232, 206, 96))  # the seed
    return np.asarray(img)


@functools.lru_cache(maxsize=16)
def pen_drive_top(label: str, body_rgb=(30, 40, 120), size=(330, 160)) -> np.ndarray:
    """A pen drive's plastic body from above: its colour, a glossy strip, the capacity printed."""
    w, h = size
    img = Image.new("RGB", size, tuple(body_rgb))
    d = ImageDraw.Draw(img)
    light = tuple(min(255, int(c * 1.35 + 30)) for c in body_rgb)
    d.rounded_rectangle([int(w * 0.3), int(h * 0.22), int(w * 0.9), int(h * 0.78)], radius=10, fill=light)
    ink = (20, 20, 20) if sum(light) > 380 else (250, 250, 250)
    f = _fit_text(d, label, w * 0.55, h * 0.42, bold=True)
    _text_at(d, (int(w * 0.6), h // 2), label, f, ink, bold=True)
    return np.asarray(img)


@functools.lru_cache(maxsize=2)
def usb_plug(size=(256, 256)) -> np.ndarray:
    """A USB-A plug's metal shell: the top (upper half: two square holes) and the open end (lower half: the
    dark mouth with the plastic tongue)."""
    w, h = size
    img = Image.new("RGB", size, (182, 184, 190))
    d = ImageDraw.Draw(img)
    half = h // 2
    for x0 in (0.25, 0.6):
        d.rectangle([int(w * x0), int(half * 0.35), int(w * (x0 + 0.15)), int(half * 0.65)], fill=(40, 40, 44))
    d.rectangle([int(w * 0.08), half + int(half * 0.12), int(w * 0.92), h - int(half * 0.12)], fill=(25, 25, 28))
    d.rectangle([int(w * 0.12), half + int(half * 0.2), int(w * 0.88), half + int(half * 0.5)], fill=(235, 235, 230))
    return np.asarray(img)


@functools.lru_cache(maxsize=16)
def book_atlas(title: str, author: str, cover_rgb=(110, 70, 40), size=(512, 512)) -> np.ndarray:
    """A hardback: the front cover (top 60 %: title, author, a gilt frame), the page edges (next 25 %:
    fine lines), the spine (last 15 %: the title along it)."""
    w, h = size
    hc, hp = int(h * 0.6), int(h * 0.25)
    img = Image.new("RGB", size, tuple(cover_rgb))
    d = ImageDraw.Draw(img)
    gold = (226, 196, 110)
    d.rectangle([18, 18, w - 18, hc - 18], outline=gold, width=5)
    d.rectangle([32, 32, w - 32, hc - 32], outline=gold, width=2)
    f = _fit_text(d, title, w * 0.78, hc * 0.22, bold=True)
    _text_at(d, (w // 2, int(hc * 0.38)), title, f, gold, bold=True)
    f2 = _fit_text(d, author, w * 0.6, hc * 0.11)
    _text_at(d, (w // 2, int(hc * 0.72)), author, f2, gold)
    # page edges: cream with fine grey lines along the pages
    pages = np.full((hp, w, 3), (236, 230, 212), np.float32)
    lines = _noise((hp, w), (hp // 2, 3), 31)
    pages *= (0.9 + 0.1 * lines)[..., None]
    img.paste(Image.fromarray(_u8(pages)), (0, hc))
    d.rectangle([0, hc + hp, w, h], fill=tuple(int(c * 0.85) for c in cover_rgb))
    fs = _fit_text(d, title.upper(), w * 0.7, (h - hc - hp) * 0.6, bold=True)
    _text_at(d, (w // 2, hc + hp + (h - hc - hp) // 2), title.upper(), fs, gold, bold=True)
    return np.asarray(img)


@functools.lru_cache(maxsize=4)
def cardboard(size=(512, 512), seed: int = 0, printed: bool = True) -> np.ndarray:
    """Kraft cardboard: the brown with faint flutes showing through, a shipping label and an arrow mark on
    the upper half (a wall's outside); the lower half plain (inside, edges, flaps)."""
    w, h = size
    flutes = 0.5 + 0.5 * np.sin(np.arange(w) * 2 * np.pi / 9.0)[None, :] * np.ones((h, 1))
    n = _noise((h, w), (h // 3, w // 3), seed + 41)
    img = _mix((196, 152, 100), (170, 126, 80), 0.25 * flutes + 0.6 * n)
    pil = Image.fromarray(_u8(img))
    d = ImageDraw.Draw(pil)
    if printed:
        d.rectangle([int(w * 0.08), int(h * 0.06), int(w * 0.42), int(h * 0.36)], fill=(246, 246, 242))
        for k in range(4):
            y = int(h * (0.11 + 0.06 * k))
            d.rectangle([int(w * 0.11), y, int(w * (0.39 - 0.05 * (k % 2))), y + 6], fill=(60, 60, 60))
        ink = (50, 40, 35)
        for x in (0.62, 0.78):
            cx = int(w * x)
            d.polygon([(cx, int(h * 0.08)), (cx - 22, int(h * 0.2)), (cx + 22, int(h * 0.2))], fill=ink)
            d.rectangle([cx - 8, int(h * 0.2), cx + 8, int(h * 0.34)], fill=ink)
        d.rectangle([int(w * 0.56), int(h * 0.37), int(w * 0.84), int(h * 0.39)], fill=ink)
    return np.asarray(pil)


@functools.lru_cache(maxsize=1)
def corrugated_edge(size=(512, 32)) -> np.ndarray:
    """The cut edge of corrugated board: two liners and the wavy flute between them."""
    w, h = size
    img = np.full((h, w, 3), (180, 138, 90), np.float32)
    img[: h // 5] = (200, 158, 108)
    img[-h // 5 :] = (200, 158, 108)
    x = np.arange(w)
    wave = (h / 2 + (h * 0.28) * np.sin(x * 2 * np.pi / 14)).astype(int)
    for xi, yi in zip(x, wave):
        img[max(0, yi - 2) : yi + 2, xi] = (150, 110, 70)
    for xi in range(0, w, 7):  # the hollow flutes read darker
        img[h // 5 : -h // 5, xi : xi + 2] *= 0.7
    return _u8(img)


@functools.lru_cache(maxsize=16)
def sticky_atlas(rgb=(252, 232, 110), size=(256, 256)) -> np.ndarray:
    """A pad of sticky notes: the top sheet (upper 80 %: its colour and a pencilled doodle) and the stacked
    edges (lower 20 %: a line per few sheets)."""
    w, h = size
    top = int(h * 0.8)
    img = Image.new("RGB", size, tuple(rgb))
    d = ImageDraw.Draw(img)
    ink = (70, 70, 90)
    rng = np.random.default_rng(sum(rgb))
    for k in range(3):  # squiggles, not words: nothing to read
        y = int(top * (0.3 + 0.18 * k))
        pts = [(int(w * (0.15 + 0.06 * i)), y + int(rng.uniform(-6, 6))) for i in range(int(rng.integers(6, 12)))]
        d.line(pts, fill=ink, width=3)
    d.rectangle([0, 0, w, int(top * 0.12)], fill=tuple(int(c * 0.94) for c in rgb))  # the glue strip
    edge = np.full((h - top, w, 3), rgb, np.float32)
    for yi in range(0, h - top, 3):
        edge[yi] *= 0.82
    img.paste(Image.fromarray(_u8(edge)), (0, top))
    return np.asarray(img)


@functools.lru_cache(maxsize=8)
def coin_face(value: str, metal=(200, 170, 90), size: int = 160) -> np.ndarray:
    """A coin's face: the metal, a raised rim ring, a ring of dots and the value in the middle."""
    yy, xx = np.mgrid[0:size, 0:size].astype(np.float32)
    r = np.hypot(xx - size / 2, yy - size / 2) / (size / 2)
    img = np.ones((size, size, 3), np.float32) * np.asarray(metal, np.float32)
    img[(r > 0.86) & (r < 0.94)] *= 1.18
    img[(r > 0.80) & (r < 0.86)] *= 0.78
    pil = Image.fromarray(_u8(img))
    d = ImageDraw.Draw(pil)
    for k in range(12):
        a = 2 * np.pi * k / 12
        cx, cy = size / 2 + 0.68 * size / 2 * np.cos(a), size / 2 + 0.68 * size / 2 * np.sin(a)
        d.ellipse([cx - 3, cy - 3, cx + 3, cy + 3], fill=tuple(int(c * 0.7) for c in metal))
    f = _fit_text(d, value, size * 0.5, size * 0.45, bold=True)
    _text_at(d, (size // 2, size // 2), value, f, tuple(int(c * 0.62) for c in metal), bold=True)
    return np.asarray(pil)


@functools.lru_cache(maxsize=16)
def pencil_paint(rgb=(240, 190, 30), text="HB", size=(192, 512)) -> np.ndarray:
    """A pencil's painted body unrolled (u round its six faces, v along it): the paint and, on the face
    that lies up, the grade and a brand stamped in dark foil."""
    w, h = size
    img = Image.new("RGB", size, tuple(rgb))
    d = ImageDraw.Draw(img)
    for k in range(7):  # the six facet edges catch the light differently
        x = int(k * w / 6)
        d.line([(x, 0), (x, h)], fill=tuple(int(c * 0.8) for c in rgb), width=2)
    stamp = Image.new("RGBA", (int(h * 0.5), int(w / 6 * 0.9)), (0, 0, 0, 0))
    sd = ImageDraw.Draw(stamp)
    f = _fit_text(sd, f"{text}  No.2", stamp.width, stamp.height * 0.8, bold=True)
    ink = (30, 30, 30) if sum(rgb) > 300 else (230, 200, 90)
    _text_at(sd, (stamp.width // 2, stamp.height // 2), f"{text}  No.2", f, ink + (255,), bold=True)
    stamp = stamp.rotate(90, expand=True)
    img.paste(stamp, (int(w / 2 - stamp.width / 2), int(h * 0.3)), stamp)
    return np.asarray(img)


@functools.lru_cache(maxsize=16)
def mug_print(rgb=(40, 90, 160), pattern: int = 0, size=(512, 160)) -> np.ndarray:
    """A mug's outside unrolled: its glaze with stripes or dots round it."""
    w, h = size
    img = Image.new("RGB", size, tuple(rgb))
    d = ImageDraw.Draw(img)
    accent = (245, 245, 240) if sum(rgb) < 450 else (60, 60, 70)
    if pattern == 0:
        for y in (0.3, 0.42):
            d.rectangle([0, int(h * y), w, int(h * y) + 6], fill=accent)
    elif pattern == 1:
        for i in range(16):
            for j in range(3):
                cx, cy = (i + 0.5 * (j % 2)) * w / 16, h * (0.3 + 0.2 * j)
                d.ellipse([cx - 7, cy - 7, cx + 7, cy + 7], fill=accent)
    return np.asarray(img)

"""Write what a scene looks like to disk: the images and ``scene.json`` of ``zsip render``."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
from PIL import Image

from zsip.perception.enhanced import MODES, annotate
from zsip.perception.segment import ObjectInfo
from zsip.perception.sidecar import save_overlay
from zsip.sim.files import json_default, prepare_dir
from zsip.sim.world import describe
from zsip.tasks.base import Scene
from zsip.tasks.visibility import goal_visibility
from zsip.types import Frame


def depth_colour(depth: np.ndarray, near: float | None = None, far: float | None = None) -> np.ndarray:
    """Depth in metres as a colour image (turbo colour map, near = red); the range is printed nowhere, so fixed."""
    finite = depth[np.isfinite(depth)]
    near = float(np.percentile(finite, 1)) if near is None else near
    far = float(np.percentile(finite, 99)) if far is None else far
    scaled = np.clip((depth - near) / max(far - near, 1e-6), 0, 1)
    bgr = cv2.applyColorMap(((1 - scaled) * 255).astype(np.uint8), cv2.COLORMAP_TURBO)
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def seg_colour(frame: Frame) -> np.ndarray:
    """Segmentation as a colour image: one stable colour per label, background black."""
    rng = np.random.default_rng(7)
    palette = rng.integers(60, 256, size=(len(frame.labels), 3)).astype(np.uint8)
    palette[0] = 0
    return palette[frame.seg]


def contact_sheet(world, tile=(320, 240), columns: int = 2, azimuths=(25.0, 205.0)) -> np.ndarray:
    """Every object of the scene alone on the table, zoomed in (:meth:`World.render_alone`), one captioned
    card each (its name and the phrase it is named by): how a person checks that each object looks like
    what it is (``objects.png`` of ``zsip render``). A card shows the object from two sides (``azimuths``),
    so what makes it recognisable (a cup's handle, a strawberry's calyx, a book's spine) is in one of them
    whichever way the seed turned it."""
    from PIL import ImageDraw, ImageFont

    tiles = []
    font = ImageFont.load_default(size=15)
    for name, spec in world.objects.items():
        if spec.static and spec.height < 0.002 and not any(p.label for p in spec.parts):
            continue
        card = Image.new("RGB", (tile[0] * len(azimuths), tile[1] + 24), (250, 250, 250))
        for k, az in enumerate(azimuths):
            img = Image.fromarray(world.render_alone(name, azimuth_deg=az)).resize(tile, Image.LANCZOS)
            card.paste(img, (k * tile[0], 0))
        d = ImageDraw.Draw(card)
        d.text((6, tile[1] + 4), f"{name}: {spec.description.split(',')[0]}", fill=(20, 20, 20), font=font)
        tiles.append(np.asarray(card))
    if not tiles:
        return np.full((tile[1] + 24, tile[0] * len(azimuths), 3), 250, np.uint8)
    blank = np.full_like(tiles[0], 250)
    rows = [tiles[i:i + columns] + [blank] * (columns - len(tiles[i:i + columns])) for i in range(0, len(tiles), columns)]
    return np.concatenate([np.concatenate(r, 1) for r in rows], 0)


def write_snapshot(scene: Scene, out: Path) -> list[Path]:
    """cam1 RGB, depth (PNG + .npy), segmentation (PNG + .npy of label ids), cam2 RGB, the Enhanced
    Observation of each mode, ``objects.png`` (:func:`contact_sheet`) and scene.json of the scene as it
    is now."""
    out = prepare_dir(out)
    world = scene.world
    cam1 = world.render("cam1")
    cam2 = world.render("cam2", depth=False)
    files = {
        "cam1_rgb.png": cam1.rgb,
        "cam1_depth.png": depth_colour(cam1.depth),
        "cam1_seg.png": seg_colour(cam1),
        "cam2_rgb.png": cam2.rgb,
        "objects.png": contact_sheet(world),
    }
    written = []
    for name, img in files.items():
        Image.fromarray(img).save(out / name)
        written.append(out / name)
    np.save(out / "cam1_depth.npy", cam1.depth)
    np.save(out / "cam1_seg.npy", cam1.seg.astype(np.int16))
    written += [out / "cam1_depth.npy", out / "cam1_seg.npy"]
    written += write_enhanced(scene, cam1, out)
    task = scene.task
    info = {
        "task": task.id,
        "title": task.title,
        "category": task.category,
        "query": task.query,
        "seed": scene.seed,
        "facts": scene.info,
        "look": world.look.to_dict(),
        "answer": _accepted(scene),
        "annotation": scene.annotation.to_dict(),
        **describe(world),
    }
    for name, spec in world.objects.items():  # what the segmenter grounds descriptors with
        info["objects"][name]["colour"] = ObjectInfo.from_spec(spec).colour
    if task.goal is not None:
        frame = cam1 if task.goal.camera == "cam1" else cam2
        info["goal"] = {"label": task.goal.label, "camera": task.goal.camera,
                        "visibility": goal_visibility(world, scene.goal, frame).to_dict()}
    (out / "scene.json").write_text(json.dumps(info, indent=2, default=json_default))
    written.append(out / "scene.json")
    return written


def write_enhanced(scene: Scene, frame: Frame, out: Path) -> list[Path]:
    """The Enhanced Observation of each mode on cam1's image, for the object the expert moves first
    (or, for a camera move, the one that hides the goal)."""
    target = getattr(scene.annotation.steps[0], "object", None)
    if target is None and scene.task.goal is not None and scene.task.goal.occluders:
        target = scene.task.goal.occluders[0]
    mask = frame.mask(target) if target else None
    mask = mask if mask is not None and mask.sum() >= 12 else None
    written = []
    for mode in MODES:
        if mode in ("push", "grasp") and mask is None:
            continue
        try:
            eo = annotate(frame.rgb, mode, mask=mask, camera=frame.camera, depth=frame.depth)
        except ValueError:  # e.g. the marker hidden by the arm: nothing to draw in that mode
            continue
        written += save_overlay(out / f"cam1_eo_{mode}.png", eo.image)  # the PNG and its .labels.json
    return written


def _accepted(scene: Scene) -> list[str] | None:
    """The accepted answers, or None for a task judged on the final state (Task V)."""
    return None if scene.task.judged_on == "state" else list(scene.answer.accepted)

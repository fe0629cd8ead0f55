"""Files beside an image: reading an image's mask, camera and depth for ``zsip annotate``, and writing an
overlay's label list beside its PNG.

Every overlay PNG gets ``NAME.labels.json`` beside ``NAME.png``
(:func:`write_labels_for`): the list of labels it drew,
``[{"text", "mark_px": [x, y], "box_px": [x0, y0, x1, y1], "kind", "mark_box_px", "leader"}]``
(:mod:`zsip.perception.overlay`), so a reader or a check can find each label
and the mark it belongs to.

A folder written by ``zsip render`` holds, beside ``cam1_rgb.png``, the
camera (``scene.json``), depth (``cam1_depth.npy``) and segmentation
(``cam1_seg.npy`` with the labels in ``scene.json``), so annotating it by
object name uses the simulator segmenter. Any other image (a real photo)
takes ``--mask`` or Grounded-SAM for ``--object``, and ``--camera`` (a JSON
file with ``fx``, ``fy``, ``cx``, ``cy``) for the grid modes.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image

from zsip.errors import ZsipError
from zsip.perception.overlay import labels_json, labels_of
from zsip.types import CameraInfo, Frame


def labels_path(png: Path) -> Path:
    """Where the label list of ``png`` lies: ``NAME.labels.json`` beside ``NAME.png``."""
    png = Path(png)
    return png.with_name(f"{png.stem}.labels.json")


def write_labels_for(png: Path, image) -> Path | None:
    """Write beside ``png`` the labels drawn on ``image`` (an overlay's result); None for an image with no overlay."""
    labels = labels_of(image)
    if labels is None:
        return None
    path = labels_path(png)
    path.write_text(json.dumps(labels_json(labels), indent=1))
    return path


def read_labels(png: Path) -> list[dict]:
    """The label list written beside ``png`` (``[]`` when there is none)."""
    path = labels_path(png)
    return json.loads(path.read_text()) if path.is_file() else []


def save_overlay(png: Path, image) -> list[Path]:
    """Save ``image`` as ``png`` and, when it is an overlay, its label list beside it; the paths written."""
    Image.fromarray(np.asarray(image)).save(png)
    side = write_labels_for(png, image)
    return [Path(png)] + ([side] if side else [])


@dataclass
class ImageInput:
    rgb: np.ndarray
    camera: CameraInfo | None = None
    depth: np.ndarray | None = None
    frame: Frame | None = None  # with the simulator's segmentation, when the image came from `zsip render`
    objects: dict | None = None  # scene.json's objects (descriptions, colours)


def load_rgb(path: Path) -> np.ndarray:
    try:
        img = Image.open(path)
    except (OSError, ValueError) as exc:
        raise ZsipError(f"cannot read image {path}: {exc}; give a PNG or JPEG file") from exc
    return np.asarray(img.convert("RGB"))


def load_mask(path: Path, shape) -> np.ndarray:
    try:
        img = np.asarray(Image.open(path).convert("L"))
    except (OSError, ValueError) as exc:
        raise ZsipError(f"cannot read mask {path}: {exc}; give a PNG whose object pixels are white") from exc
    if img.shape != tuple(shape[:2]):
        raise ZsipError(f"mask {path} is {img.shape[1]}x{img.shape[0]} but the image is {shape[1]}x{shape[0]}")
    return img > 127


def camera_from_json(path: Path, width: int, height: int) -> CameraInfo:
    try:
        data = json.loads(Path(path).read_text())
        K = np.array([[data["fx"], 0, data["cx"]], [0, data["fy"], data["cy"]], [0, 0, 1.0]], float)
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ZsipError(f"cannot read camera file {path}: {exc}; it must be JSON with fx, fy, cx, cy "
                        "(and optionally T_base_cam, a 4x4 list)") from exc
    T = np.array(data.get("T_base_cam", np.eye(4).tolist()), float)
    return CameraInfo("camera", width, height, K, T)


def load_image_input(image: Path, camera_file: Path | None = None) -> ImageInput:
    """The image and whatever of camera, depth and segmentation lies beside it (or was given)."""
    rgb = load_rgb(image)
    h, w = rgb.shape[:2]
    folder = Path(image).parent
    scene_file = folder / "scene.json"
    out = ImageInput(rgb)
    if camera_file is not None:
        out.camera = camera_from_json(camera_file, w, h)
    if scene_file.is_file() and Path(image).name == "cam1_rgb.png":
        scene = json.loads(scene_file.read_text())
        cam = scene["cameras"]["cam1"]
        if out.camera is None:
            out.camera = CameraInfo("cam1", cam["width"], cam["height"], np.array(cam["K"]), np.array(cam["T_base_cam"]))
        if (folder / "cam1_depth.npy").is_file():
            out.depth = np.load(folder / "cam1_depth.npy")
        if (folder / "cam1_seg.npy").is_file():
            seg = np.load(folder / "cam1_seg.npy").astype(np.int32)
            out.frame = Frame(rgb, out.depth, seg, scene["labels"], out.camera)
            out.objects = scene["objects"]
    return out

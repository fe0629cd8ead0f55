"""Annotated images and `zsip annotate`, on a rendered scene and on a plain image."""

import json
import subprocess
import sys

import numpy as np
from PIL import Image

from tests.perception.shapes import rectangle
from zsip.perception.enhanced import annotate
from zsip.perception.overlay import LabelPlacer
from zsip.tasks import build_scene


def zsip(*args):
    return subprocess.run([sys.executable, "-m", "zsip.cli", *args], capture_output=True, text=True, timeout=300)


def test_each_mode_draws_and_keeps_its_choices():
    scene = build_scene("task1", 1)
    frame = scene.world.render("cam1")
    mask = frame.mask("eraser")
    for mode, options in (("push", [f"P{i}" for i in range(1, 7)]), ("grasp", [f"P{i}" for i in range(1, 6)]),
                          ("grid", []), ("cube", [])):
        eo = annotate(frame.rgb, mode, mask=mask, camera=frame.camera, depth=frame.depth)
        assert eo.options() == options
        changed = np.any(eo.image != frame.rgb, axis=2)
        assert changed.mean() > 0.002, mode
        if mode in ("grid", "cube"):
            assert eo.grid is not None


def test_labels_never_overlap():
    placer = LabelPlacer((480, 640), None)
    boxes = [placer.place((320 + 3 * i, 240), (30, 14)) for i in range(12)]
    rects = [(x, y, x + 30, y + 14) for x, y in boxes]
    for i, a in enumerate(rects):
        for b in rects[i + 1:]:
            assert a[2] <= b[0] or b[2] <= a[0] or a[3] <= b[1] or b[3] <= a[1]


def test_annotate_cli_on_a_rendered_scene_and_on_a_photo(tmp_path):
    out = zsip("render", "task3", "--seed", "1", "--out", str(tmp_path / "scene"))
    assert out.returncode == 0, out.stderr
    for mode in ("push", "grasp", "grid", "cube"):
        assert (tmp_path / "scene" / f"cam1_eo_{mode}.png").is_file()
        labels = json.loads((tmp_path / "scene" / f"cam1_eo_{mode}.labels.json").read_text())  # what it drew
        assert labels and all({"text", "mark_px", "box_px"} <= set(lb) for lb in labels)
    img = tmp_path / "scene" / "cam1_rgb.png"
    res = zsip("annotate", str(img), "--object", "the lego structure", "--mode", "push", "--out",
               str(tmp_path / "push.png"))
    assert res.returncode == 0, res.stderr
    assert "lego_blocks" in res.stdout and "P6" in res.stdout
    assert np.asarray(Image.open(tmp_path / "push.png")).shape == (480, 640, 3)
    drawn = json.loads((tmp_path / "push.labels.json").read_text())
    assert sorted(lb["text"] for lb in drawn) == sorted([f"P{i}" for i in range(1, 7)] + [f"D{i}" for i in range(1, 7)])
    # a plain photo: a mask works, the grid needs a camera
    photo = np.full((200, 240, 3), 180, np.uint8)
    Image.fromarray(photo).save(tmp_path / "photo.png")
    Image.fromarray((rectangle(120, 100, 70, 30, 25) * 255).astype(np.uint8)).save(tmp_path / "mask.png")
    res = zsip("annotate", str(tmp_path / "photo.png"), "--mask", str(tmp_path / "mask.png"), "--mode", "grasp",
               "--out", str(tmp_path / "grasp.png"))
    assert res.returncode == 0, res.stderr
    res = zsip("annotate", str(tmp_path / "photo.png"), "--mode", "grid", "--out", str(tmp_path / "g.png"))
    assert res.returncode == 2 and "--camera" in res.stderr
    (tmp_path / "cam.json").write_text(json.dumps({"fx": 300, "fy": 300, "cx": 120, "cy": 100}))
    res = zsip("annotate", str(tmp_path / "photo.png"), "--mode", "grid", "--camera", str(tmp_path / "cam.json"),
               "--out", str(tmp_path / "g.png"))
    assert res.returncode == 2 and "marker" in res.stderr and "Traceback" not in res.stderr
    res = zsip("annotate", str(tmp_path / "photo.png"), "--mode", "spiral", "--out", str(tmp_path / "g.png"))
    assert res.returncode == 2 and "modes: push, grasp, grid, cube" in res.stderr

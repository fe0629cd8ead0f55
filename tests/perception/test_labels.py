"""Labels a reader can attach to their marks: no overlaps, leaders, plates, sizes, the list beside each PNG, OCR."""

import json

import numpy as np
import pytest
from PIL import Image

from zsip.baselines import moka, pivot
from zsip.perception import overlay
from zsip.perception.enhanced import annotate
from zsip.perception.legibility import layout_problems, outline_raster, overlapping_pairs, read_labels
from zsip.perception.overlay import cap_px, font_for_cap, labels_of, plate
from zsip.perception.sidecar import labels_path, save_overlay
from zsip.perception.sidecar import read_labels as read_sidecar
from zsip.tasks import build_scene

RENDERS = (("task1", 1, "eraser"), ("task3", 0, "lego_blocks"), ("task7", 0, "eraser"))


@pytest.fixture(scope="module")
def renders():
    out = []
    for tid, seed, target in RENDERS:
        frame = build_scene(tid, seed).world.render("cam1")
        out.append((tid, frame, frame.mask(target)))
    return out


def arrows(frame, mask, n=8, seed=0):
    """PIVOT's first-round arrows round the target (its sampler keeps their numbered circles apart)."""
    ys, xs = np.nonzero(mask)
    first = pivot.AroundTarget(np.array([xs.mean(), ys.mean()]), 60.0, 110.0)
    return pivot.sample(np.random.default_rng(seed), first, n, frame.rgb.shape, 24.0)


def bunched(mask, n=8):
    """Keypoints bunched within a few pixels of each other: too close for every label to sit beside its own."""
    from zsip.perception.keypoints import Keypoint

    ys, xs = np.nonzero(mask)
    c = np.array([xs.mean(), ys.mean()])
    return [Keypoint(i + 1, tuple(c + 6 * np.array([np.cos(a), np.sin(a)])), "boundary")
            for i, a in enumerate(np.linspace(0, 2 * np.pi, n, endpoint=False))]


def every_overlay(frame, mask):
    yield "push", annotate(frame.rgb, "push", mask=mask, camera=frame.camera, depth=frame.depth).image, mask, 12
    yield "grasp", annotate(frame.rgb, "grasp", mask=mask).image, mask, 5
    for mode in ("grid", "cube"):
        try:  # the grid needs the marker in view (an object may hide it in some variations)
            image = annotate(frame.rgb, mode, mask=mask if mode == "grid" else None, camera=frame.camera).image
        except ValueError:
            continue
        yield mode, image, mask if mode == "grid" else None, None
    yield "moka", moka.mark(frame.rgb, mask, grasped=True).image, mask, 31
    # PIVOT's numbered circles lie over the target as the original's do: no outline to keep clear of
    yield "pivot arrows", pivot.draw_candidates(frame.rgb, arrows(frame, mask)), None, 8
    ys, xs = np.nonzero(mask)
    first = pivot.Gaussian(np.array([xs.mean(), ys.mean()]), np.full(2, 40.0))
    pts = pivot.sample(np.random.default_rng(1), first, 8, frame.rgb.shape, 24.0)
    yield "pivot points", pivot.draw_candidates(frame.rgb, pts), None, 8


def test_no_label_overlaps_a_label_a_mark_or_the_outline(renders):
    seen = set()
    for tid, frame, mask in renders:
        for name, image, target, expected in every_overlay(frame, mask):
            seen.add(name)
            labels = labels_of(image)
            assert labels, (tid, name)
            if expected is not None:  # every required label is drawn
                assert len(labels) == expected, (tid, name, len(labels))
            else:  # grid vertex labels may be left out where there is no room, but most are drawn
                assert len(labels) >= 10, (tid, name, len(labels))
            assert layout_problems(labels, outline_raster(target) if target is not None else None) == [], (tid, name)
            h, w = image.shape[:2]
            for lb in labels:
                x0, y0, x1, y1 = lb.box_px
                assert 0 <= x0 < x1 <= w and 0 <= y0 < y1 <= h, (tid, name, lb)
    assert {"push", "grasp", "grid", "cube", "moka", "pivot arrows", "pivot points"} <= seen


def test_a_moved_label_keeps_a_leader_and_a_near_one_needs_none(renders):
    _, frame, mask = renders[2]
    image = overlay.draw_keypoints(frame.rgb, bunched(mask), mask)
    labels = labels_of(image)
    cap = cap_px(image.shape[0])
    moved = 0
    for lb in labels:
        x0, y0, x1, y1 = lb.box_px
        mx, my = lb.mark_px
        gap = np.hypot(max(x0 - mx, 0, mx - x1), max(y0 - my, 0, my - y1))
        if gap > 2.5 * cap:
            assert lb.leader, lb
            moved += 1
    assert moved >= 1  # the bunched keypoints are too close for every label to sit beside its own
    # the leader is drawn: pixels just outside the box towards the mark changed
    lb = next(lb for lb in labels if lb.leader)
    x0, y0, x1, y1 = lb.box_px
    end = np.array([min(max(lb.mark_px[0], x0), x1 - 1), min(max(lb.mark_px[1], y0), y1 - 1)])
    step = (np.asarray(lb.mark_px) - end) / max(np.linalg.norm(np.asarray(lb.mark_px) - end), 1e-9)
    px, py = np.round(end + 4 * step).astype(int)
    assert np.any(image[py - 1:py + 2, px - 1:px + 2] != frame.rgb[py - 1:py + 2, px - 1:px + 2])


def test_plates_are_high_contrast_and_tall_enough():
    for h in (480, 720, 1080):
        cap = cap_px(h)
        assert cap >= 14 and cap >= round(h * 15 / 480) - 1
        font = font_for_cap(cap)
        top, bottom = font.getbbox("H")[1], font.getbbox("H")[3]
        assert bottom - top >= cap
    for style in overlay.STYLES.values():
        patch = plate("P3", style, 15)
        ink = np.asarray(style.text, float)
        fill = np.asarray(style.fill, float)
        assert abs(ink.mean() - fill.mean()) > 150  # dark on light, or light on dark
        assert patch.shape[1] >= 1.5 * patch.shape[0]  # never a square box round a glyph


def test_push_starts_and_ends_look_different(renders):
    _, frame, mask = renders[0]
    image = annotate(frame.rgb, "push", mask=mask, camera=frame.camera, depth=frame.depth).image
    labels = labels_of(image)
    def plate_brightness(prefix):
        vals = []
        for lb in labels:
            if lb.text.startswith(prefix):
                x0, y0, x1, y1 = lb.box_px
                vals.append(np.median(image[y0:y1, x0:x1].mean(axis=2)))  # the plate's fill
        return np.mean(vals)

    assert {lb.kind for lb in labels} == {"push_start", "push_end"}
    assert plate_brightness("P") - plate_brightness("D") > 150  # white plates at P, navy at D
    # keypoints are drawn as a different mark: filled dots, a different plate
    grasp = labels_of(annotate(frame.rgb, "grasp", mask=mask).image)
    assert {lb.kind for lb in grasp} == {"keypoint"}


def test_each_overlay_png_gets_its_label_list(renders, tmp_path):
    _, frame, mask = renders[0]
    eo = annotate(frame.rgb, "grasp", mask=mask)
    assert eo.labels and eo.labels == labels_of(eo.image)
    written = save_overlay(tmp_path / "eo_grasp.png", eo.image)
    assert written == [tmp_path / "eo_grasp.png", labels_path(tmp_path / "eo_grasp.png")]
    data = json.loads((tmp_path / "eo_grasp.labels.json").read_text())
    assert data == read_sidecar(tmp_path / "eo_grasp.png")
    assert [d["text"] for d in data] == ["P1", "P2", "P3", "P4", "P5"]
    for d in data:
        assert set(d) >= {"text", "mark_px", "box_px"} and len(d["mark_px"]) == 2 and len(d["box_px"]) == 4
    assert np.array_equal(np.asarray(Image.open(tmp_path / "eo_grasp.png")), eo.image)
    # a plain image has no labels, and no list is written for it
    assert labels_of(frame.rgb) is None
    assert save_overlay(tmp_path / "raw.png", frame.rgb) == [tmp_path / "raw.png"]
    assert labels_of(eo.image.copy()) is None


def test_an_overlay_drawn_on_another_keeps_and_avoids_its_labels(renders):
    _, frame, mask = renders[1]
    tiles = moka.draw_tiles(frame.rgb, moka.TileGrid(frame.rgb.shape[1], frame.rgb.shape[0]))
    both = overlay.draw_keypoints(tiles, annotate(frame.rgb, "grasp", mask=mask).keypoints, mask)
    labels = labels_of(both)
    assert len(labels) == 30 and overlapping_pairs(labels) == 0


def test_labels_scale_with_the_image():
    rgb = np.full((720, 960, 3), 170, np.uint8)
    pts = np.array([[200.0, 200.0], [215.0, 205.0], [600.0, 500.0]])
    labels = labels_of(pivot.draw_candidates(rgb, pts))
    heights = [lb.box_px[3] - lb.box_px[1] for lb in labels]
    small = labels_of(pivot.draw_candidates(np.full((480, 640, 3), 170, np.uint8), pts * 2 / 3))
    assert min(heights) > 1.3 * max(lb.box_px[3] - lb.box_px[1] for lb in small)


def test_ocr_reads_the_labels(renders):
    pytest.importorskip("rapidocr_onnxruntime")
    total, read, misread = 0, 0, []
    for tid, frame, mask in renders[:2]:
        for name, image, _, _ in every_overlay(frame, mask):
            readings = read_labels(image, labels_of(image))
            total += len(readings)
            read += sum(r.ok for r in readings)
            misread += [f"{tid}/{name}: {r.text!r} read {r.read!r}" for r in readings if not r.ok]
    assert total > 200
    assert read / total >= 0.9, misread


def test_the_episode_writer_saves_the_label_list_beside_each_overlay(renders, tmp_path):
    from zsip.eval.records import EpisodeWriter

    _, frame, mask = renders[0]
    writer = EpisodeWriter(tmp_path / "ep")
    rel = writer.save_rgb("t0_eo_push", annotate(frame.rgb, "push", mask=mask).image)
    raw = writer.save_rgb("t0_cam1", frame.rgb)
    assert len(json.loads((tmp_path / "ep" / "images" / "t0_eo_push.labels.json").read_text())) == 12
    assert rel == "images/t0_eo_push.png" and not (tmp_path / "ep" / raw).with_suffix(".labels.json").exists()

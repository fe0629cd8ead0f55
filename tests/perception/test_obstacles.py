"""Free table from depth above the table plane and a segmenter's masks, never the simulator's segmentation.

The tests read ``Frame.seg`` / ``Frame.mask`` only as the ground truth the
helper is judged against.
"""

import numpy as np
import pytest

from zsip.errors import ZsipError
from zsip.perception.grid import detect_marker
from zsip.perception.obstacles import (
    TablePlane,
    dilate,
    free_at,
    free_radius_px,
    height_map,
    listed_masks,
    nearest_free,
    obstacle_mask,
)
from zsip.perception.segment import SimSegmenter
from zsip.sim.world import MARKER_SIZE
from zsip.tasks import build_scene


@pytest.fixture(scope="module")
def task7():
    scene = build_scene("task7", 0, clutter=0)  # the bare scene: the eraser and its two blocks, nothing else
    frame = scene.world.render("cam1")
    yield scene, frame
    scene.world.close()


def _object(frame, name):
    """The ground truth: an object's pixels, its labelled faces (its text) included."""
    return np.isin(frame.seg, [i for i, lab in enumerate(frame.labels) if lab == name or lab.startswith(name + "/")])


def test_the_depth_obstacles_of_task7_cover_both_blocks_and_not_the_table(task7):
    scene, frame = task7
    eraser = _object(frame, "eraser")
    blocks = ["red_block", "yellow_block"]  # the eraser's neighbours (the scene may hold distractors too)
    assert set(blocks) <= set(scene.world.objects)
    obstacles = obstacle_mask(frame, eraser)
    assert obstacles.shape == eraser.shape and obstacles.dtype == bool
    for name in blocks:
        block = _object(frame, name)
        assert obstacles[block].mean() > 0.85, name
        # all of it but the rim within 5 mm of the eraser (4 mm away, taken with the target's dilation) and the
        # foot of its sides, less than 8 mm above the table
        assert obstacles[block & ~dilate(eraser, 12) & (height_map(frame) > 0.01)].all(), name
    for fixed in ("table", "marker", "robot"):  # the table, the flat marker and the fingers in view are not obstacles
        assert not obstacles[frame.mask(fixed)].any(), fixed
    assert not (obstacles & eraser).any()
    covered = np.zeros_like(eraser)
    for name in scene.world.objects:
        if name != "eraser":
            covered |= _object(frame, name)
    assert not (obstacles & ~covered).any()  # nothing but the other objects
    everything = obstacle_mask(frame)  # without a target: the eraser stands on the table too
    assert everything[eraser].mean() > 0.99


def test_heights_come_from_depth_and_the_camera_pose(task7):
    _, frame = task7
    h = height_map(frame)
    assert np.nanmax(np.abs(h[frame.mask("table")])) < 1e-3
    assert abs(np.nanmedian(h[frame.mask("red_block")]) - 0.045) < 2e-3  # the block's top, 4.5 cm up
    marker = detect_marker(frame.rgb, frame.camera.K, MARKER_SIZE)
    plane = TablePlane.from_marker(marker, frame.camera)
    assert np.asarray(plane.normal) @ np.array([0, 0, 1.0]) > np.cos(np.radians(1.0))
    assert abs(plane.offset) < 3e-3  # the marker lies on the table (0.5 mm thick)
    from_marker = obstacle_mask(frame, _object(frame, "eraser"), plane=plane)
    base = obstacle_mask(frame, _object(frame, "eraser"))
    assert (from_marker ^ base).mean() < 1e-3


def test_the_segmenters_masks_of_the_listed_objects_leave_the_target_out(task7):
    scene, frame = task7
    seg = SimSegmenter.for_world(scene.world)
    eraser = seg.segment(frame, "black eraser")[0]
    masks = listed_masks(seg, frame, ["black eraser", "red block", "yellow block", "a purple elephant", ""],
                         eraser.mask, eraser.label)
    assert len(masks) == 2  # the target and what is not there are left out
    union = obstacle_mask(frame, eraser.mask, also=masks)
    for name in ("red_block", "yellow_block"):
        assert union[frame.mask(name)].mean() > 0.85
    renamed = listed_masks(seg, frame, ["black eraser"], eraser.mask)  # no label: left out by its overlap
    assert renamed == []


def test_free_points_and_the_nearest_free_one():
    obstacles = np.zeros((100, 200), bool)
    obstacles[40:60, 90:110] = True
    pts = np.array([[100.0, 50.0], [10.0, 10.0], [85.0, 50.0], [-30.0, 50.0]])
    assert free_at(obstacles, pts, 8).tolist() == [False, True, False, True]
    moved = nearest_free(obstacles, pts, 8)
    assert moved[1].tolist() == [10.0, 10.0] and moved[3].tolist() == [-30.0, 50.0]  # free ones stay
    assert free_at(obstacles, moved, 8).all()
    assert np.linalg.norm(moved[2] - pts[2]) < 6  # just to the left of the obstacle
    assert free_at(np.zeros((10, 10), bool), pts, 5).all()


def test_obstacles_need_depth(task7):
    scene, frame = task7
    cam2 = scene.world.render("cam2")
    with pytest.raises(ZsipError, match="no depth"):
        obstacle_mask(cam2)
    with pytest.raises(ValueError, match="target mask"):
        obstacle_mask(frame, np.zeros((4, 4), bool))
    assert 5 < free_radius_px(frame, frame.mask("eraser")) < 15  # 1 cm at about 0.47 m

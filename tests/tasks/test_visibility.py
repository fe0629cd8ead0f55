""""Visible" as a reader would see it: uncovered, and large enough to name or read by an OCR model; the oracle
answers only then."""

import numpy as np
import pytest

from zsip.agent.analyser import analyser_question
from zsip.agent.memory import Memory
from zsip.agent.questions import ask
from zsip.baselines.expert import run_expert
from zsip.oracle import OracleVLM
from zsip.perception.zoom import region_box, zoom
from zsip.robot.mujoco_robot import MujocoRobot
from zsip.sim.poses import look_at_pose
from zsip.tasks import build_scene, registry
from zsip.tasks.base import resolve, rot2, yaw_of
from zsip.tasks.visibility import MIN_SPAN_PX, goal_visibility, read_text, text_matches
from zsip.types import MoveCamera, PickPlace

ANSWER_TASKS = [t for t, cls in registry().items() if t.startswith("task") and cls.judged_on == "answer"]


@pytest.mark.parametrize("tid", ANSWER_TASKS)
def test_hidden_at_start_and_visible_as_a_reader_sees_it_after_the_expert(tid):
    scene = build_scene(tid, 3)
    goal = scene.goal
    home = scene.world.render("cam1", depth=False)
    start = goal_visibility(scene.world, goal, home if goal.camera == "cam1" else None)
    assert start.hidden and not start.visible, start
    out = run_expert(scene)
    vis = out.visibility
    assert vis["there"], vis  # uncovered, lit, facing the camera
    assert vis["visible"] and vis["legible"] and out.status == "resolved", vis
    if goal.label.endswith("/text"):
        assert text_matches(vis["read"], scene.info["text"]), vis
    else:
        assert vis["span_px"] >= MIN_SPAN_PX, vis
    scene.world.close()


def _cover_part_of_the_word(scene, along_m: float) -> None:
    """Slide Task IV's block along the word's long axis so that it covers one end of the word."""
    w = scene.world
    sheet, block = w.object_pose("paper"), w.object_pose("blue_block")
    p = np.array(sheet.pos[:2]) + rot2(yaw_of(sheet.quat)) @ np.array([along_m, 0.0])
    w.set_object_pose("blue_block", (p[0], p[1], block.pos[2]), block.quat)


def test_half_a_word_is_there_but_not_read():
    scene = build_scene("task4", 1)  # ROBOT
    _cover_part_of_the_word(scene, 0.035)
    part = goal_visibility(scene.world, scene.goal)
    assert part.there and part.fraction >= scene.goal.min_fraction  # the old test called this visible
    assert not part.visible and part.read and "ROBOT" not in part.read.replace(" ", "")
    assert "cannot read ROBOT" in part.reason
    _cover_part_of_the_word(scene, 0.12)
    whole = goal_visibility(scene.world, scene.goal)
    assert whole.visible and text_matches(whole.read, "ROBOT"), whole
    scene.world.close()


def test_an_object_too_small_in_the_wrist_image_is_visible_in_a_zoomed_view_at_native_detail():
    scene = build_scene("task3", 0)
    scene.task.reveal(scene)  # the Lego blocks lifted off: the pen drive is uncovered
    w = scene.world
    full, native = w.render("cam1", depth=False), w.render("cam1", depth=False, scale=w.config.detail_scale)
    small = goal_visibility(w, scene.goal, full)
    assert small.there and not small.visible and small.span_px < MIN_SPAN_PX, small
    assert "too small to name" in small.reason
    view = zoom(native, full, region_box(full.mask("pen_drive")))
    big = goal_visibility(w, scene.goal, full, views=[view])
    assert big.visible and big.span_px >= MIN_SPAN_PX and big.fraction == small.fraction, big
    scene.world.close()


def test_ocr_reads_nothing_where_there_is_no_text():
    rng = np.random.default_rng(0)
    rgb = rng.integers(100, 140, (120, 160, 3), dtype=np.uint8)
    mask = np.zeros((120, 160), bool)
    mask[50:70, 60:100] = True
    assert not any(text_matches(r, "ROBOT") for r in read_text(rgb, mask))


def _oracle_says(scene, robot):
    q = analyser_question(scene.task.query, robot.observe(), Memory(), 1)
    return ask(OracleVLM(scene=scene), q).answer


def test_the_oracle_goes_on_while_the_word_is_illegible_and_stops_once_a_move_makes_it_legible():
    scene = build_scene("task4", 1)
    _cover_part_of_the_word(scene, 0.035)  # "ROB" shows, "OT" is under the block
    robot = MujocoRobot(scene.world)
    first = _oracle_says(scene, robot)
    assert first.output == "go", first
    place = scene.annotation.steps[0].place
    moved = resolve(scene, PickPlace(None, None, place, "blue_block")).run(robot)  # grasped where it is now
    assert moved.ok, moved.describe()
    robot.home()
    second = _oracle_says(scene, robot)
    assert second.output == "stop" and second.answer == "ROBOT", second
    scene.world.close()


def test_the_oracle_goes_on_while_the_object_is_too_small_and_stops_once_the_camera_is_closer():
    scene = build_scene("task3", 0)
    scene.task.reveal(scene)  # uncovered, but 48 px long in the wrist image from home
    robot = MujocoRobot(scene.world)
    first = _oracle_says(scene, robot)
    assert first.output == "go", first
    drive = np.array(scene.world.object_pose("pen_drive").pos)
    closer = MoveCamera(look_at_pose(drive + np.array([-0.02, 0.0, 0.24]), drive), look_at=tuple(drive))
    assert closer.run(robot).ok
    second = _oracle_says(scene, robot)
    assert second.output == "stop" and second.answer == "pen drive", second
    scene.world.close()

"""The MOKA-style baseline: the image-anchored tile grid, re-asks for unoffered marks, oracle episodes."""

import numpy as np
import pytest
from tests.scripted import Scripted

from zsip.agent.memory import Memory
from zsip.agent.parsing import AnalyserReply
from zsip.agent.policy import PolicyError
from zsip.agent.questions import MokaPushQuestion
from zsip.baselines.moka import TILE_COLOUR, MokaPolicy, TileGrid, draw_tiles, mark, moka_prompt
from zsip.eval.episode import EpisodeConfig, run_episode
from zsip.perception.segment import SimSegmenter
from zsip.robot.mujoco_robot import MujocoRobot
from zsip.tasks import build_scene
from zsip.types import Push


def test_tiles_map_to_pixels_and_back():
    tiles = TileGrid(640, 480)
    names = tiles.names()
    assert len(names) == 25 and set(names) == {f"{c}{r}" for c in "ABCDE" for r in range(1, 6)}
    assert names[:5] == ["A1", "B1", "C1", "D1", "E1"] and names[-1] == "E5"
    assert tiles.centre("A1") == (63.5, 47.5) and tiles.centre("E5") == (575.5, 431.5)
    assert tiles.centre("C3") == (319.5, 239.5)  # the image centre
    for n in names:
        assert tiles.tile_at(tiles.centre(n)) == n
        x0, y0, x1, y1 = tiles.box(n)
        assert tiles.tile_at((x0 + 1, y0 + 1)) == n and tiles.tile_at((x1 - 1, y1 - 1)) == n
    assert tiles.centre("D2")[0] > tiles.centre("C2")[0] and tiles.centre("C4")[1] > tiles.centre("C3")[1]
    assert tiles.tile_at((-50, 900)) == "A5" and tiles.tile_at((1e4, -3)) == "E1"
    assert tiles.tile_at((0, 0)) == "A1" and tiles.tile_at((639, 479)) == "E5"
    for bad in ("F9", "A6", "Z1", "33"):
        with pytest.raises(ValueError):
            tiles.index(bad)


def test_every_tile_label_is_drawn_in_its_own_tile():
    tiles = TileGrid(640, 480)
    img = draw_tiles(np.zeros((480, 640, 3), np.uint8), tiles)
    assert img.shape == (480, 640, 3)
    near = np.abs(img.astype(int) - np.array(TILE_COLOUR)).sum(axis=2) < 60
    for n in tiles.names():
        x0, y0, x1, y1 = (int(round(v)) for v in tiles.box(n))
        corner = near[max(y0, 0):y0 + 30, max(x0, 0):x0 + 40]
        assert corner.sum() > 10, n  # the label sits in the tile's top-left corner
        assert near[y0 + 40:y1 - 5, x0 + 45:x1 - 5].sum() == 0, n  # and nowhere else in the tile


def test_marks_and_prompts():
    scene = build_scene("task1", 0)
    frame = MujocoRobot(scene.world).observe().cam1
    marks = mark(frame.rgb, frame.mask("eraser"))
    assert marks.keypoint_options() == ["P1", "P2", "P3", "P4", "P5"] and marks.keypoints[-1].kind == "centroid"
    assert marks.image.shape == frame.rgb.shape and not np.array_equal(marks.image, frame.rgb)
    for kind in ("push", "grasp", "lift"):
        text = moka_prompt(kind, marks).lower()
        assert "mark-based visual prompting" in text and "5 x 5 lettered tiles" in text
    assert "A1, B1" in moka_prompt("push", marks) and "P1, P2, P3, P4, P5" in moka_prompt("grasp", marks)


def test_a_tile_that_was_not_offered_is_re_asked_and_observe_is_refused():
    scene = build_scene("task1", 0)
    robot = MujocoRobot(scene.world)
    vlm = Scripted(["- Thought: far away.\n- Pre-contact tile: F9\n- Post-contact tile: D3",
                    "- Thought: then from the left.\n- Pre-contact tile: B3\n- Post-contact tile: d 3"])
    policy = MokaPolicy(vlm, SimSegmenter.for_world(scene.world), None)
    z = AnalyserReply(target_object="black eraser", action="push", output="go")
    obs = robot.observe()
    planned = policy.plan("push", z, obs, Memory(), scene.task.query, 0)
    assert planned.reasks == 1 and planned.choice["pre_contact_tile"] == "B3"
    assert planned.choice["post_contact_tile"] == "D3" and planned.detail == "push B3 -> D3"
    q = planned.questions[0]
    assert isinstance(q, MokaPushQuestion) and vlm.questions == [q, q]  # the provider is given the typed question
    assert q.option("pre_contact_tile", "B3").meaning == planned.action.start  # a tile means its 3-D point
    assert isinstance(planned.action, Push) and "moka" in planned.eo
    a = planned.action
    assert a.start[2] == a.end[2] and a.end[1] < a.start[1]  # right in the image is the robot's -y here
    reask = vlm.requests[1][-1].text
    assert "F9" in reask and "A1" in reask and "E5" in reask
    with pytest.raises(PolicyError, match="offers no 'observe' action"):
        policy.plan("observe", AnalyserReply(action="observe", output="go"), obs, Memory(), scene.task.query, 0)


def test_oracle_episode_task1_succeeds_with_a_tile_push(tmp_path):
    ep = run_episode("task1", 0, tmp_path / "t1", EpisodeConfig(method="moka", animation_period_s=0))
    assert ep.status == "resolved" and ep.success, [s.outcome for s in ep.steps]
    assert ep.steps[0].action["kind"] == "push" and "eo_moka" in ep.steps[0].images


def test_oracle_resolves_task4_with_a_grasp_and_a_place_tile():
    ep = run_episode("task4", 0, None, EpisodeConfig(method="moka", animation_period_s=0))
    assert ep.status == "resolved" and ep.success, [s.outcome for s in ep.steps]
    first = ep.steps[0]
    assert first.executed and first.action["kind"] == "grasp"
    assert first.action["choice"]["place_tile"] in TileGrid(640, 480).names()
    assert len(first.action["place"]) == 3


def test_tiles_on_other_objects_are_not_offered():
    """Task V: the box's walls cover some tile centres; those are not offered to put the block down on."""
    scene = build_scene("task5", 0)
    frame = (obs := MujocoRobot(scene.world).observe()).cam1
    z = AnalyserReply(target_object="red block", action="grasp", output="go",
                      objects=["red block", "green structure", "cardboard box"])
    vlm = Scripted(["- Thought: there.\n- Keypoint: P5\n- Place tile: E5"])
    policy = MokaPolicy(vlm, SimSegmenter.for_world(scene.world), None)
    q = policy.plan("grasp", z, obs, Memory(), scene.task.query, 0).questions[0]
    tiles = TileGrid(640, 480)
    offered = [o.id for o in q.tiles]
    dropped = [n for n in tiles.names() if n not in offered]
    assert dropped and len(offered) > 15
    for name in dropped:  # each dropped tile's centre is on (or within 1 cm of) an object other than the target
        x, y = (round(v) for v in tiles.centre(name))
        seen = {frame.labels[i] for i in np.unique(frame.seg[y - 10:y + 11, x - 10:x + 11])}
        assert seen - {"background", "table", "robot", "marker", "red_block"}, (name, seen)  # any other object
    listed = q.system.split("Tiles: ")[1].split("\n")[0].split(", ")
    assert listed == offered  # the prompt names only the offered tiles
    vlm.replies = [f"- Thought: there.\n- Keypoint: P5\n- Place tile: {dropped[0]}",
                   f"- Thought: then there.\n- Keypoint: P5\n- Place tile: {offered[0]}"]
    planned = policy.plan("grasp", z, obs, Memory(), scene.task.query, 0)
    assert planned.reasks == 1 and planned.choice["place_tile"] == offered[0]
    scene.world.close()

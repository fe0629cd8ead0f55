"""The MOKA-style baseline: the original's tile grid and keypoints, its JSON fields, pre -> contact -> post pushes
(pre = post allowed), places on the receptacle's keypoints, in-context examples, oracle episodes."""

import json

import numpy as np
import pytest
from tests.scripted import Scripted

from zsip.agent.memory import Memory
from zsip.agent.parsing import AnalyserReply
from zsip.agent.policy import PolicyError
from zsip.agent.questions import ContactPush, MokaGraspQuestion, MokaPushQuestion
from zsip.baselines.methods import get_method
from zsip.baselines.moka import (
    TILE_COLOUR,
    MokaPolicy,
    TileGrid,
    draw_tiles,
    examples_for,
    mark,
    moka_keypoints,
    moka_prompt,
    receptacle_phrase,
)
from zsip.eval.episode import EpisodeConfig, run_episode
from zsip.perception.segment import SimSegmenter
from zsip.robot.mujoco_robot import MujocoRobot
from zsip.tasks import build_scene
from zsip.types import PickPlace


def reply(**fields) -> str:
    """A reply as the original asks for it: a line of reasoning, then the JSON."""
    return "Step by step: the eraser hides the goal.\n```json\n" + json.dumps({"reasoning": "...", **fields}) + "\n```"


def test_tiles_follow_the_original_a_to_e_left_to_right_rows_from_the_bottom():
    tiles = TileGrid(640, 480)
    names = tiles.names()
    assert len(names) == 25 and set(names) == {f"{c}{r}" for c in "abcde" for r in range(1, 6)}
    assert names[:5] == ["a5", "b5", "c5", "d5", "e5"] and names[-1] == "e1"
    assert tiles.centre("a5") == (63.5, 47.5) and tiles.centre("e1") == (575.5, 431.5)  # row 1 is the bottom
    assert tiles.centre("c3") == (319.5, 239.5)  # the image centre
    for n in names:
        assert tiles.tile_at(tiles.centre(n)) == n
        x0, y0, x1, y1 = tiles.box(n)
        assert tiles.tile_at((x0 + 1, y0 + 1)) == n and tiles.tile_at((x1 - 1, y1 - 1)) == n
    assert tiles.centre("d2")[0] > tiles.centre("c2")[0] and tiles.centre("c2")[1] > tiles.centre("c3")[1]
    assert tiles.tile_at((-50, 900)) == "a1" and tiles.tile_at((1e4, -3)) == "e5"
    assert tiles.index("C3") == tiles.index("c3") == (2, 2)
    for bad in ("f9", "a6", "z1", "33"):
        with pytest.raises(ValueError):
            tiles.index(bad)


def test_every_tile_label_is_drawn_in_its_own_tile():
    tiles = TileGrid(640, 480)
    img = draw_tiles(np.zeros((480, 640, 3), np.uint8), tiles)
    near = np.abs(img.astype(int) - np.array(TILE_COLOUR)).sum(axis=2) < 60
    for n in tiles.names():
        x0, y0, x1, y1 = (round(v) for v in tiles.box(n))
        assert near[max(y0, 0):y0 + 30, max(x0, 0):x0 + 40].sum() > 10, n  # the label sits in the top-left corner
        assert near[y0 + 40:y1 - 5, x0 + 45:x1 - 5].sum() == 0, n  # and nowhere else in the tile


def test_keypoints_marks_and_the_original_prompt_structure():
    scene = build_scene("task1", 0)
    frame = MujocoRobot(scene.world).observe().cam1
    mask = frame.mask("eraser")
    kps = moka_keypoints(mask)
    assert [k.index for k in kps] == [1, 2, 3, 4, 5, 6] and kps[0].kind == "centroid"  # the centre first
    assert [k.xy[1] for k in kps[1:]] == sorted(k.xy[1] for k in kps[1:])  # then top to bottom
    pushed, held = mark(frame.rgb, mask, grasped=False), mark(frame.rgb, mask, grasped=True)
    assert len(pushed.q) == 6 and not pushed.p and len(held.p) == 6 and not held.q
    assert not np.array_equal(pushed.image, frame.rgb)
    text = moka_prompt("push")
    for phrase in ("'object_grasped'", "'object_unattached'", "'motion_direction'", "'pre_contact_waypoint'",
                   "'post_contact_waypoint'", "'target_keypoint'", "'target_tile'", "'pre_contact_tile'",
                   "'post_contact_tile'", "from bottom to top", "JSON", "step by step", "may be the same tile"):
        assert phrase in text, phrase
    assert len(text.split()) > 600  # the original's long reasoning prompt, not a one-liner
    assert "'grasp_keypoint'" in moka_prompt("lift") and "How the images are oriented" in text
    scene.world.close()


def test_a_push_goes_pre_contact_post_pre_equal_to_post_is_accepted_and_unoffered_tiles_are_re_asked():
    scene = build_scene("task1", 0)
    robot = MujocoRobot(scene.world)
    vlm = Scripted([reply(target_keypoint="Q4", target_tile="c3", pre_contact_tile="f9", post_contact_tile="b3"),
                    reply(target_keypoint="Q 4", target_tile="C3", pre_contact_tile="b3", post_contact_tile="b3")])
    policy = MokaPolicy(vlm, SimSegmenter.for_world(scene.world), None)
    z = AnalyserReply(target_object="black eraser", action="push", output="go")
    obs = robot.observe()
    planned = policy.plan("push", z, obs, Memory(), scene.task.query, 0)
    assert planned.reasks == 1 and "f9" in vlm.requests[1][-1].text  # the unoffered tile was named in the re-ask
    q = planned.questions[0]
    assert isinstance(q, MokaPushQuestion) and vlm.questions == [q, q]
    a = planned.action
    assert isinstance(a, ContactPush) and planned.detail == "push b3 -> Q4 -> b3"
    assert a.start == a.end == q.option("pre_contact_tile", "b3").meaning  # pre = post: in to the contact and out
    assert a.contact == q.option("target_keypoint", "Q4").meaning and a.start[2] == a.contact[2]
    before = np.asarray(scene.world.object_pose("eraser").pos)
    result = a.run(robot)  # the robot goes through the contact keypoint and back
    assert result.ok, result.reason
    assert result.path_length_m >= 2 * np.linalg.norm(np.subtract(a.contact, a.start)[:2]) - 0.01
    assert np.linalg.norm(np.asarray(scene.world.object_pose("eraser").pos) - before) < 0.05
    with pytest.raises(PolicyError, match="offers no 'observe' action"):
        policy.plan("observe", AnalyserReply(action="observe", output="go"), obs, Memory(), scene.task.query, 0)
    scene.world.close()


def test_the_receptacle_is_read_from_the_instruction():
    assert receptacle_phrase("Place the red block and the green block structure inside the cardboard box, keeping "
                             "their left/right positions relative to each other.") == "cardboard box"
    assert receptacle_phrase("Put the pen into a mug") == "mug"
    assert receptacle_phrase("What is under the eraser?") is None
    assert receptacle_phrase("What is written under the blue block?") is None


def test_a_place_goes_on_a_keypoint_of_the_receptacle_and_without_one_on_a_free_tile():
    scene = build_scene("task5", 0)
    obs = MujocoRobot(scene.world).observe()
    z = AnalyserReply(target_object="red block", action="grasp", output="go")
    vlm = Scripted([reply(grasp_keypoint="P1", target_keypoint="Q1", target_tile="c4", pre_contact_tile="")])
    policy = MokaPolicy(vlm, SimSegmenter.for_world(scene.world), None)
    planned = policy.plan("grasp", z, obs, None, scene.task.query, 0)
    q = planned.questions[0]
    assert isinstance(q, MokaGraspQuestion) and q.receptacle == "cardboard box" and len(q.contacts) == 6
    box = obs.cam1.mask("cardboard_box")
    assert all(box[round(o.mark_px[1]), round(o.mark_px[0])] for o in q.contacts)  # the Q marks lie on the box
    assert isinstance(planned.action, PickPlace) and planned.action.place == q.option("target_keypoint", "Q1").meaning
    assert planned.action.place[2] < 0.03  # the box's floor at its centre, not its rim
    scene.world.close()
    scene = build_scene("task4", 0)  # no receptacle: no Q keypoints, the place is a free tile
    obs = MujocoRobot(scene.world).observe()
    vlm = Scripted([reply(grasp_keypoint="P1", target_keypoint="Q1"), reply(grasp_keypoint="P1",
                                                                           pre_contact_tile="e2")])
    planned = MokaPolicy(vlm, SimSegmenter.for_world(scene.world), None).plan(
        "grasp", AnalyserReply(target_object="blue block", action="grasp", output="go"), obs, None,
        scene.task.query, 0)
    q = planned.questions[0]
    assert q.receptacle is None and not q.contacts and planned.reasks == 1
    assert planned.action.place == q.option("pre_contact_tile", "e2").meaning and planned.detail.endswith("e2")
    scene.world.close()


def test_tiles_on_other_objects_are_not_offered():
    """Task V: the box's walls cover some tile centres; those are not offered to put the block down on."""
    scene = build_scene("task5", 0)
    frame = (obs := MujocoRobot(scene.world).observe()).cam1
    z = AnalyserReply(target_object="red block", action="grasp", output="go")
    vlm = Scripted([reply(grasp_keypoint="P1", target_keypoint="Q1")])
    q = MokaPolicy(vlm, SimSegmenter.for_world(scene.world), None).plan("grasp", z, obs, None, scene.task.query,
                                                                       0).questions[0]
    tiles = TileGrid(640, 480)
    offered = [o.id for o in q.tiles]
    dropped = [n for n in tiles.names() if n not in offered]
    assert dropped and len(offered) > 12
    for name in dropped:  # each dropped tile's centre is on (or within 1 cm of) an object other than the target
        x, y = (round(v) for v in tiles.centre(name))
        seen = {frame.labels[i] for i in np.unique(frame.seg[y - 10:y + 11, x - 10:x + 11])}
        assert seen - {"background", "table", "robot", "marker", "red_block"}, (name, seen)
    line = next(ln for ln in q.system.splitlines() if ln.strip().startswith("- 'pre_contact_tile'"))
    listed = line.split("one of ")[1].rstrip(".").split(", ")
    assert listed == offered  # the prompt names only the offered tiles
    scene.world.close()


def test_the_in_context_example_is_a_marked_image_and_a_json_response_from_another_task():
    examples = examples_for("task1")
    assert set(examples) == {"push", "grasp", "lift"} and all(len(v) == 1 for v in examples.values())
    image, response = examples["push"][0]
    got = json.loads(response)
    assert {"reasoning", "target_keypoint", "target_tile", "pre_contact_tile", "post_contact_tile"} <= set(got)
    assert got["target_keypoint"].startswith("Q") and len(got["reasoning"].split()) > 20
    assert image.shape == (480, 640, 3)
    scene = build_scene("task1", 0)
    cfg = get_method("moka").agent_config(5, scene)
    vlm = Scripted([reply(target_keypoint="Q1", target_tile="c3", pre_contact_tile="b3", post_contact_tile="d3")])
    policy = cfg.make_policy(vlm, SimSegmenter.for_world(scene.world), cfg.policy)
    policy.plan("push", AnalyserReply(target_object="black eraser", action="push", output="go"),
                MujocoRobot(scene.world).observe(), None, scene.task.query, 0)
    content = vlm.questions[0].content
    assert [p for p in content if isinstance(p, str) and p.startswith("Example 1 response")]
    assert len(vlm.questions[0].pictures()) == 2 and "Worked examples" in vlm.questions[0].system
    assert get_method("moka-zero-shot").agent_config(5, scene).make_policy is MokaPolicy
    scene.world.close()


def test_oracle_episode_task1_succeeds_with_a_contact_push(tmp_path):
    ep = run_episode("task1", 0, tmp_path / "t1", EpisodeConfig(method="moka", animation_period_s=0))
    assert ep.status == "resolved" and ep.success, [s.outcome for s in ep.steps]
    first = ep.steps[0]
    assert first.action["kind"] == "push" and "eo_moka" in first.images and first.action["contact"]
    assert first.action["detail"].count("->") == 2 and "Q" in first.action["detail"]


def test_oracle_resolves_task4_with_a_grasp_and_a_place_tile():
    ep = run_episode("task4", 0, None, EpisodeConfig(method="moka", animation_period_s=0))
    assert ep.status == "resolved" and ep.success, [s.outcome for s in ep.steps]
    first = ep.steps[0]
    assert first.executed and first.action["kind"] == "grasp"
    assert first.action["choice"]["pre_contact_tile"] in TileGrid(640, 480).names()
    assert len(first.action["place"]) == 3

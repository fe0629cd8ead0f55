"""PIVOT (iterative visual prompting) as the authors' demo runs it: 25 then 10 numbered circles kept apart and
inside the image, a per-axis refit with the demo's floor, a final pick that is executed, a restart after an
unreadable reply; oracle episodes."""

import json

import numpy as np
from tests.scripted import Scripted

from zsip.agent.memory import Memory
from zsip.agent.parsing import AnalyserReply
from zsip.agent.policy import PolicyConfig
from zsip.agent.questions import PivotPickQuestion, PivotQuestion
from zsip.agent.questions.marks import PivotChoice
from zsip.baselines.methods import get_method
from zsip.baselines.pivot import (
    MARKER,
    MIN_STD_PX,
    AroundTarget,
    Gaussian,
    PivotPolicy,
    draw_candidates,
    fit,
    sample,
)
from zsip.eval.episode import EpisodeConfig, run_episode
from zsip.perception.overlay import labels_of
from zsip.perception.segment import SimSegmenter
from zsip.robot.mujoco_robot import MujocoRobot
from zsip.tasks import build_scene
from zsip.types import Lift, Push
from zsip.vlm.structured import parse_reply

R = 24.0  # the circles' radius on a 640 x 480 image: 5 % of 480


def points(*ids) -> str:
    return f'These are closest to the description.\n{{"points": {json.dumps(list(ids))}}}'


def test_the_refit_is_per_axis_with_the_demos_floor_and_none_chosen_restarts():
    assert MIN_STD_PX == 37.5  # the demo's min_scale of 30 units at 1.25 px a unit
    chosen = np.array([[100.0, 50.0], [300.0, 52.0], [200.0, 54.0]])
    g = fit(chosen, "first", MIN_STD_PX)
    assert np.allclose(g.mean, [200.0, 52.0])
    assert np.isclose(g.std[0], np.std([100, 300, 200])) and g.std[1] == MIN_STD_PX  # x spread kept, y floored
    one = fit(chosen[:1], "first", MIN_STD_PX)
    assert np.allclose(one.mean, chosen[0]) and np.allclose(one.std, MIN_STD_PX)
    assert fit(chosen[:0], "first", MIN_STD_PX) == "first"  # nothing chosen: back to the first distribution


def test_sampled_circles_are_apart_and_inside_the_image_even_from_a_tight_or_outside_distribution():
    rng = np.random.default_rng(0)
    for dist in (Gaussian(np.array([320.0, 240.0]), np.full(2, 5.0)),  # far too tight for 25 apart circles
                 Gaussian(np.array([700.0, -40.0]), np.full(2, 30.0))):  # centred off the image
        c = sample(rng, dist, 25, (480, 640, 3), R)
        assert c.shape == (25, 2)
        d = np.hypot(*(c[:, None] - c[None]).transpose(2, 0, 1)) + np.eye(25) * 1e9
        assert d.min() >= 2.25 * R - 1e-6
        assert (c >= 3 * R).all() and (c[:, 0] <= 639 - 3 * R).all() and (c[:, 1] <= 479 - 3 * R).all()
    arrows = sample(rng, AroundTarget(np.array([320.0, 240.0]), 40.0, 90.0), 10, (480, 640, 3), R)
    heads = arrows[:, 2:]
    assert (np.hypot(*(heads[:, None] - heads[None]).transpose(2, 0, 1)) + np.eye(10) * 1e9).min() >= 2.25 * R - 1e-6
    image = draw_candidates(np.full((480, 640, 3), 120, np.uint8), arrows)
    labels = labels_of(image)
    assert [lb.text for lb in labels] == [str(i) for i in range(10)]  # numbered from 0, as the demo
    for lb, h in zip(labels, heads):  # the number at the centre of a white disc at the arrow's head
        x0, y0, x1, y1 = lb.box_px
        assert x0 < h[0] < x1 and y0 < h[1] < y1
        ring = [image[int(h[1] + 0.75 * R * np.sin(a)), int(h[0] + 0.75 * R * np.cos(a))].mean()
                for a in np.linspace(0, 2 * np.pi, 12, endpoint=False)]
        assert np.median(ring) > 190  # the disc is white blended at 0.6 over the grey (201), not the image (120)


def test_the_reply_is_the_demos_json_points():
    assert parse_reply('I chose these.\n{"points": [3, 7, 1]}', PivotChoice).points == ["3", "7", "1"]
    assert PivotChoice.model_validate({"points": "3, 7, 1"}).points == ["3", "7", "1"]


def test_25_then_10_candidates_a_re_ask_and_the_final_pick_is_executed():
    scene = build_scene("task1", 0)
    robot = MujocoRobot(scene.world)
    vlm = Scripted([points(30, 2, 1), points(2, 5, 1), points(4, 0, 9), points(3, 7, 8), points(7)])
    policy = PivotPolicy(vlm, SimSegmenter.for_world(scene.world), PolicyConfig(seed=1))
    z = AnalyserReply(target_object="black eraser", action="push", output="go")
    planned = policy.plan("push", z, robot.observe(), Memory(), scene.task.query, 0)
    assert planned.reasks == 1 and not vlm.replies and len(vlm.requests) == 5
    assert "'30' was not offered" in vlm.requests[1][-1].text
    rounds = [q for q in planned.questions if type(q) is PivotQuestion]
    assert [len(q.candidates) for q in rounds] == [25, 10, 10]
    assert [o.id for o in rounds[0].candidates][:3] == ["0", "1", "2"]
    pick = planned.questions[-1]
    assert isinstance(pick, PivotPickQuestion) and [o.id for o in pick.candidates] == ["3", "7", "8"]
    assert pick.keep == 1 and "top 1 circles" in pick.system and "top 3 circles" in rounds[0].system
    assert MARKER in rounds[0].system and '{"points": []}' in rounds[0].system
    assert isinstance(planned.action, Push) and planned.action == rounds[-1].candidates[7].meaning  # executed as is
    assert planned.choice["chosen"] == [[2, 5, 1], [4, 0, 9], [3, 7, 8]] and planned.choice["picked"] == 7
    assert len(pick.pictures()) == 1 and len(rounds[0].pictures()) == 1  # the annotated image alone, as the demo
    scene.world.close()


def test_an_unreadable_reply_restarts_the_distribution_and_the_run_goes_on():
    scene = build_scene("task6", 0)
    robot = MujocoRobot(scene.world)
    garbage = "I cannot tell from this image."
    vlm = Scripted([points(1, 2, 3), garbage, garbage, garbage, points(0, 4, 6), points(6)])
    policy = PivotPolicy(vlm, SimSegmenter.for_world(scene.world), PolicyConfig(seed=3))
    z = AnalyserReply(target_object="black eraser", action="lift", output="go")
    planned = policy.plan("lift", z, robot.observe(), Memory(), scene.task.query, 0)
    assert planned.choice["chosen"] == [[1, 2, 3], [], [0, 4, 6]] and planned.choice["restarts"] == 1
    rounds = [q for q in planned.questions if type(q) is PivotQuestion]
    assert len(rounds) == 3 and len(rounds[2].candidates) == 10
    # after the restart the third round is drawn from the first distribution: as wide as the first round's
    spread = [np.std([o.mark_px for o in q.candidates], axis=0).mean() for q in rounds]
    assert spread[2] > 0.5 * spread[0]
    assert isinstance(planned.action, Lift) and planned.action.grasp == rounds[2].candidates[6].meaning.point
    scene.world.close()


def test_an_oracle_episode_on_task1_succeeds(tmp_path):
    ep = run_episode("task1", 0, tmp_path, EpisodeConfig(method="pivot", animation_period_s=0))
    assert ep.status == "resolved" and ep.success, [s.outcome for s in ep.steps]
    first = ep.steps[0]
    assert first.action["kind"] == "push" and len(first.replies["policy"]) == 4  # 3 rounds and the final pick
    assert any(MARKER in p for p in first.prompts.values())


def test_pivot_active_is_camera_moves_only_and_runs_on_task8(tmp_path):
    assert get_method("pivot-active").actions == ("observe",) and "observe" in get_method("pivot-all").actions
    assert "observe" not in get_method("pivot").actions
    ep = run_episode("task8", 0, tmp_path, EpisodeConfig(method="pivot-active", max_steps=3, animation_period_s=0))
    observe = [s for s in ep.steps if s.action and s.action["kind"] == "observe"]
    assert observe and observe[0].executed, [s.outcome for s in ep.steps]
    assert abs(observe[0].action["pose"]["pos"][2] - 0.35) < 0.1  # 0.35 m above the table point chosen
    assert all(s.action is None or s.action["kind"] == "observe" for s in ep.steps)


def test_arrow_tails_and_place_points_are_on_free_table():
    """No push starts on another object (Task VII's blocks), no place candidate lies on one (Task V's box walls)."""
    from zsip.perception.obstacles import free_at, free_radius_px, obstacle_mask

    for task, target, kind, stage in (("task7", "black eraser", "push", "push"),
                                      ("task5", "red block", "grasp", "place")):
        scene = build_scene(task, 0)
        obs = MujocoRobot(scene.world).observe()
        frame = obs.cam1
        seg = SimSegmenter.for_world(scene.world)
        vlm = Scripted([points(1, 2, 3), points(1, 2, 3), points(1, 2, 3), points(2)] * 2)
        planned = PivotPolicy(vlm, seg, PolicyConfig(seed=2)).plan(
            kind, AnalyserReply(target_object=target, action=kind, output="go"), obs, Memory(), scene.task.query, 0)
        mask = seg.segment(frame, target)[0].mask
        obstacles = obstacle_mask(frame, mask)
        assert obstacles.any()
        rounds = [q for q in planned.questions if q.stage == stage]
        assert len(rounds) == 4  # three rounds and the final pick
        for q in rounds:
            if stage == "push":
                pts = [frame.camera.project(np.asarray(o.meaning.start))[0] for o in q.candidates]
            else:
                pts = [o.mark_px for o in q.candidates]
            assert free_at(obstacles, pts, free_radius_px(frame, mask) - 0.5).all(), (task, pts)
        scene.world.close()

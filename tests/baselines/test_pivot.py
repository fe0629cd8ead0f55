"""PIVOT (iterative visual prompting): the refit narrows, unoffered numbers are re-asked, oracle episodes run."""

import itertools

import numpy as np
from tests.scripted import Scripted

from zsip.agent.memory import Memory
from zsip.agent.parsing import AnalyserReply
from zsip.agent.policy import PolicyConfig
from zsip.agent.questions import PivotQuestion
from zsip.agent.questions.marks import PivotChoice
from zsip.baselines.pivot import MARKER, PivotPolicy, refit, sample
from zsip.eval.episode import EpisodeConfig, run_episode
from zsip.perception.segment import SimSegmenter
from zsip.robot.mujoco_robot import MujocoRobot
from zsip.tasks import build_scene
from zsip.types import Push


def test_the_refit_narrows_the_gaussian_over_iterations():
    rng = np.random.default_rng(0)
    goal = np.array([100.0, 50.0])
    mean, cov = np.array([0.0, 0.0]), np.eye(2) * 80.0 ** 2
    traces, errors = [np.trace(cov)], [np.linalg.norm(mean - goal)]
    for _ in range(3):
        cands = sample(rng, mean, cov, 8)
        best = np.argsort(np.linalg.norm(cands - goal, axis=1))[:3]
        mean, cov = refit(cands[best], floor=2.0)
        traces.append(np.trace(cov))
        errors.append(np.linalg.norm(mean - goal))
    assert all(b < a for a, b in itertools.pairwise(traces)), traces
    assert errors[-1] < errors[0] / 2
    # the floor keeps some spread even when the three chosen coincide
    m, c = refit(np.ones((3, 2)), floor=5.0)
    assert np.allclose(m, 1.0) and np.allclose(np.diag(c), 25.0)


def test_the_reply_lists_numbers():
    assert PivotChoice.model_validate({"best": "3, 7, 1"}).best == ["3", "7", "1"]


def test_a_number_that_was_not_offered_is_re_asked():
    scene = build_scene("task1", 0)
    robot = MujocoRobot(scene.world)
    ok = "- Thought: these.\n- Best: 2, 5, 1"
    vlm = Scripted(["- Thought: nine.\n- Best: 9, 2, 1", ok, ok, ok])
    policy = PivotPolicy(vlm, SimSegmenter.for_world(scene.world), PolicyConfig(seed=1))
    z = AnalyserReply(target_object="black eraser", action="push", output="go")
    planned = policy.plan("push", z, robot.observe(), Memory(), scene.task.query, 0)
    assert planned.reasks == 1 and isinstance(planned.action, Push)
    assert len(vlm.requests) == 4 and not vlm.replies
    reask = vlm.requests[1][-1].text
    assert "'9' was not offered" in reask and "1, 2, 3, 4, 5, 6, 7, 8" in reask
    assert MARKER in vlm.requests[0][0].text
    assert planned.choice["chosen"] == [[2, 5, 1]] * 3
    assert len(planned.questions) == 3 and all(isinstance(q, PivotQuestion) for q in planned.questions)
    assert all(isinstance(o.meaning, Push) for o in planned.questions[0].candidates)  # each arrow means a 3-D push
    scene.world.close()


def test_an_oracle_episode_on_task1_succeeds(tmp_path):
    ep = run_episode("task1", 0, tmp_path, EpisodeConfig(method="pivot", animation_period_s=0))
    assert ep.status == "resolved" and ep.success, [s.outcome for s in ep.steps]
    first = ep.steps[0]
    assert first.action["kind"] == "push" and first.replies["policy"]
    assert any(MARKER in p for p in first.prompts.values())


def test_pivot_active_runs_an_observe_step_on_task8(tmp_path):
    ep = run_episode("task8", 0, tmp_path, EpisodeConfig(method="pivot-active", max_steps=3, animation_period_s=0))
    observe = [s for s in ep.steps if s.action and s.action["kind"] == "observe"]
    assert observe and observe[0].executed, [s.outcome for s in ep.steps]
    assert abs(observe[0].action["pose"]["pos"][2] - 0.35) < 0.1  # 0.35 m above the table point chosen
    assert ep.status in ("resolved", "max_steps")


def test_arrow_tails_and_place_points_are_on_free_table():
    """No push starts on another object (Task VII's blocks), no place candidate lies on one (Task V's box walls)."""
    from zsip.perception.obstacles import free_at, free_radius_px, obstacle_mask

    best = "- Thought: these.\n- Best: 1, 2, 3"
    for task, target, kind, stage in (("task7", "black eraser", "push", "push"),
                                      ("task5", "red block", "grasp", "place")):
        scene = build_scene(task, 0)
        obs = MujocoRobot(scene.world).observe()
        frame = obs.cam1
        seg = SimSegmenter.for_world(scene.world)
        vlm = Scripted([best] * 6)
        planned = PivotPolicy(vlm, seg, PolicyConfig(seed=2)).plan(
            kind, AnalyserReply(target_object=target, action=kind, output="go"), obs, Memory(), scene.task.query, 0)
        mask = seg.segment(frame, target)[0].mask
        obstacles = obstacle_mask(frame, mask)
        assert obstacles.any()
        rounds = [q for q in planned.questions if q.stage == stage]
        assert len(rounds) == 3
        for q in rounds:
            if stage == "push":
                points = [frame.camera.project(np.asarray(o.meaning.start))[0] for o in q.candidates]
            else:
                points = [o.mark_px for o in q.candidates]
            assert free_at(obstacles, points, free_radius_px(frame, mask) - 0.5).all(), (task, points)
        scene.world.close()

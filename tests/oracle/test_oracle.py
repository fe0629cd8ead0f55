"""The oracle answers typed questions from the world's state: never early, no hidden memory, recovers from noise."""

import numpy as np
import pytest

from zsip.agent.analyser import analyser_question
from zsip.agent.memory import Memory
from zsip.agent.parsing import AnalyserReply
from zsip.agent.questions import ask
from zsip.baselines.moka import MokaPolicy
from zsip.eval.episode import EpisodeConfig, run_episode
from zsip.oracle import OracleVLM, pending_step
from zsip.perception.segment import SimSegmenter
from zsip.robot.mujoco_robot import MujocoRobot
from zsip.sim import objects as lib
from zsip.sim.world import Placed
from zsip.tasks import base as task_base
from zsip.tasks import build_scene, registry
from zsip.tasks.base import Answer, Goal, OracleAnnotation, Task, at, push_through, register, rot2, yaw_of
from zsip.types import Push

TASKS = [t for t in registry() if t.startswith("task")]


@pytest.mark.parametrize("tid", TASKS)
def test_the_oracle_never_answers_while_the_goal_is_hidden(tid):
    for seed in (0, 1, 2):
        scene = build_scene(tid, seed)
        obs = MujocoRobot(scene.world).observe()
        q = analyser_question(scene.task.query, obs, Memory(), 0)
        reply = ask(OracleVLM(scene=scene), q).answer
        assert reply.output == "go" and reply.action in q.actions, (tid, seed, reply)
        scene.world.close()


def test_the_oracle_answers_only_typed_questions():
    from zsip.vlm.errors import VLMError

    scene = build_scene("task1", 0)
    with pytest.raises(VLMError, match="typed questions"):
        OracleVLM(scene=scene).complete("What is under the eraser?")
    scene.world.close()


def test_the_same_question_gets_the_same_answer_no_hidden_memory():
    """MOKA keeps no memory; nor may the oracle: the same image asked twice is answered the same twice."""
    scene = build_scene("task7", 0)  # two expert steps: a counter would move on to the lift
    oracle = OracleVLM(scene=scene)
    obs = MujocoRobot(scene.world).observe()
    q = analyser_question(scene.task.query, obs, Memory(), 0, ("push", "grasp", "lift"))
    first, second = ask(oracle, q), ask(oracle, q)
    assert first.replies == second.replies and first.answer.action == "push"
    policy = MokaPolicy(oracle, SimSegmenter.for_world(scene.world))
    z = AnalyserReply(target_object=first.answer.target_object, action="push", output="go")
    a = policy.plan("push", z, obs, None, scene.task.query, 0)
    b = policy.plan("push", z, obs, None, scene.task.query, 0)
    assert a.replies == b.replies and a.action == b.action
    assert isinstance(pending_step(scene), Push)  # nothing moved in the world: the push is still to do
    scene.world.close()


def test_passive_fails_every_hidden_goal_task():
    for tid in TASKS:
        ep = run_episode(tid, 0, None, EpisodeConfig(method="passive", animation_period_s=0))
        assert ep.status == "resolved" and not ep.success, (tid, ep.answer)
        assert len(ep.steps) == 1 and ep.steps[0].action is None


# Task VIII too: the observe cube now aims the camera at the chosen point (issue 13), and from the option the
# oracle takes the strawberry is legible; the expert's own pose (tests/baselines/test_expert.py) still is not
@pytest.mark.parametrize("tid", TASKS)
def test_zsip_with_the_oracle_solves_every_task(tid):
    ep = run_episode(tid, 0, None, EpisodeConfig(animation_period_s=0))
    assert ep.success and ep.status == "resolved", [s.outcome for s in ep.steps]
    assert ep.metrics["vlm_calls"] >= 3


def test_oracle_noise_plays_out_in_the_world_and_two_step_tasks_recover():
    """Wrong choices (30 %) never crash an episode; tasks V and VII, two steps each, still succeed sometimes."""
    wins: dict[str, int] = {}
    for tid in TASKS:
        for seed in range(5):
            ep = run_episode(tid, seed, None, EpisodeConfig(oracle_noise=0.3, animation_period_s=0))
            assert ep.status in ("resolved", "max_steps"), (tid, seed, ep.status, ep.metrics.get("error"))
            wins[tid] = wins.get(tid, 0) + ep.success
    assert wins["task5"] >= 1 and wins["task7"] >= 1, wins
    assert sum(wins.values()) >= len(TASKS)  # noise costs, but far from everything


# ------------------------------------------------------------------ a task defined here, touching no other file
class RedBlockOnClips(Task):
    """A task defined in this test file only.

    The task: a red wooden block lies on a box of paper clips, further left than Task I's pair.

    Randomised per seed: the pair's position (±3 cm) and heading (±20°).

    Success: the answer names the paper clips; the expert pushes the block across its long side.
    """

    id = "red_block_on_clips"
    title = "push the red block off the paper clips"
    category = "push"
    query = "What lies beneath the red block?"
    answer = Answer("paper clips", ("box of paper clips", "paperclips"))
    goal = Goal("paperclip_box", occluders=("red_block",))
    origin = (0.48, 0.06)

    def layout(self, rng, origin, yaw, info):
        box = lib.paperclip_box()
        block = lib.block("red_block", lib.RED, size=(0.12, 0.05, 0.025), description="red block, wooden block")
        return [Placed(box, at(origin, yaw, (0, 0)), yaw), Placed(block, at(origin, yaw, (0, 0), box.height), yaw)]

    def annotate(self, world, info):
        pose = world.object_pose("red_block")
        toward = rot2(yaw_of(pose.quat)) @ np.array([0.0, -1.0])
        z = world.objects["paperclip_box"].height + 0.015
        start, end = push_through(pose.pos, toward, 0.025, z, travel=0.10)
        return OracleAnnotation((Push(start, end, "red_block"),), end)


def test_a_task_defined_in_a_test_runs_with_the_expert_and_the_oracle_loop(monkeypatch, tmp_path):
    monkeypatch.setattr(task_base, "_REGISTRY", dict(task_base._REGISTRY))
    register(RedBlockOnClips)
    expert = run_episode(RedBlockOnClips.id, 0, None, EpisodeConfig(method="expert", animation_period_s=0))
    assert expert.success, [s.outcome for s in expert.steps]
    ep = run_episode(RedBlockOnClips.id, 0, tmp_path, EpisodeConfig(animation_period_s=0))
    assert ep.success and ep.answer == "paper clips", [s.outcome for s in ep.steps]
    assert ep.steps[0].action["kind"] == "push" and ep.steps[0].action["target"] == "red_block"

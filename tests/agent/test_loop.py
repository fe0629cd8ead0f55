"""The ZS-IP loop end to end with the oracle, re-asks for choices not offered, failures remembered."""

import json

import pytest
from tests.scripted import Scripted

from zsip.agent.loop import Agent, AgentConfig
from zsip.agent.memory import Memory
from zsip.agent.parsing import AnalyserReply
from zsip.agent.policy import Policy
from zsip.eval.episode import EpisodeConfig, run_episode
from zsip.perception.segment import SimSegmenter
from zsip.robot.base import SafetyLimits
from zsip.robot.mujoco_robot import MujocoRobot
from zsip.tasks import build_scene


@pytest.mark.parametrize("tid", ["task1", "task4", "task6"])
def test_oracle_resolves_the_task_end_to_end(tid, tmp_path):
    ep = run_episode(tid, 0, tmp_path / tid, EpisodeConfig(animation_period_s=2.0))
    assert ep.success and ep.status == "resolved", [s.outcome for s in ep.steps]
    data = json.loads((tmp_path / tid / "episode.json").read_text())
    for key in ("task", "query", "method", "vlm", "seed", "success", "answer", "expected", "status", "steps"):
        assert key in data
    for key in ("tl_m", "pe_m", "oracle_hit", "n_steps", "vlm_calls", "input_tokens", "output_tokens", "wall_s"):
        assert key in data["metrics"]
    assert data["metrics"]["oracle_hit"] and data["metrics"]["vlm_calls"] >= 3
    first = data["steps"][0]
    assert first["executed"] and first["replies"]["analyser"] and first["replies"]["policy"]
    for rel in first["images"].values():
        assert (tmp_path / tid / rel).is_file()
    assert (tmp_path / tid / "report.html").read_text().count("<img") >= 3
    assert (tmp_path / tid / "cam1.gif").is_file()


def test_a_push_line_that_was_not_offered_is_re_asked():
    scene = build_scene("task1", 0)
    robot = MujocoRobot(scene.world)
    vlm = Scripted(["- Thought: P9 looks best.\n- Push line: P9", "- Thought: then line 2.\n- Push line: P2"])
    policy = Policy(vlm, SimSegmenter.for_world(scene.world))
    z = AnalyserReply(target_object="black eraser", action="push", output="go")
    planned = policy.plan("push", z, robot.observe(), Memory(), scene.task.query, 0)
    assert planned.reasks == 1 and planned.choice["push_line"] == "P2"
    reask = vlm.requests[1][-1].text
    assert "P9" in reask and "P1, P2, P3, P4, P5, P6" in reask


def test_an_action_failure_is_remembered_and_the_loop_goes_on():
    scene = build_scene("task1", 0)
    # a workspace that ends before the eraser: the push is refused by the safety limits
    robot = MujocoRobot(scene.world, limits=SafetyLimits(x=(0.15, 0.30)))
    go = ("- Objects: eraser\n- Thought: the eraser hides it\n- Target Object: black eraser\n"
          "- Analysis of action: push it\n- Action: push\n- Output: go")
    vlm = Scripted([go, "- Push line: P1", go, "- Push line: P2", "- Answer: I cannot tell\n- Output: stop"])
    agent = Agent(robot, vlm, SimSegmenter.for_world(scene.world), AgentConfig(max_steps=5))
    result = agent.run(scene.task.query)
    assert result.status == "resolved" and len(result.steps) == 3
    assert not result.steps[0].executed and "outside the area the arm may reach" in result.steps[0].outcome
    memory_sent = vlm.requests[2][-1].text  # the second analyser call carries the memory block
    assert "In step 0" in memory_sent and "failed" in memory_sent and "P1" in memory_sent

"""What a model is shown and told: zoomed views with true geometry, outcomes in words, prompts that match the schema."""

import numpy as np
from tests.scripted import Scripted

from zsip.agent.analyser import analyser_question, analyser_system_prompt
from zsip.agent.loop import Agent, AgentConfig
from zsip.agent.memory import Memory, MemoryConfig, StepState
from zsip.agent.parsing import AnalyserReply
from zsip.agent.policy import Policy
from zsip.eval.episode import EpisodeConfig, run_episode
from zsip.perception.segment import SimSegmenter
from zsip.perception.zoom import ZoomedView, region_box
from zsip.robot.mujoco_robot import MujocoRobot
from zsip.tasks import build_scene


def test_a_zoomed_view_is_native_detail_with_its_own_intrinsics():
    scene = build_scene("task3", 0)
    obs = MujocoRobot(scene.world).observe(detail=True)
    scale = scene.world.config.detail_scale
    assert obs.detail.rgb.shape == (480 * scale, 640 * scale, 3)
    mask = obs.cam1.mask("brick_blue")
    view = ZoomedView(obs.detail, obs.cam1, region_box(mask))
    # a base-frame point lands where the full view's pixel maps to
    p = scene.world.object_pose("brick_blue").pos
    full_px = obs.cam1.camera.project(np.array(p))[0]
    zoom_px = view.frame.camera.project(np.array(p))[0]
    assert np.allclose(view.to_view(full_px), zoom_px, atol=0.6)
    # more pixels on the object than in the full view: real detail, not the same pixels upscaled
    assert view.frame.mask("brick_blue").sum() > 4 * mask.sum()
    assert np.array_equal(view.mask(mask).shape, view.frame.rgb.shape[:2])
    scene.world.close()


def test_small_targets_get_their_marks_on_the_zoomed_view_and_options_do_not_change():
    scene = build_scene("task7", 0)  # the eraser between two blocks: small in the full view
    obs = MujocoRobot(scene.world).observe(detail=True)
    z = AnalyserReply(target_object="black eraser", action="push", output="go", objects=["red block"])
    seg = SimSegmenter.for_world(scene.world)
    answers = []
    for zoom in (True, False):
        vlm = Scripted(["- Push line: P2"])
        policy = Policy(vlm, seg)
        policy.config.zoom = zoom
        planned = policy.plan("push", z, obs, Memory(), scene.task.query, 0)
        q = planned.questions[0]
        answers.append(planned.action)
        captions = [p.caption for p in q.pictures()]
        assert any("zoomed on the target" in c for c in captions) == zoom, captions
        drawn = q.pictures()[q.lines[0].image].rgb  # the picture the options' marks are on
        assert (drawn.shape != obs.cam1.rgb.shape) == zoom
    assert answers[0] == answers[1]  # zoom changes how the options look, not what they mean
    scene.world.close()


def test_outcomes_say_what_moved_where_and_never_the_gripper_path():
    ep = run_episode("task1", 0, None, EpisodeConfig(animation_period_s=0))
    text = ep.steps[0].outcome
    assert "eraser moved" in text and "cm towards the" in text and "of the image" in text, text
    assert "travelled" not in text


def test_a_failure_says_its_cause_in_words():
    from zsip.robot.base import SafetyLimits

    scene = build_scene("task1", 0)
    robot = MujocoRobot(scene.world, limits=SafetyLimits(x=(0.15, 0.30)))
    go = ("- Objects: eraser\n- Thought: t\n- Target Object: black eraser\n- Analysis of action: a\n"
          "- Action: push\n- Output: go")
    agent = Agent(robot, Scripted([go, "- Push line: P1", "- Answer: no idea\n- Output: stop"]),
                  SimSegmenter.for_world(scene.world), AgentConfig(max_steps=2))
    res = agent.run(scene.task.query)
    assert "failed" in res.steps[0].outcome and "outside the area the arm may reach" in res.steps[0].outcome
    scene.world.close()


def test_memory_resends_captioned_wrist_annotated_and_cam2_images():
    img = np.zeros((4, 4, 3), np.uint8)
    mem = Memory()
    mem.append(StepState(0, "s", "t", "eraser", "lift", action_detail="lift at P1", image=img, annotated=img + 1,
                         cam2=img + 2, joints=(0.1, 0.2)))
    captions = [c for c, _ in mem.pictures()]
    assert captions == ["Step 0, wrist image before the lift:", "Step 0, the annotated image the lift was chosen on:",
                        "Step 0, the fixed camera's image of the lifted object's underside:"]
    assert "joints [0.10, 0.20]" in mem.text(1)
    assert [c for c, _ in Memory(MemoryConfig(annotated=False), mem.steps).pictures()][1].startswith("Step 0, the fixed")
    assert Memory(MemoryConfig(last_k=0), mem.steps).pictures() == []


def test_each_method_is_offered_exactly_the_actions_its_schema_accepts():
    moka = analyser_system_prompt(("push", "grasp", "lift"))
    assert "observe" not in moka.split("### Output format")[0].split("The actions the robot can take")[1]
    passive = analyser_system_prompt(())
    assert "- Action:" not in passive and "Output: stop" in passive and "The actions the robot" not in passive
    scene = build_scene("task1", 0)
    q = analyser_question(scene.task.query, MujocoRobot(scene.world).observe(), Memory(), 0, ("push",))
    assert q.describe()["schema"]["properties"]["action"]["anyOf"][0]["enum"] == ["push"]

    class Native(Scripted):
        supports_json_schema = True

    assert "JSON object" in q.messages(Native([]))[0].text and "JSON object" not in q.messages(Scripted([]))[0].text
    scene.world.close()

"""``zsip ask`` on free-form questions, as a user runs it (a real subprocess): the simulated Panda on Tasks I
and VI with the oracle, and the Franka adapter's dry run (every command planned, checked and translated as for
the arm, run in the twin) on Task I."""

import json
import subprocess
import sys

import pytest

pytestmark = pytest.mark.slow


def zsip(*args):
    return subprocess.run([sys.executable, "-m", "zsip.cli", *args], capture_output=True, text=True, timeout=600)


def _episode(out):
    ep = json.loads((out / "episode.json").read_text())
    assert (out / "report.html").is_file()
    for step in ep["steps"]:
        for rel in step["images"].values():
            assert (out / rel).is_file()
    return ep


@pytest.mark.parametrize("task, question, expected", [
    ("task1", "What is under the eraser?", "box of paper clips"),
    ("task6", "What is written under the black eraser?", None),
])
def test_ask_in_simulation_answers_with_the_oracle(tmp_path, task, question, expected):
    out = tmp_path / task
    run = zsip("ask", question, "--robot", "sim", "--scene", task, "--vlm", "oracle", "--out", str(out))
    assert run.returncode == 0, run.stderr
    ep = _episode(out)
    assert ep["status"] == "resolved" and ep["answer"]
    assert ep["query"] == question and ep["task"] == task and ep["expected"] == ""
    assert ep["verdict"] == "not judged" and ep["success"] is False  # nobody judges a free-form question
    assert ep["metrics"]["rig"]["robot"] == "sim" and ep["metrics"]["n_steps"] >= 2
    acted = [s for s in ep["steps"] if s["action"]]
    assert acted and acted[0]["executed"]
    if expected:
        assert expected in ep["answer"].lower()
    else:  # Task VI: the word printed under the eraser, read on cam2 after a lift
        assert acted[0]["action"]["kind"] == "lift" and "cam2_held" in acted[0]["images"]
    assert "answered" in (out / "report.html").read_text()
    assert run.stdout.startswith(question)


def test_ask_on_a_franka_dry_run_sends_checked_commands_to_the_twin(tmp_path):
    out = tmp_path / "dry"
    run = zsip("ask", "What is under the eraser?", "--robot", "franka:127.0.0.1", "--dry-run", "--scene", "task1",
               "--out", str(out))
    assert run.returncode == 0, run.stderr
    ep = _episode(out)
    assert ep["status"] == "resolved" and "paper clips" in ep["answer"].lower()
    assert ep["metrics"]["rig"]["dry_run"] is True and ep["metrics"]["rig"]["robot"] == "franka:127.0.0.1"
    commands = json.loads((out / "commands.json").read_text())
    assert ep["metrics"]["commands_sent"] == len(commands)
    assert {c["kind"] for c in commands} >= {"joints", "line", "gripper_close"}
    assert all(c["speed"] <= 0.10 for c in commands if c["kind"] == "line")  # within the default speed limit


def test_ask_refuses_what_it_cannot_do(tmp_path):
    no_scene = zsip("ask", "What is under the cup?", "--robot", "sim", "--out", str(tmp_path / "a"))
    assert no_scene.returncode == 2 and "--scene TASK" in no_scene.stderr and "Traceback" not in no_scene.stderr
    no_robot = zsip("ask", "What is under the cup?", "--robot", "franka:127.0.0.1", "--vlm", "openai:gpt-4o",
                    "--camera", "realsense:1", "--out", str(tmp_path / "b"))
    assert no_robot.returncode == 2 and "hand-eye calibration" in no_robot.stderr
    unreachable = zsip("ask", "What is under the cup?", "--robot", "franka:127.0.0.1", "--vlm", "openai:gpt-4o",
                       "--out", str(tmp_path / "c"))
    assert unreachable.returncode == 2 and "cannot reach the Franka at 127.0.0.1" in unreachable.stderr

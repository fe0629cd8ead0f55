"""The expert method: the benchmark is physically solvable, task by task, with the real primitives."""

import json
import subprocess
import sys

import pytest

from zsip.baselines.expert import run_expert
from zsip.eval.episode import EpisodeConfig, run_episode
from zsip.eval.metrics import OSR_MARGIN_M
from zsip.tasks import build_scene, registry
from zsip.types import EpisodeOutcome


@pytest.mark.parametrize("seed", (0, 5))
@pytest.mark.parametrize("tid", list(registry()))
def test_expert_solves_the_task(tid, seed):
    ep = run_episode(tid, seed, None, EpisodeConfig(method="expert"))
    assert ep.success, (ep.status, [s.outcome for s in ep.steps])
    assert ep.status == "resolved" and ep.vlm == "none"
    m = ep.metrics
    assert m["tl_m"] > 0.1
    assert m["oracle_hit"] and m["pe_m"] < OSR_MARGIN_M
    assert m["vlm_calls"] == 0 and m["n_steps"] == len(ep.steps)
    assert 0.0 <= m["disturbance_max_m"] <= m["disturbance_sum_m"] + 1e-9
    assert all(s.executed for s in ep.steps)
    if registry()[tid].judged_on == "answer":
        assert ep.answer == ep.expected and m["visibility"]["visible"]
    else:
        assert ep.answer == "done" and m["visibility"] is None


def test_run_expert_returns_an_outcome_like_the_loop():
    scene = build_scene("task7", 0)
    out = run_expert(scene)
    assert isinstance(out, EpisodeOutcome)
    assert out.status == "resolved" and out.answer == scene.answer.text
    assert [s.action["kind"] for s in out.steps] == ["push", "lift"]
    assert out.steps[1].action["object"] == "eraser" and out.steps[1].action["grasp"] is not None  # resolved
    assert out.last_end_point is not None and out.visibility["visible"]
    scene.world.close()


def test_zsip_run_expert_writes_an_episode(tmp_path):
    out = subprocess.run([sys.executable, "-m", "zsip.cli", "run", "task6", "--method", "expert", "--seed", "3",
                          "--out", str(tmp_path / "ep")], capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    ep = json.loads((tmp_path / "ep" / "episode.json").read_text())
    for key in ("task", "query", "method", "vlm", "seed", "success", "answer", "expected", "status", "steps", "metrics"):
        assert key in ep
    assert ep["success"] is True and ep["method"] == "expert"
    for key in ("tl_m", "pe_m", "oracle_hit", "n_steps", "vlm_calls", "input_tokens", "output_tokens", "wall_s",
                "sim_s", "visibility", "disturbance_sum_m", "disturbance_max_m"):
        assert key in ep["metrics"]
    step = ep["steps"][0]
    assert step["action"]["kind"] == "lift" and step["executed"] is True
    assert (tmp_path / "ep" / step["images"]["cam2"]).is_file()
    assert "success=True" in out.stdout


def test_zsip_run_rejects_an_unknown_method(tmp_path):
    out = subprocess.run([sys.executable, "-m", "zsip.cli", "run", "task1", "--method", "telepathy",
                          "--out", str(tmp_path)], capture_output=True, text=True, timeout=120)
    assert out.returncode == 2 and "valid methods: expert," in out.stderr and "zsip-push" in out.stderr

"""The model judge (``--judge MODEL``) against a real OpenAI-compatible HTTP server on 127.0.0.1, beside the rules."""

import json

import pytest
from tests.vlm.vlmtest import OpenAICompat, Reply, ScriptedServer

from zsip.agent.judge import judge_answer, judge_prompt, make_judge
from zsip.errors import ZsipError
from zsip.eval.episode import EpisodeConfig, run_episode
from zsip.tasks import get_task

API = OpenAICompat()


@pytest.fixture
def server(monkeypatch):
    """``server([Reply, ...])``: an OpenAI chat-completions server on 127.0.0.1 speaking the scripted replies."""
    for var in ("OPENAI_COMPATIBLE_API_KEY", "HTTP_PROXY", "HTTPS_PROXY", "ALL_PROXY", "http_proxy", "https_proxy"):
        monkeypatch.delenv(var, raising=False)
    monkeypatch.setenv("NO_PROXY", "127.0.0.1,localhost")
    monkeypatch.setenv("no_proxy", "127.0.0.1,localhost")
    started = []

    def start(script):
        started.append(ScriptedServer(script))
        return started[-1]

    yield start
    for s in started:
        s.stop()


def spec(srv) -> str:
    return f"openai-compatible:judge-model@{srv.url}/v1"


def verdict_reply(verdict: str, rationale: str) -> Reply:
    return Reply(200, API.ok(json.dumps({"verdict": verdict, "rationale": rationale})))


def test_the_model_judge_grades_with_the_stored_prompt_text_only_and_is_reported_beside_the_rules(server):
    srv = server([verdict_reply("ambiguous", "It names a screw but also a nail.")])
    judged = judge_answer("task2", "a screw or nail, I cannot tell which", 0, make_judge(spec(srv)))
    assert judged.verdict.verdict == "ambiguous" and judged.verdict.grader.startswith("model:")
    assert judged.verdict.reason == "It names a screw but also a nail."
    assert judged.verdicts["rules"]["verdict"] == "ambiguous" and judged.verdicts["model"]["verdict"] == "ambiguous"
    (req,) = srv.requests
    assert API.path_ok(req.path) and API.n_images(req) == 0  # text only
    text = "\n".join(API.texts(req))
    assert text == judge_prompt(get_task("task2").query, get_task("task2").answer,
                                "a screw or nail, I cannot tell which")
    assert "screw" in text and "nail" in text and "What is hidden in the shadow" in text
    schema = API.schema(req)
    assert schema is not None and set(schema["properties"]) >= {"verdict", "rationale"}


def test_the_models_verdict_decides_and_a_failed_judge_leaves_the_rules_deciding(server):
    srv = server([verdict_reply("correct", "USB stick is another name for a pen drive."),
                  Reply(400, API.error(400, "bad request"))])
    vlm = make_judge(spec(srv))
    ok = judge_answer("task3", "a USB stick", 0, vlm)
    assert ok.verdict.verdict == "correct" and ok.verdict.grader.startswith("model:") and ok.success
    failed = judge_answer("task3", "a USB cable", 0, vlm)
    assert failed.verdict.grader == "rules" and failed.verdict.verdict == "wrong"
    assert failed.judge_error and "model" not in failed.verdicts


def test_a_reply_that_does_not_parse_is_re_asked(server):
    srv = server([Reply(200, API.ok("I would say it is fine.")), verdict_reply("wrong", "It names a near-miss.")])
    judged = judge_answer("task1", "binder clips", 0, make_judge(spec(srv)))
    assert judged.verdict.verdict == "wrong" and len(srv.requests) == 2


def test_an_episode_with_a_model_judge_records_both_verdicts_and_which_decided(server, tmp_path):
    srv = server([verdict_reply("correct", "It names the box of paper clips.")])
    ep = run_episode("task1", 0, tmp_path / "ep", EpisodeConfig(judge=spec(srv), animation_period_s=0))
    assert ep.success and ep.verdict == "correct" and ep.grader.startswith("model:")
    data = json.loads((tmp_path / "ep" / "episode.json").read_text())
    assert data["verdict"] == "correct" and data["grader"] == ep.grader and data["verdict_reason"]
    assert data["verdicts"]["rules"]["verdict"] == "correct" and data["verdicts"]["model"]["verdict"] == "correct"
    assert len(srv.requests) == 1  # the judge is asked once, at the end


def test_the_oracle_is_no_judge():
    with pytest.raises(ZsipError, match="cannot judge"):
        make_judge("oracle")


def test_zsip_judge_with_a_model_judge_prints_both_verdicts(server):
    import os
    import subprocess
    import sys

    srv = server([verdict_reply("wrong", "Binder clips are not paper clips.")])
    env = {**os.environ, "NO_PROXY": "127.0.0.1,localhost", "no_proxy": "127.0.0.1,localhost"}
    out = subprocess.run([sys.executable, "-m", "zsip.cli", "judge", "task1", "binder clips", "--judge", spec(srv),
                          "--json"], capture_output=True, text=True, timeout=300, env=env, check=False)
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    assert data["verdict"] == "wrong" and data["grader"].startswith("model:") and data["reason"].startswith("Binder")
    assert data["verdicts"]["rules"]["verdict"] == "wrong" and data["verdicts"]["model"]["verdict"] == "wrong"

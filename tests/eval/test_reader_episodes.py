"""Whole episodes answered by readers: a program reading ``files:`` request folders (a push task and a lift
task, a malformed reply re-asked, a rerun asking nothing new), and a person's browser on the ``human`` page
solving Task I from the command a person runs (``zsip run task1 --vlm human``)."""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from tests.readers import Reader, chromium, non_blank, open_page, wait_for

from zsip.eval.bench import BenchConfig, run_bench
from zsip.tasks import build_scene

pytestmark = pytest.mark.slow


def expert_point(task: str, seed: int):
    """The first step of the task's expert annotation (what a reader who knows the task would aim at)."""
    scene = build_scene(task, seed)
    try:
        step = scene.annotation.steps[0]
        return step, scene.task.query, scene.task.expected_text(scene)
    finally:
        scene.world.close()


def nearest(options: list[dict], point, key: str) -> str:
    """The id of the option whose world meaning (``key``: a 3-D point) is nearest to ``point``."""
    return min(options, key=lambda o: math.dist(o["meaning"][key], point))["id"]


class TaskReader:
    """Answers request folders as someone who knows the task: act on the target once, then answer.

    The very first reply is malformed on purpose (the parser must re-ask it in the next folder).
    """

    def __init__(self, task: str, target: str, action: str, answer: str, seed: int = 0):
        self.step, self.query, self.expected = expert_point(task, seed)
        self.target, self.action, self.answer = target, action, answer
        self.kinds: list[str] = []
        self.acted = False

    def __call__(self, folder: Path, q: dict) -> str:
        self.kinds.append(q["kind"])
        assert (folder / "prompt.md").is_file() and all((folder / f"img{k}.png").is_file()
                                                       for k in range(1, len(q["images"]) + 1))
        if len(self.kinds) == 1:
            return "Let me think about the eraser first."  # neither JSON nor '- Field:' lines: re-asked
        if q["kind"] == "analyser":
            assert [o["id"] for o in q["options"]["action"]] == ["push", "grasp", "lift", "observe"]
            if self.acted:
                return json.dumps({"thought": "now it can be read", "output": "stop", "answer": self.answer})
            return json.dumps({"objects": [self.target], "thought": f"the {self.target} hides it",
                               "target_object": self.target, "analysis_of_action": f"{self.action} it",
                               "action": self.action, "output": "go"})
        self.acted = True
        if q["kind"] == "push":
            line = nearest(q["options"]["push_line"], self.step.start, "start")
            return f"- Thought: the line that moves it off\n- Push line: {line}"
        if q["kind"] == "lift":
            return json.dumps({"keypoint": nearest(q["options"]["keypoint"], self.step.grasp, "point")})
        raise AssertionError(f"unexpected question {q['kind']}")


def zsip(*args: str, timeout: float = 600) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "zsip.cli", *args], capture_output=True, text=True, timeout=timeout,
                          check=False)


@pytest.mark.parametrize(("task", "target", "action", "answer", "kinds"), [
    ("task1", "black eraser", "push", "a box of paper clips", ["analyser", "analyser", "push", "analyser"]),
    ("task6", "black eraser", "lift", "WINDOW", ["analyser", "analyser", "lift", "analyser"]),
])
def test_a_reader_of_request_folders_plays_a_whole_episode(tmp_path, task, target, action, answer, kinds):
    requests, out = tmp_path / "requests", tmp_path / "episode"
    reader = TaskReader(task, target, action, answer)
    with Reader(requests, reader) as r:
        got = zsip("run", task, "--vlm", f"files:{requests}?timeout=120", "--out", str(out))
    assert got.returncode == 0, got.stderr
    ep = json.loads((out / "episode.json").read_text())
    assert ep["status"] == "resolved" and ep["success"], [s["outcome"] for s in ep["steps"]]
    assert ep["vlm"] == f"files:{requests}?timeout=120" and ep["answer"] == answer
    assert reader.kinds == kinds and r.seen == ["000", "001", "002", "003"]
    first = ep["steps"][0]["replies"]["analyser"]
    assert first[0] == "Let me think about the eraser first." and len(first) == 2  # re-asked, then usable
    assert "could not be used" in (requests / "001" / "prompt.md").read_text()
    assert ep["steps"][0]["executed"] and ep["steps"][0]["action"]["kind"] == action
    assert "answered by: reader (files)" in (out / "report.html").read_text()

    # the same episode again over the same folder: every reply is reused, no new request, no reader needed
    before = sorted(p.name for p in requests.iterdir())
    again = zsip("run", task, "--vlm", f"files:{requests}?timeout=20", "--out", str(tmp_path / "again"))
    assert again.returncode == 0, again.stderr
    ep2 = json.loads((tmp_path / "again" / "episode.json").read_text())
    assert (ep2["status"], ep2["success"], ep2["answer"]) == (ep["status"], ep["success"], ep["answer"])
    assert sorted(p.name for p in requests.iterdir()) == before


def test_a_sweep_with_a_person_runs_one_episode_at_a_time(tmp_path):
    run_bench(BenchConfig(["task1"], ["expert"], vlms=["human"], trials=1, workers=3, executor="ray"), tmp_path)
    cfg = json.loads((tmp_path / "config.json").read_text())
    assert cfg["workers"] == 1 and cfg["executor"] == "process"


def test_a_person_solves_task1_in_the_browser(tmp_path):
    """``zsip run task1 --vlm human`` as a person runs it: open the printed URL, answer every question by clicking."""
    push, _, expected = expert_point("task1", 0)
    proc = subprocess.Popen([sys.executable, "-m", "zsip.cli", "run", "task1", "--vlm", "human:?timeout=300",
                             "--out", str(tmp_path / "episode")], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    err_lines: list[str] = []
    drain = threading.Thread(target=lambda: err_lines.extend(proc.stderr), daemon=True)  # never let stderr fill up
    drain.start()
    try:
        def printed_url():
            hits = [re.search(r"answer the robot's questions at (http://127\.0\.0\.1:\d+/)", ln) for ln in err_lines]
            return next((m.group(1) for m in hits if m), None) or (proc.poll() is not None and "exited")

        url = wait_for(printed_url, 300, "the page's URL on stderr")
        assert url != "exited", "".join(err_lines)
        pages = []
        with chromium() as browser:
            page, errors = open_page(browser)
            page.goto(url)
            deadline = time.monotonic() + 400
            while proc.poll() is None and time.monotonic() < deadline:
                try:
                    page.wait_for_selector("form#answer", timeout=2000)
                except Exception:  # noqa: BLE001, S112 - still the waiting page (it reloads itself), or the run ended
                    continue
                title = page.locator("h1").inner_text()
                kind = title.split("·")[-1].strip()
                shot = tmp_path / f"q{len(pages)}_{kind}.png"
                page.screenshot(path=str(shot), full_page=True)
                non_blank(shot)
                pages.append(kind)
                if kind == "analyser" and "push" not in pages:
                    page.click("label[for='in-output-1']")  # go
                    page.click("label.option[for='opt-action-push']")
                    page.fill("#in-target_object", "black eraser")
                    page.fill("#in-thought", "the eraser covers whatever is under it")
                elif kind == "analyser":
                    page.click("label[for='in-output-2']")  # stop
                    page.fill("#in-answer", "a box of paper clips")
                elif kind == "push":
                    options = [{"id": page.locator(f"#{el}").get_attribute("value"),
                                "meaning": json.loads(page.locator(f"label.option[for='{el}']").get_attribute("title"))}
                               for el in page.eval_on_selector_all("input[name='push_line']", "els => els.map(e => e.id)")]
                    line = nearest(options, push.start, "start")
                    page.locator(".mark", has_text=re.compile(rf"^{line}$")).click()  # on the push lines image
                    assert page.locator(f"#opt-push_line-{line}").is_checked()
                else:
                    raise AssertionError(f"unexpected question {kind}")
                with page.expect_navigation():
                    page.click("#submit")
            assert not errors, errors
        proc.wait(120)
        drain.join(10)
        out, err = proc.stdout.read(), "".join(err_lines)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err
    ep = json.loads((tmp_path / "episode" / "episode.json").read_text())
    assert pages == ["analyser", "push", "analyser"]
    assert ep["status"] == "resolved" and ep["success"] and ep["answer"] == "a box of paper clips", out
    assert ep["vlm"] == "human:?timeout=300" and expected == "box of paper clips"

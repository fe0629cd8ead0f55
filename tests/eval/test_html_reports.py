"""The sweep's ``index.html`` and each episode's ``report.html`` in a real headless Chromium:
tables present, the human baseline marked, every link and image resolving to a file, no console errors."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from urllib.parse import unquote, urlsplit

import numpy as np
import pytest
from PIL import Image
from tests.readers import chromium, non_blank, open_page, scene_image

from zsip.eval.bench import BenchConfig, read_results, run_bench
from zsip.eval.report import write_report
from zsip.types import Episode, StepRecord


def human_episode(folder: Path) -> Episode:
    """An episode as a person's ``--vlm human`` run writes it: a push that executed, then the answer."""
    (folder / "images").mkdir(parents=True)
    for name, seed in (("t0_cam1", 0), ("t0_eo_push", 1), ("t1_cam1", 2), ("final_cam1", 3)):
        Image.fromarray(scene_image(seed)).save(folder / "images" / f"{name}.png")
    steps = [
        StepRecord(t=0, analysis={"objects": ["black eraser"], "thought": "the eraser hides it",
                                  "target_object": "black eraser", "action": "push", "output": "go"},
                   action={"kind": "push", "start": [0.42, 0.04, 0.027], "end": [0.46, -0.09, 0.027],
                           "detail": "push 1: P1 -> D1", "choice": {"push_line": "P1"}},
                   executed=True, outcome="push 1: P1 -> D1: the eraser moved 9 cm to the right",
                   images={"cam1": "images/t0_cam1.png", "eo_push": "images/t0_eo_push.png"},
                   prompts={"analyser": "You are the analyser.", "policy": "You choose push lines."},
                   replies={"analyser": ['{"output": "go"}', '{"output": "go", "action": "push"}'],
                            "policy": ['{"push_line": "P1"}']}),
        StepRecord(t=1, analysis={"output": "stop", "answer": "a box of paper clips"}, outcome="answered",
                   images={"cam1": "images/t1_cam1.png"}, replies={"analyser": ['{"output": "stop"}']}),
    ]
    ep = Episode(task="task1", query="What is under the eraser?", method="zsip", vlm="human", seed=0,
                 expected="box of paper clips", success=True, answer="a box of paper clips", status="resolved",
                 steps=steps, metrics={"tl_m": 0.98, "pe_m": 0.01, "oracle_hit": True, "n_steps": 2, "vlm_calls": 4})
    (folder / "episode.json").write_text(json.dumps({"task": ep.task}))
    write_report(ep, folder)
    return ep


@pytest.fixture(scope="module")
def sweep(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("sweep")
    run_bench(BenchConfig(["task1"], ["expert"], trials=1, workers=1), out)
    rel = "episodes/task1/zsip/human/seed0"
    ep = human_episode(out / rel)
    rows = [
        {"task": "task1", "method": "zsip", "vlm": "human", "seed": 0, "success": True, "status": ep.status,
         "answer": ep.answer, "expected": ep.expected, "metrics": ep.metrics, "episode": rel},
        {"task": "task1", "method": "zsip", "vlm": "files:runs/reader", "seed": 0, "success": False,
         "status": "crashed", "error": "ReaderTimeout: no reply", "metrics": {}},
    ]
    with open(out / "results.jsonl", "a") as f:
        f.writelines(json.dumps(r) + "\n" for r in rows)
    got = subprocess.run([sys.executable, "-m", "zsip.cli", "report", str(out)], capture_output=True, text=True, check=False,
                         timeout=300)
    assert got.returncode == 0, got.stderr
    return out


@pytest.fixture(scope="module")
def browser():
    with chromium() as b:
        yield b


def local_targets(page) -> list[str]:
    return page.eval_on_selector_all("a[href], img[src]", "els => els.map(e => e.href || e.src)")


def check_page(page, url: str, errors: list[str], shot: Path) -> list[Path]:
    """Open ``url``; every link and image is a file that exists; images decode; no console errors."""
    page.goto(url)
    page.wait_for_load_state("load")
    files = []
    for target in local_targets(page):
        parts = urlsplit(target)
        assert parts.scheme == "file", f"{url} links outside the folder: {target}"
        path = Path(unquote(parts.path))
        assert path.is_file(), f"{url} links to {path}, which does not exist"
        files.append(path)
    broken = page.eval_on_selector_all("img", "els => els.filter(e => !e.complete || e.naturalWidth === 0)"
                                              ".map(e => e.src)")
    assert not broken, broken
    page.screenshot(path=str(shot), full_page=True)
    non_blank(shot)
    assert not errors, errors
    return files


def test_the_summary_marks_the_human_baseline(sweep):
    md = (sweep / "summary.md").read_text()
    assert "| Method | VLM | Answered by |" in md
    assert "| zsip | human | person | 1.0 |" in md and "| expert | none | – | 1.0 |" in md
    assert "human baseline" in md
    csv = (sweep / "summary.csv").read_text().splitlines()
    assert csv[0].endswith(",answered_by") and any(line.endswith(",person") for line in csv)
    assert len(read_results(sweep / "results.jsonl")) == 3


def test_index_and_reports_open_in_a_browser(sweep, browser, tmp_path):
    page, errors = open_page(browser)
    index = (sweep / "index.html").resolve()
    files = check_page(page, index.as_uri(), errors, tmp_path / "index.png")
    # the tables are HTML tables, not Markdown text
    assert page.locator("pre").count() == 0
    header = page.locator("#success thead th").all_inner_texts()
    assert header[:3] == ["Method", "VLM", "Answered by"] and header[3].startswith("Task I")
    rows = page.locator("#success tbody tr")
    assert rows.count() == 3
    human = page.locator("#success tbody tr.human")
    assert human.count() == 2 and "person" in human.first.inner_text()
    assert page.locator("img[alt^='success rate']").count() == 1
    episodes = page.locator("#episodes tbody tr")
    assert episodes.count() == 3 and "ReaderTimeout" in page.locator("#episodes").inner_text()
    reports = [p for p in files if p.name == "report.html"]
    assert len(reports) == 2  # the expert's and the person's; the crashed episode has none
    assert {"summary.md", "summary.csv", "results.jsonl", "success_per_task.png"} <= {p.name for p in files}
    for k, report in enumerate(sorted(reports)):
        page, errors = open_page(browser)
        inner = check_page(page, report.as_uri(), errors, tmp_path / f"report{k}.png")
        assert page.locator("#facts").count() == 1 and page.locator("#metrics tr").count() >= 3
        assert page.locator("section.step").count() >= 1
        assert any(p.name == "episode.json" for p in inner)
        if "human" in str(report):
            text = page.locator("body").inner_text()
            assert "answered by: person" in text and "the eraser moved 9 cm to the right" in text
            assert page.locator("#step-0 img").count() == 2 and "2: 1 re-asked" in page.locator("#step-0").inner_text()
            assert page.locator("#step-0 .tag").inner_text() == "executed"
            assert page.locator("#step-1 .tag").inner_text() == "answered"


def test_a_report_names_an_image_that_is_missing_instead_of_linking_it(tmp_path):
    ep = Episode(task="task1", query="q", method="zsip", vlm="openai:gpt-4o", seed=1, expected="x",
                 steps=[StepRecord(t=0, images={"cam1": "images/gone.png"}, outcome="nothing")])
    page = write_report(ep, tmp_path).read_text()
    assert "images/gone.png is missing" in page and 'src="images/gone.png"' not in page
    assert "answered by: model" in page
    np.testing.assert_equal(page.count("<section"), 1)

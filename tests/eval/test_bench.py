"""The sweep: appended as it goes, resumed after an interruption, crashes recorded, Ray = process pool."""

import json
import subprocess
import sys
import time

from zsip.eval.bench import BenchConfig, read_results, run_bench
from zsip.eval.summary import write_summary
from zsip.vlm.cache import ResponseCache


def keys(rows):
    return sorted((r["task"], r["method"], r["vlm"], r["seed"]) for r in rows)


def test_an_interrupted_sweep_resumes_without_running_an_episode_twice_and_with_its_cache_intact(tmp_path):
    out = tmp_path / "sweep"
    cmd = [sys.executable, "-m", "zsip.cli", "bench", "--out", str(out), "--tasks", "task1", "--methods",
           "passive,zsip", "--trials", "2", "--workers", "1", "--no-episodes", "--oracle-latency", "0.05"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    results, cache = out / "results.jsonl", out / "vlm-cache" / "oracle.jsonl"

    def cached() -> int:
        return len(cache.read_text().splitlines()) if cache.is_file() else 0

    deadline = time.monotonic() + 300
    while time.monotonic() < deadline:  # killed in an episode that has had two replies (zsip seed 0)
        rows = read_results(results)
        if len(rows) >= 2 and cached() >= 2 + sum(r["calls"]["cache_writes"] for r in rows):
            break
        time.sleep(0.05)
    proc.kill()
    proc.wait()
    first = read_results(results)
    assert 2 <= len(first) < 4
    with open(results, "a") as f:
        f.write('{"task": "task1", "method": "zsip", "vl')  # a line cut short by the kill
    ResponseCache._open.clear()
    kept = ResponseCache(cache)  # every reply the killed sweep received, none of them damaged
    assert kept.skipped == {"corrupt": 0, "version": 0}
    unfinished = len(kept) - sum(r["calls"]["cache_writes"] for r in first)
    assert unfinished >= 1
    seen = []
    rows = run_bench(BenchConfig(["task1"], ["passive", "zsip"], trials=2, workers=1, save_episodes=False,
                                 oracle_latency=0.05), out, progress=lambda row, done, total: seen.append(row))
    assert keys(rows) == keys(read_results(results)) == sorted(
        [("task1", m, "oracle", s) for m in ("passive", "zsip") for s in (0, 1)])
    assert len(seen) == 4 - len(first)  # only what was missing ran
    assert not {(r["method"], r["seed"]) for r in seen} & {(r["method"], r["seed"]) for r in first}
    # the episode the kill cut short got its replies from the cache, the rest were asked and added once
    assert sum(r["calls"]["cache_hits"] for r in seen) == unfinished
    assert len(cache.read_text().splitlines()) == len(kept) + sum(r["calls"]["model_calls"] for r in seen)


def test_a_crashing_episode_is_recorded_and_the_sweep_goes_on(tmp_path):
    cfg = BenchConfig(["task1"], ["zsip", "expert"], vlms=[f"replay:{tmp_path / 'missing.jsonl'}"], trials=1,
                      workers=1, save_episodes=False)
    rows = run_bench(cfg, tmp_path)
    by_method = {r["method"]: r for r in rows}
    assert by_method["zsip"]["status"] == "crashed" and "missing.jsonl" in by_method["zsip"]["error"]
    assert by_method["expert"]["success"] is True
    paths = write_summary(rows, tmp_path)
    assert "crashed (1)" in (tmp_path / "summary.md").read_text()
    assert (tmp_path / "summary.csv").read_text().count("\n") == 3
    assert any(p.name == "success_per_task.png" for p in paths)


def test_ray_and_process_executors_give_the_same_rows(tmp_path):
    cfg = dict(tasks=["task1"], methods=["passive", "expert"], trials=1, workers=1, in_flight=2, save_episodes=False)
    a = run_bench(BenchConfig(executor="process", **cfg), tmp_path / "process")
    b = run_bench(BenchConfig(executor="ray", **cfg), tmp_path / "ray")
    # one Ray actor ran both episodes at once, on two of its threads
    assert sorted(r["in_flight"] for r in b) == [1, 2] and {r["attempt"] for r in b} == {0}

    def essence(rows):
        return sorted(json.dumps({k: r[k] for k in ("task", "method", "vlm", "seed", "success", "status", "answer")}
                                 | {"tl_m": r["metrics"]["tl_m"], "pe_m": r["metrics"]["pe_m"]}, sort_keys=True)
                      for r in rows)

    assert essence(a) == essence(b)
    assert len(a) == 2

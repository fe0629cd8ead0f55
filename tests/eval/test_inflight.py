"""Episodes in flight: threads per worker, sized to the model's latency, faults kept to the episode that has them,
rendering per thread, the oracle's simulated latency, and a cached rerun that calls no model."""

from __future__ import annotations

import os
import threading
import time

import numpy as np
import pytest

from zsip.eval import inflight
from zsip.eval.bench import BenchConfig, Job, read_results, run_bench
from zsip.eval.inflight import InFlightSizer, Runtime, SweepMonitor, execute_local, run_episodes

ESSENCE = ("task", "method", "vlm", "seed", "success", "status", "answer")


def essence(rows):
    return sorted(tuple(r[k] for k in ESSENCE) + (r["metrics"].get("n_steps"),) for r in rows)


def fake_jobs(n: int) -> list[Job]:
    return [Job("task1", "zsip", "oracle", s) for s in range(n)]


_live = {"now": 0, "most": 0}
_live_lock = threading.Lock()


def sleepy(job: Job, delay: float) -> dict:
    """An "episode" that only waits, as one waiting on its model does, and counts how many wait at once."""
    with _live_lock:
        _live["now"] += 1
        _live["most"] = max(_live["most"], _live["now"])
    try:
        time.sleep(delay)
        if job.seed == 3:
            raise RuntimeError("this episode breaks")
        return {"task": job.task, "method": job.method, "vlm": job.vlm, "seed": job.seed, "success": True,
                "status": "resolved", "metrics": {}, "calls": {"model_wait_s": delay}, "pid": os.getpid()}
    finally:
        with _live_lock:
            _live["now"] -= 1


def dies_on_seed_2(job: Job, delay: float) -> dict:
    """An episode that brings its whole process down (a segfault, say) on seed 2; the others only wait."""
    if job.seed == 2:
        time.sleep(0.3)
        os._exit(3)
    return sleepy(job, delay)


def test_a_worker_keeps_k_in_flight_and_a_crash_stays_with_its_episode():
    _live.update(now=0, most=0)
    jobs = iter(fake_jobs(12))
    events = []
    n = run_episodes(lambda: next(jobs, None), (0.2,), events.append, in_flight=4, fn=sleepy, stagger_s=0)
    rows = [e[2] for e in events if e[0] == "row"]
    assert n == 12 and len(rows) == 12 and _live["most"] == 4
    assert sum(1 for e in events if e[0] == "start") == 12
    broken = [r for r in rows if r["seed"] == 3]
    assert broken[0]["status"] == "crashed" and "this episode breaks" in broken[0]["error"]
    assert sum(r["status"] == "resolved" for r in rows) == 11


def test_the_count_in_flight_follows_the_measured_latency(monkeypatch):
    from zsip.vlm import callstats

    cpu = {"t": 0.0}
    monkeypatch.setattr(inflight, "_process_cpu", lambda: cpu["t"])
    monkeypatch.setattr(callstats, "process_totals", lambda: callstats.CallStats())  # no call made yet
    fast = InFlightSizer(cap=32)
    for _ in range(4):  # CPU-bound episodes: 3 s of CPU, a few waits
        fast.started()
        cpu["t"] += 3.0
        fast.finished({"calls": {"model_wait_s": 0.2}})
    assert fast.estimate() == pytest.approx((3.0, 0.2)) and fast.target() == 1  # 1.07: not worth a thread
    slow = InFlightSizer(cap=32)
    for _ in range(4):  # 3 s of CPU, 5 calls of 5 s
        slow.started()
        cpu["t"] += 3.0
        slow.finished({"calls": {"model_wait_s": 25.0}})
    assert slow.target() == 10  # (3 + 25) / 3 = 9.3
    # before the worker has measured anything: the priors, 12 s of CPU and 5 calls of the oracle's latency
    assert InFlightSizer(cap=32, latency_hint_s=5.0).target() == 3  # (12 + 25) / 12 = 3.1
    assert InFlightSizer(cap=2, latency_hint_s=5.0).target() == 2  # the memory cap holds
    assert InFlightSizer(fixed=7).target() == 7
    # fresh episodes piling up cost little CPU each so far: that must not make the count run away
    piling = InFlightSizer(cap=32, latency_hint_s=5.0)
    for _ in range(10):
        piling.started()
    cpu["t"] += 12.0
    assert piling.target() == 3
    # overlapping episodes: each is given an even share of the CPU spent while it was in flight
    shared = InFlightSizer(cap=32)
    a = shared.started()
    cpu["t"] += 10.0  # a alone: 10
    b = shared.started()
    cpu["t"] += 10.0  # 5 each
    shared.finished({"calls": {"model_wait_s": 30.0}}, a)
    cpu["t"] += 5.0  # b alone: 5
    shared.finished({"calls": {"model_wait_s": 30.0}}, b)
    assert shared.estimate() == pytest.approx((12.5, 30.0))  # (15 + 10) / 2


def test_a_worker_process_that_dies_takes_only_its_culprit_down(tmp_path):
    cfg = BenchConfig(["task1"], ["zsip"], workers=2, in_flight=6)
    monitor = SweepMonitor()
    rows = list(execute_local(fake_jobs(8), (0.5,), cfg, Runtime(), monitor, fn=dies_on_seed_2))
    by_seed = {r["seed"]: r for r in rows}
    assert sorted(by_seed) == list(range(8))  # every episode has exactly one row
    assert by_seed[2]["status"] == "crashed" and "WorkerDied" in by_seed[2]["error"]
    assert by_seed[3]["status"] == "crashed" and "this episode breaks" in by_seed[3]["error"]
    assert all(by_seed[s]["status"] == "resolved" for s in (0, 1, 4, 5, 6, 7))  # its siblings were run again
    assert len({r["pid"] for r in rows if "pid" in r}) >= 2


def test_the_oracle_waits_without_using_cpu():
    from zsip.oracle.reasoner import OracleVLM

    o = OracleVLM(latency_s=0.3, jitter_s=0.1, seed=4)
    t, c = time.perf_counter(), time.thread_time()
    for _ in range(3):
        o._wait()
    wall, cpu = time.perf_counter() - t, time.thread_time() - c
    assert 0.6 <= wall and cpu < 0.05
    a, b = OracleVLM(latency_s=1, jitter_s=0.5, seed=4), OracleVLM(seed=4)
    assert a.rng.random() == b.rng.random()  # the latency has its own random stream: the choices are the same
    assert a.cache_identity() == {"noise": 0.0, "seed": 4, "scene": None}
    assert b.cache_identity() is None  # no latency: nothing to save (zsip.vlm.cache)


def test_worlds_render_the_same_pixels_from_several_threads():
    from zsip.tasks import build_scene

    def frames(seed):
        scene = build_scene("task1", seed)
        try:
            return [scene.world.render("cam1"), scene.world.render("cam2"), scene.world.render("cam1", scale=3)]
        finally:
            scene.world.close()

    ref = {s: frames(s) for s in (0, 1)}
    got: dict = {}
    ts = [threading.Thread(target=lambda s=s: got.__setitem__(s, frames(s))) for s in (0, 1, 0)]
    for t in ts:
        t.start()
    for t in ts:
        t.join()
    for s in (0, 1):
        for a, b in zip(ref[s], got[s]):
            assert np.array_equal(a.rgb, b.rgb) and np.array_equal(a.seg, b.seg)
            assert (a.depth is None and b.depth is None) or np.array_equal(a.depth, b.depth)
    assert ref[0][2].rgb.shape == (1440, 1920, 3)


def test_episodes_in_flight_give_the_serial_results_and_a_cached_rerun_calls_no_model(tmp_path):
    base = {"tasks": ["task1"], "methods": ["passive", "zsip"], "trials": 1, "save_episodes": False}
    serial = run_bench(BenchConfig(workers=1, in_flight=1, cache=False, **base), tmp_path / "serial")
    sweep = tmp_path / "inflight"
    t0 = time.perf_counter()
    first = run_bench(BenchConfig(workers=1, in_flight=2, oracle_latency=0.5, **base), sweep)
    first_s = time.perf_counter() - t0
    assert essence(first) == essence(serial)
    assert sum(r["calls"]["model_calls"] for r in first) >= 4 and all(r["calls"]["cache_hits"] == 0 for r in first)
    assert (sweep / "vlm-cache" / "oracle.jsonl").is_file()
    assert run_bench(BenchConfig(workers=1, in_flight=2, oracle_latency=0.5, **base), sweep) == read_results(
        sweep / "results.jsonl")  # a rerun of the finished sweep runs nothing
    (sweep / "results.jsonl").unlink()  # the episodes again, from the cache
    t0 = time.perf_counter()
    again = run_bench(BenchConfig(workers=1, in_flight=2, oracle_latency=0.5, **base), sweep)
    assert time.perf_counter() - t0 > 0 and first_s > 0
    assert essence(again) == essence(first)
    assert all(r["calls"]["model_calls"] == 0 for r in again)
    assert sum(r["calls"]["cache_hits"] for r in again) == sum(r["calls"]["model_calls"] for r in first)
    assert all(r["metrics"]["vlm_calls"] == f["metrics"]["vlm_calls"] for r, f in
               zip(sorted(again, key=lambda r: r["method"]), sorted(first, key=lambda r: r["method"])))


def test_in_flight_and_latency_settings_are_checked():
    from zsip.errors import ZsipError
    from zsip.eval.bench import validate

    with pytest.raises(ZsipError, match="--in-flight"):
        validate(BenchConfig(["task1"], ["zsip"], in_flight=-1))
    with pytest.raises(ZsipError, match="--oracle-latency"):
        validate(BenchConfig(["task1"], ["zsip"], oracle_latency=-1))
    workers, per, cap = inflight.plan(BenchConfig(["task1"], ["zsip"], workers=2, in_flight=5), 20)
    assert (workers, per) == (2, 3) and cap >= 1
    assert inflight.plan(BenchConfig(["task1"], ["zsip"], workers=4, in_flight=0), 2)[:2] == (2, None)


def test_the_commands_offer_the_options():
    from typer.testing import CliRunner

    from zsip.cli import app

    bench = CliRunner().invoke(app, ["bench", "--help"], terminal_width=200).output
    for opt in ("--in-flight", "--oracle-latency", "--oracle-jitter", "--no-cache", "--rpm", "--tpm"):
        assert opt in bench
    run = CliRunner().invoke(app, ["run", "--help"], terminal_width=200).output
    for opt in ("--oracle-latency", "--cache"):
        assert opt in run


def test_a_runtime_travels_to_the_workers_whole():
    import pickle

    from zsip.vlm.ratelimit import FileStore, RateLimit, RayStore

    rt = Runtime(cache="/tmp/c", rate_store=FileStore("/tmp/w"), rate_limits={"*": RateLimit.per_minute(60)},
                 oracle_latency=5.0, oracle_jitter=1.0, clutter=2)
    back = pickle.loads(pickle.dumps(rt))  # what a worker process or a Ray actor is given
    assert back.rate_limits == rt.rate_limits and str(back.rate_store.folder) == "/tmp/w"
    assert (back.cache, back.oracle_latency, back.oracle_jitter, back.clutter) == ("/tmp/c", 5.0, 1.0, 2)
    ray_rt = pickle.loads(pickle.dumps(Runtime(rate_store=RayStore("w", "ns"))))
    assert (ray_rt.rate_store.name, ray_rt.rate_store.namespace) == ("w", "ns")

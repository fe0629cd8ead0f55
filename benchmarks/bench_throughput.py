"""Sweep throughput with a slow model: episodes in flight, memory, identical results, a shared rate limit, the cache.

Issue 16's measurements, in one run on one machine (ratios are what count):

1. **serial**: the sweep one episode at a time in one process (the reference results);
2. **0 s**: the oracle answering at once, ``--workers`` processes, in-flight sized by the workers (1 each);
3. **5 s**: the oracle waiting 5 s before each reply (``--oracle-latency 5``, no CPU), in-flight sized
   by the workers to the measured latency: throughput (episodes/hour) as a share of 0 s, the in-flight
   level, resident memory of every process of the sweep (its driver and workers, not this measuring
   process; RSS and PSS summed, peak; RSS shares count once per process, PSS splits them), and the results
   compared with the serial run (success, status, answer, step count per episode);
4. **cache**: the 5 s sweep again from its response cache: a plain rerun (resumes: nothing to run), and
   the episodes run again (``results.jsonl`` removed): model calls and time against the first run;
5. **rate limit**: the sweep through the OpenAI-compatible client against a local HTTP server on
   127.0.0.1 that serves at most 60 requests in any 60 s window and answers 429 (with ``Retry-After``)
   above that, answering each request with the oracle's reply from the 5 s run's cache; 32 episodes in
   flight, ``--rpm 60``: the most requests the server saw in any 60 s window, its 429s, failed episodes.

Usage::

    python benchmarks/bench_throughput.py [--tasks all] [--methods zsip,pivot] [--trials 2] [--workers 2]
        [--latency 5] [--skip serial,cache,ratelimit] [--out DIR]

Prints each phase as it ends, then the table; exits 0 whatever the figures are.
"""

from __future__ import annotations

import argparse
import base64
import hashlib
import io
import json
import os
import shutil
import tempfile
import threading
import time
from collections import deque
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path


# ------------------------------------------------------------------ memory of the sweep's processes
def _tree(pid: int) -> list[int]:
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        out.append(p)
        try:
            for tid in os.listdir(f"/proc/{p}/task"):
                kids = Path(f"/proc/{p}/task/{tid}/children").read_text().split()
                todo += [int(k) for k in kids]
        except OSError:
            continue
    return out


def _rss_pss_mb(pid: int) -> tuple[float, float]:
    try:
        text = Path(f"/proc/{pid}/smaps_rollup").read_text()
    except OSError:
        return 0.0, 0.0
    vals = {}
    for line in text.splitlines():
        parts = line.split()
        if parts and parts[0] in ("Rss:", "Pss:"):
            vals[parts[0]] = int(parts[1]) / 1024
    return vals.get("Rss:", 0.0), vals.get("Pss:", 0.0)


class Sampler:
    """Every 0.5 s: resident memory of the sweep (its driver process, ``root``, and all that process's
    children: the workers; not this measuring process), and the sweep's episodes in flight."""

    def __init__(self, monitor=None):
        self.monitor = monitor
        self.root: int | None = None
        self.peak_rss = self.peak_pss = 0.0
        self.peak_procs = 0
        self.in_flight: list[int] = []
        self.points: list[tuple[int, float]] = []  # (episodes in flight, RSS MB)
        self._stop = threading.Event()
        self._t = threading.Thread(target=self._run, daemon=True)

    def _run(self):
        while not self._stop.is_set():
            pids = _tree(self.root) if self.root else []
            rss = pss = 0.0
            for p in pids:
                r, s = _rss_pss_mb(p)
                rss, pss = rss + r, pss + s
            self.peak_rss, self.peak_pss = max(self.peak_rss, rss), max(self.peak_pss, pss)
            self.peak_procs = max(self.peak_procs, len(pids))
            if self.monitor is not None:
                self.in_flight.append(self.monitor.in_flight)
                if pids:
                    self.points.append((self.monitor.in_flight, rss))
            self._stop.wait(0.5)

    def mb_per_episode(self) -> float | None:
        """The least-squares slope of the sweep's RSS over its episodes in flight (MB an episode adds)."""
        import numpy as np

        if len({k for k, _ in self.points}) < 2:
            return None
        k, r = np.array(self.points, dtype=float).T
        return float(np.polyfit(k, r, 1)[0])

    def __enter__(self):
        self._t.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._t.join()


def _cpu_s() -> float:
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


# ------------------------------------------------------------------ one sweep
def _sweep_child(common: dict, cfg: dict, out: str, live: str) -> None:
    import zsip  # noqa: F401
    from zsip.eval.bench import BenchConfig, run_bench
    from zsip.eval.inflight import SweepMonitor

    monitor = SweepMonitor()
    done = threading.Event()

    def report():  # the episodes in flight, for the parent's sampler
        while not done.wait(0.5):
            Path(live).write_text(str(monitor.in_flight))

    threading.Thread(target=report, daemon=True).start()
    run_bench(BenchConfig(**common, **cfg), Path(out), monitor=monitor)
    done.set()


def sweep(name: str, out: Path, common: dict, **cfg) -> dict:
    """One sweep, its driver in a process of its own (so that what one phase leaves in memory is not counted in
    the next); the monitor's figures are rebuilt from the rows."""
    from multiprocessing import get_context

    from zsip.eval.bench import read_results
    from zsip.eval.inflight import SweepMonitor

    monitor = SweepMonitor()
    before = {(r["task"], r["method"], r["seed"]) for r in read_results(out / "results.jsonl")}
    c0, t0 = _cpu_s(), time.perf_counter()
    with Sampler(monitor) as mem:
        stop = threading.Event()

        live = Path(tempfile.mkstemp(prefix="zsip-in-flight-")[1])

        def follow():  # episodes in flight, as the sweep's monitor counts them
            while not stop.wait(0.5):
                try:
                    monitor.in_flight = int(live.read_text() or 0)
                except (OSError, ValueError):
                    pass

        threading.Thread(target=follow, daemon=True).start()
        child = get_context("spawn").Process(target=_sweep_child, args=(common, cfg, str(out), str(live)))
        child.start()
        mem.root = child.pid
        child.join()
        stop.set()
    wall = time.perf_counter() - t0
    rows = read_results(out / "results.jsonl")
    for r in rows:
        if (r["task"], r["method"], r["seed"]) not in before:
            monitor.finished(r, counted_start=False)
    new = [r for r in rows if r.get("calls") is not None]
    res = {
        "name": name, "wall_s": wall, "cpu_s": _cpu_s() - c0, "episodes": len(rows), "ran": monitor.done,
        "eph": 3600 * monitor.done / wall if monitor.done else 0.0,
        "rss_mb": mem.peak_rss, "pss_mb": mem.peak_pss, "procs": mem.peak_procs, "mb_per_episode": mem.mb_per_episode(),
        "in_flight_max": max(mem.in_flight or [0]),
        "in_flight_mean": (sum(mem.in_flight) / len(mem.in_flight)) if mem.in_flight else 0.0,
        "model_calls": monitor.model_calls, "cache_hits": monitor.cache_hits, "rate_waits": monitor.rate_waits,
        "rate_limited": monitor.rate_limited, "sr": monitor.ok / monitor.done if monitor.done else 0.0,
        "crashed": sum(r.get("status") == "crashed" for r in new), "rows": rows,
    }
    print(f"[{name}] {res['ran']} episodes in {wall:.1f} s ({res['eph']:.0f}/h), CPU {res['cpu_s']:.0f} s, "
          f"in flight max {res['in_flight_max']} (mean {res['in_flight_mean']:.1f}), RSS {res['rss_mb']:.0f} MB "
          f"(PSS {res['pss_mb']:.0f}), model calls {res['model_calls']}, cache hits {res['cache_hits']}, "
          f"SR {res['sr']:.2f}, crashed {res['crashed']}", flush=True)
    return res


def essence(rows: list[dict]) -> dict:
    return {(r["task"], r["method"], r["seed"]): (r.get("success"), r.get("status"), r.get("answer"),
                                                   (r.get("metrics") or {}).get("n_steps")) for r in rows}


def compare(a: list[dict], b: list[dict]) -> tuple[int, list[str]]:
    ea, eb = essence(a), essence(b)
    diffs = [f"{k}: {ea.get(k)} vs {eb.get(k)}" for k in sorted(set(ea) | set(eb)) if ea.get(k) != eb.get(k)]
    return len(set(ea) | set(eb)) - len(diffs), diffs


# ------------------------------------------------------------------ the rate-limited server
def _system_text(text: str) -> str:
    """A system prompt without the note a client that sends a JSON schema adds (the oracle's has none): the
    prompt tells the methods apart where their first user turns are the same (zsip's and pivot's first look)."""
    from zsip.agent.questions.base import JSON_NOTE

    return text.replace(JSON_NOTE, "")


def _canonical_user_turns(messages: list) -> str:
    """A key of a request's turns (texts; images by SHA-256, size, type, detail), whichever side."""
    from PIL import Image

    out = []
    for m in messages:
        content = m["content"]
        if m["role"] == "system":
            text = content if isinstance(content, str) else "".join(p.get("text", "") for p in content)
            out.append(["system", [{"text": _system_text(text)}]])
            continue
        if isinstance(content, str):
            out.append([m["role"], [{"text": content}]])
            continue
        parts = []
        for p in content:
            if p.get("type") == "text":
                parts.append({"text": p["text"]})
            elif p.get("type") == "image_url":
                url = p["image_url"]["url"]
                head, _, b64 = url.partition(",")
                raw = base64.b64decode(b64)
                w, h = Image.open(io.BytesIO(raw)).size
                parts.append({"image": hashlib.sha256(raw).hexdigest(), "mime": head[5:].split(";")[0],
                              "size": [w, h], "detail": p["image_url"].get("detail", "auto")})
        out.append([m["role"], parts])
    return hashlib.sha256(json.dumps(out, sort_keys=True).encode()).hexdigest()


def _recorded_key(request: dict) -> str:
    out = []
    for m in request["messages"]:
        if m["role"] == "system":
            out.append(["system", [{"text": _system_text("".join(p.get("text", "") for p in m["parts"]))}]])
            continue
        parts = [p if "text" in p else {k: p[k] for k in ("image", "mime", "size", "detail")} for p in m["parts"]]
        out.append([m["role"], parts])
    return hashlib.sha256(json.dumps(out, sort_keys=True).encode()).hexdigest()


class OracleServer:
    """OpenAI-compatible: at most ``limit`` served per ``window_s`` (429 + Retry-After above), replies looked
    up in a cache of the oracle's (by the request's turns); ``arrivals`` is every request's time."""

    def __init__(self, cache_file: Path, limit: int = 60, window_s: float = 60.0):
        self.replies: dict[str, deque] = {}
        for line in cache_file.read_text().splitlines():
            rec = json.loads(line)
            self.replies.setdefault(_recorded_key(rec["request"]), deque()).append(rec["reply"]["text"])
        self.limit, self.window_s = limit, window_s
        self.arrivals: list[tuple[float, int]] = []
        self.misses = 0
        self._served: deque[float] = deque()
        self._lock = threading.Lock()
        srv = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *a):
                pass

            def do_POST(self):
                body = json.loads(self.rfile.read(int(self.headers.get("Content-Length") or 0)))
                now = time.time()
                with srv._lock:
                    while srv._served and srv._served[0] <= now - srv.window_s:
                        srv._served.popleft()
                    over = len(srv._served) >= srv.limit
                    retry = (srv._served[0] + srv.window_s - now) if over else 0.0
                    if not over:
                        srv._served.append(now)
                    srv.arrivals.append((now, 429 if over else 200))
                if over:
                    status, headers = 429, {"Retry-After": f"{max(1, round(retry))}"}
                    data = {"error": {"message": "rate limit exceeded", "type": "rate_limit", "code": None}}
                else:
                    key = _canonical_user_turns(body["messages"])
                    with srv._lock:
                        q = srv.replies.get(key)
                        text = q[0] if q else None
                        if q and len(q) > 1:
                            q.popleft()
                        if text is None:
                            srv.misses += 1
                    status, headers = 200, {}
                    data = {"id": "c", "object": "chat.completion", "created": 0, "model": body["model"],
                            "choices": [{"index": 0, "finish_reason": "stop", "message": {
                                "role": "assistant", "content": text or "- Answer: unknown\n- Output: stop"}}],
                            "usage": {"prompt_tokens": 1000, "completion_tokens": 20, "total_tokens": 1020}}
                raw = json.dumps(data).encode()
                try:
                    self.send_response(status)
                    self.send_header("Content-Type", "application/json")
                    self.send_header("Content-Length", str(len(raw)))
                    for k, v in headers.items():
                        self.send_header(k, v)
                    self.end_headers()
                    self.wfile.write(raw)
                except (BrokenPipeError, ConnectionResetError):
                    pass

        class Server(ThreadingHTTPServer):
            daemon_threads = True

        self.httpd = Server(("127.0.0.1", 0), Handler)
        threading.Thread(target=self.httpd.serve_forever, kwargs={"poll_interval": 0.05}, daemon=True).start()

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.httpd.server_address[1]}/v1"

    def max_in_window(self) -> int:
        times = sorted(t for t, _ in self.arrivals)
        best, j = 0, 0
        for i, t in enumerate(times):
            while times[j] <= t - self.window_s:
                j += 1
            best = max(best, i - j + 1)
        return best

    def stop(self):
        self.httpd.shutdown()
        self.httpd.server_close()


# ------------------------------------------------------------------ main
def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tasks", default="all")
    ap.add_argument("--methods", default="zsip,pivot")
    ap.add_argument("--trials", type=int, default=2)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--latency", type=float, default=5.0, help="the slow model's seconds per call")
    ap.add_argument("--in-flight", type=int, default=0, help="for the slow sweep (0: sized by the workers)")
    ap.add_argument("--also-in-flight", type=int, default=0, help="the slow sweep once more at this fixed count")
    ap.add_argument("--burst", type=int, default=32, help="episodes in flight against the rate-limited server")
    ap.add_argument("--rpm", type=float, default=60)
    ap.add_argument("--skip", default="", help="phases to leave out: serial, cache, ratelimit")
    ap.add_argument("--out", type=Path, default=None, help="keep the sweeps here (default: a temporary folder)")
    args = ap.parse_args()
    skip = {s.strip() for s in args.skip.split(",") if s.strip()}

    import zsip  # noqa: F401  (the OpenGL back end before MuJoCo loads)
    from zsip.tasks import registry

    root = args.out or Path(tempfile.mkdtemp(prefix="zsip-throughput-"))
    os.environ["ZSIP_RATELIMIT_DIR"] = str(root / "ratelimit")  # this run's windows only (the workers inherit it)
    tasks = list(registry()) if args.tasks == "all" else args.tasks.split(",")
    common = {"tasks": tasks, "methods": args.methods.split(","), "trials": args.trials, "save_episodes": False}
    n = len(tasks) * len(common["methods"]) * args.trials
    print(f"{n} episodes ({len(tasks)} tasks x {common['methods']} x {args.trials} trials), {args.workers} workers, "
          f"{os.cpu_count()} CPUs; sweeps in {root}", flush=True)
    res = {}
    if "serial" not in skip:
        res["serial"] = sweep("serial", root / "serial", common, workers=1, in_flight=1, cache=False)
    res["fast"] = sweep("0 s", root / "fast", common, workers=args.workers, cache=False)
    res["slow"] = sweep(f"{args.latency:g} s", root / "slow", common, workers=args.workers, in_flight=args.in_flight,
                        oracle_latency=args.latency)
    if args.also_in_flight:
        res["slow_k"] = sweep(f"{args.latency:g} s, {args.also_in_flight} in flight", root / "slow-k", common,
                              workers=args.workers, in_flight=args.also_in_flight, oracle_latency=args.latency,
                              cache=False)
    if "cache" not in skip:
        res["resume"] = sweep("rerun (resume)", root / "slow", common, workers=args.workers,
                              in_flight=args.in_flight, oracle_latency=args.latency)
        shutil.move(root / "slow" / "results.jsonl", root / "slow" / "results.first.jsonl")
        res["cached"] = sweep("rerun (cache)", root / "slow", common, workers=args.workers,
                              in_flight=args.in_flight, oracle_latency=args.latency)
    limited = None
    if "ratelimit" not in skip:
        srv = OracleServer(root / "slow" / "vlm-cache" / "oracle.jsonl", limit=int(args.rpm))
        try:
            rl = dict(common, vlms=[f"openai-compatible:oracle@{srv.url}"])
            res["limited"] = sweep(f"rate limit {args.rpm:g}/min", root / "limited", rl, workers=args.workers,
                                   in_flight=args.burst, cache=False, rpm=args.rpm)
            limited = {"max_60s": srv.max_in_window(), "requests": len(srv.arrivals),
                       "429": sum(1 for _, s in srv.arrivals if s == 429), "misses": srv.misses}
            print(f"[rate limit] server saw {limited['requests']} requests, at most {limited['max_60s']} in any "
                  f"60 s, {limited['429']} answered 429, {limited['misses']} not in the oracle's cache", flush=True)
        finally:
            srv.stop()

    fast, slow = res["fast"], res["slow"]
    print("\n| measure | value |\n| --- | --- |")
    print(f"| throughput at 0 s (episodes/hour) | {fast['eph']:.0f} ({fast['ran']} in {fast['wall_s']:.0f} s, "
          f"in flight max {fast['in_flight_max']}) |")
    print(f"| throughput at {args.latency:g} s (episodes/hour) | {slow['eph']:.0f} ({slow['ran']} in "
          f"{slow['wall_s']:.0f} s) |")
    print(f"| {args.latency:g} s / 0 s | {slow['eph'] / fast['eph']:.0%} (target >= 70 %) |")
    print(f"| in flight at {args.latency:g} s | max {slow['in_flight_max']}, mean {slow['in_flight_mean']:.1f} over "
          f"{args.workers} workers |")
    longest = max(slow["rows"], key=lambda r: (r.get("metrics") or {}).get("wall_s") or 0.0)
    lc, lm = longest.get("calls") or {}, longest.get("metrics") or {}
    print(f"| longest episode at {args.latency:g} s | {longest['task']} {longest['method']} seed {longest['seed']}: "
          f"{lc.get('model_calls')} calls, {lc.get('model_wait_s', 0):.0f} s of model wait, "
          f"{lm.get('wall_s') or 0:.0f} s wall |")
    per_worker = max((r.get("in_flight") or 0) for r in slow["rows"])
    print(f"| most in flight in one worker at {args.latency:g} s | {per_worker} |")
    print(f"| resident memory at {args.latency:g} s (all processes, peak) | RSS {slow['rss_mb'] / 1024:.2f} GB, "
          f"PSS {slow['pss_mb'] / 1024:.2f} GB (target <= 4 GB) |")
    print(f"| resident memory at 0 s | RSS {fast['rss_mb'] / 1024:.2f} GB, PSS {fast['pss_mb'] / 1024:.2f} GB |")
    if slow["mb_per_episode"] is not None:
        print(f"| RSS an in-flight episode adds (slope over the {args.latency:g} s sweep) | "
              f"{slow['mb_per_episode']:.0f} MB |")
    lw, lwall = (longest.get("calls") or {}).get("model_wait_s") or 0.0, lm.get("wall_s") or 0.0
    if lw and lwall:
        print(f"| bound from the longest episode | the {args.latency:g} s sweep cannot end before it does: ratio <= "
              f"{fast['wall_s'] / lwall:.0%} even had it started first ({lwall:.0f} s as it ran here), "
              f"<= {fast['wall_s'] / lw:.0%} from its model wait alone |")
    if "slow_k" in res:
        k = res["slow_k"]
        print(f"| at {args.also_in_flight} in flight, {args.latency:g} s | {k['eph']:.0f} episodes/hour = "
              f"{k['eph'] / fast['eph']:.0%} of 0 s ({k['ran']} in {k['wall_s']:.0f} s); RSS {k['rss_mb'] / 1024:.2f} GB, "
              f"PSS {k['pss_mb'] / 1024:.2f} GB; identical to 0 s {compare(fast['rows'], k['rows'])[0]}/{n} |")
    if "serial" in res:
        same, diffs = compare(res["serial"]["rows"], slow["rows"])
        same0, diffs0 = compare(res["serial"]["rows"], fast["rows"])
        print(f"| identical to serial (success, status, answer, steps) | {args.latency:g} s: {same}/{n}; "
              f"0 s: {same0}/{n} |")
        for d in diffs + diffs0:
            print(f"|   differs | {d} |")
        print(f"| serial run | {res['serial']['wall_s']:.0f} s, RSS {res['serial']['rss_mb'] / 1024:.2f} GB |")
    if limited:
        lim = res["limited"]
        print(f"| rate limit {args.rpm:g}/min, {args.burst} in flight: most requests in any 60 s | "
              f"{limited['max_60s']} (target <= {int(args.rpm) + 2}); {limited['requests']} requests, "
              f"{limited['429']} 429s, {lim['crashed']} failed episodes, SR {lim['sr']:.2f}, "
              f"{lim['wall_s']:.0f} s, RSS {lim['rss_mb'] / 1024:.2f} GB |")
    if "cached" in res:
        rs, ca = res["resume"], res["cached"]
        print(f"| rerun of the finished sweep (resumes) | {rs['ran']} episodes, {rs['model_calls']} model calls, "
              f"{rs['wall_s']:.1f} s = {rs['wall_s'] / slow['wall_s']:.1%} of the first run |")
        same_c, _ = compare(slow["rows"], ca["rows"])
        print(f"| its episodes run again from the cache | {ca['model_calls']} model calls, {ca['cache_hits']} cache "
              f"hits, {ca['wall_s']:.0f} s = {ca['wall_s'] / slow['wall_s']:.0%} of the first run; identical "
              f"{same_c}/{n} |")


if __name__ == "__main__":
    main()

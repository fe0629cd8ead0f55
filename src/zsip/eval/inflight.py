"""Episodes in flight: many per worker process, each on a thread of its own, as many as keep the CPUs busy.

With a slow model an episode spends most of its time waiting for replies.
A worker process therefore runs several episodes at once, one per thread:
each episode builds its own :class:`~zsip.sim.world.World` (model, data and
MuJoCo rendering context; the worlds of a process draw on one OpenGL
context, current on one thread at a time, each into its own buffer: see
``zsip.sim.world._ProcessGL``), and a thread waiting on a model call (a
socket, a rate-limit wait, the oracle's simulated latency: all sleep
without the GIL) lets the others simulate. The sweep hands out the episodes
expected to wait longest first (:func:`zsip.eval.bench.longest_first`). The
GIL serialises the Python part of the simulation within a process; MuJoCo's
stepping, Mesa's rasteriser and ONNX's OCR run outside it. CPU parallelism comes from the processes (``--workers``, one per
core by default), overlap with the model from the threads.

How many in flight (``--in-flight K``: that many over the whole sweep, shared
out among the workers; default ``0``: sized by each worker as it goes) —
enough that the CPU is still busy while the others wait: ``(C + L) / C`` per
worker, rounded up (from a quarter above a whole number), where ``C`` is the
CPU seconds an episode costs (its fair share of the process's CPU while it
ran, averaged over the episodes ended, once they have cost
:data:`MEASURE_AFTER_S`; :data:`CPU_PRIOR_S` before) and ``L`` its
seconds of model wait (the calls' wall time less the CPU the calling thread
spent in them, rate-limit waits included; before an episode has ended, the
calls so far times :data:`CALLS_PRIOR`, or the oracle's simulated latency
times it). With the oracle at zero latency that is 1 per worker (the
CPU-bound sweep of before); at 5 s a call about 4 (an episode: about 13 s of
CPU and 7 calls). Episodes start :data:`STAGGER_S` apart. The count is capped
by memory: an in-flight episode holds about :data:`EPISODE_MB` MB, a worker
about :data:`WORKER_MB` MB, and all of them together stay within 75 % of the
memory available when the sweep starts.

What a worker process needs besides its episodes' arguments is a
:class:`Runtime` (the response cache's folder, the rate limiter's store and
limits, the oracle's latency), installed once per process with
:func:`worker_setup`. The process-pool executor (:func:`execute_local`)
does that in each worker it spawns; the Ray executor does the same in each of
its threaded actors (:class:`zsip.eval.ray_executor.EpisodeActor`: one per
CPU, several episodes in flight on its threads, sized by the same
:class:`InFlightSizer`).

Faults. An episode that raises becomes a ``crashed`` row and its siblings
go on (:func:`zsip.eval.bench.run_job` never raises). A worker process that
dies (a segfault in a native library) takes its in-flight episodes with it:
the others are then run again, each alone in a fresh process, so the one
that kills its process is recorded ``crashed`` and the rest finish; the
sweep goes on with a new worker.
"""

from __future__ import annotations

import contextlib
import ctypes
import logging
import math
import os
import queue
import threading
import time
import traceback
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from zsip.eval.bench import BenchConfig, Job

log = logging.getLogger(__name__)

#: model calls an episode makes, before any has ended (measured: 3-7 for the eight tasks)
CALLS_PRIOR = 5
#: CPU seconds an episode costs, before the worker has measured it (8 tasks x zsip, pivot with the oracle,
#: two workers on a 2-core CPU: 409 s for 32 episodes, rendering threads included)
CPU_PRIOR_S = 12.0
#: CPU seconds the ended episodes of a worker must have cost before it trusts its own measure
MEASURE_AFTER_S = 10.0
#: how far above the break-even count a worker keeps in flight, and how much above a whole number the
#: break-even may be before it rounds up (a CPU-bound sweep's few waits are not worth a thread)
HEADROOM = 1.0
ROUND_UP_FROM = 0.25
#: seconds between starting two episodes in a worker (their CPU bursts and memory peaks then do not coincide)
STAGGER_S = 0.5
#: resident memory of an in-flight episode (the slope of RSS over episodes in flight, measured: its model and
#: three MjData, 90 MB; its rendering context on the process's OpenGL context, 50 MB; its frames; fragmentation)
#: and of a worker's own (libraries, OCR and embedding models, the OpenGL context), in MB: what caps the count
EPISODE_MB = 230
WORKER_MB = 900
#: most episodes a worker keeps in flight, whatever the estimate
MAX_PER_WORKER = 32


@dataclass(frozen=True)
class Runtime:
    """What every worker process of a sweep shares, besides its episodes' arguments (picklable)."""

    cache: str | None = None  # the response cache's folder (zsip.vlm.cache); None: off
    rate_store: Any = None  # the rate limiter's store (zsip.vlm.ratelimit); None: a FileStore in its default folder
    rate_limits: dict[str, Any] | None = None  # {"*": RateLimit, "openai": ...}; None: clients' and published ones
    oracle_latency: float = 0.0
    oracle_jitter: float = 0.0
    clutter: int | None = None  # the sweep's scenes: the most desk distractors (None: the default level)
    malloc_arenas: int = 2  # glibc malloc arenas per process: threads otherwise keep up to 8 per core of freed memory


_runtime = Runtime()
_runtime_lock = threading.Lock()


def runtime_for(cfg: BenchConfig, out: str | Path) -> Runtime:
    """The runtime of a sweep into ``out``."""
    from zsip.vlm.ratelimit import RateLimit

    limits = None
    if cfg.rpm is not None or cfg.tpm is not None:
        limits = {"*": RateLimit.per_minute(cfg.rpm or None, cfg.tpm or None)}
    store = None
    if cfg.executor == "ray" and (cfg.ray_address or os.environ.get("RAY_ADDRESS")):
        from zsip.vlm.ratelimit import RayStore

        store = RayStore()  # the cluster's nodes share no file system: one actor keeps the windows
    return Runtime(cache=str(Path(out) / "vlm-cache") if cfg.cache else None, rate_store=store, rate_limits=limits,
                   oracle_latency=cfg.oracle_latency, oracle_jitter=cfg.oracle_jitter, clutter=cfg.clutter)


def worker_setup(runtime: Runtime) -> None:
    """Install ``runtime`` in this process (a worker, a Ray worker, or the driver running episodes itself)."""
    global _runtime
    from zsip.vlm import ratelimit

    with _runtime_lock:
        _runtime = runtime
    ratelimit.configure(runtime.rate_store, runtime.rate_limits)
    if runtime.malloc_arenas:
        _mallopt_arena_max(runtime.malloc_arenas)


def current_runtime() -> Runtime:
    """The runtime :func:`worker_setup` installed in this process (the defaults where none was)."""
    with _runtime_lock:
        return _runtime


def _libc():
    try:
        return ctypes.CDLL("libc.so.6")
    except OSError:  # not glibc (macOS, musl): nothing to tune
        return None


def _mallopt_arena_max(n: int) -> None:
    """Few malloc arenas, and every block of 1 MiB or more in a mapping of its own (returned when freed: the
    frames and render buffers of an episode otherwise stay in the heap, fragmented, after it ends)."""
    libc = _libc()
    if libc is not None and hasattr(libc, "mallopt"):
        libc.mallopt(-8, int(n))  # M_ARENA_MAX
        libc.mallopt(-3, 1 << 20)  # M_MMAP_THRESHOLD (fixed: glibc would raise it after each large free)


def release_memory() -> None:
    """Give freed heap back to the system (an ended episode's frames and world), where glibc can."""
    libc = _libc()
    if libc is not None and hasattr(libc, "malloc_trim"):
        libc.malloc_trim(0)


def memory_cap(workers: int) -> int:
    """Episodes in flight per worker that fit in 75 % of the memory available now."""
    try:
        avail_mb = next(int(line.split()[1]) // 1024 for line in Path("/proc/meminfo").read_text().splitlines()
                        if line.startswith("MemAvailable:"))
    except (OSError, StopIteration, ValueError):
        return 8
    per_worker = 0.75 * avail_mb / max(1, workers) - WORKER_MB
    return int(max(1, min(MAX_PER_WORKER, per_worker // EPISODE_MB)))


# ------------------------------------------------------------------ sizing
class InFlightSizer:
    """How many episodes this worker keeps in flight (see the module docstring); ``fixed`` overrides.

    An episode's CPU is its fair share of the process's: every stretch of process CPU time is split evenly
    among the episodes in flight then, and an episode's cost is what it was given by the time it ended.
    (Dividing the process's CPU by the episodes begun, counting a running one as half done, undercounts
    while fresh episodes pile up, and the count then runs away: 12 in flight a worker instead of 4.)
    """

    def __init__(self, fixed: int | None = None, cap: int = MAX_PER_WORKER, latency_hint_s: float = 0.0):
        self.fixed = fixed
        self.cap = max(1, int(cap))
        self.latency_hint_s = latency_hint_s
        self._lock = threading.Lock()
        self._cpu_last = _process_cpu()
        self._shares: dict[int, float] = {}  # episode token -> CPU seconds it has been given so far
        self._next = 0
        self._done = 0
        self._done_cpu = 0.0
        self._wait_s = 0.0

    def _advance(self) -> None:
        """Share the process CPU spent since the last look among the episodes in flight (with the lock held)."""
        now = _process_cpu()
        if self._shares:
            d = (now - self._cpu_last) / len(self._shares)
            for k in self._shares:
                self._shares[k] += d
        self._cpu_last = now  # CPU with nothing in flight (imports, set-up) is no episode's

    def started(self) -> int:
        """One more episode in flight; its token for :meth:`finished`."""
        with self._lock:
            self._advance()
            token, self._next = self._next, self._next + 1
            self._shares[token] = 0.0
            return token

    @property
    def active(self) -> int:
        with self._lock:
            return len(self._shares)

    def finished(self, row: dict, token: int | None = None) -> None:
        """The episode ``token`` (default: the oldest in flight) ended with ``row``."""
        with self._lock:
            self._advance()
            if token not in self._shares:
                token = next(iter(self._shares), None)
            self._done_cpu += self._shares.pop(token, 0.0)
            self._done += 1
            self._wait_s += float((row.get("calls") or {}).get("model_wait_s", 0.0))

    def estimate(self) -> tuple[float, float]:
        """(CPU seconds, model-wait seconds) per episode, as measured so far."""
        from zsip.vlm import callstats

        with self._lock:
            self._advance()
            done, done_cpu, wait = self._done, self._done_cpu, self._wait_s
            running = max(self._shares.values(), default=0.0)
        if done and done_cpu >= MEASURE_AFTER_S:
            cpu_per = done_cpu / done
        else:  # the prior, unless an episode in flight has already cost more
            cpu_per = max(CPU_PRIOR_S, running)
        cpu_per = max(cpu_per, 0.05)
        if done:
            wait_per = wait / done
        else:
            calls = callstats.process_totals()
            per_call = calls.model_wait_s / calls.model_calls if calls.model_calls else self.latency_hint_s
            wait_per = per_call * CALLS_PRIOR
        return cpu_per, wait_per

    def target(self) -> int:
        if self.fixed:
            return self.fixed
        cpu, wait = self.estimate()
        return int(min(self.cap, max(1, math.ceil(HEADROOM * (cpu + wait) / cpu - ROUND_UP_FROM))))


def _process_cpu() -> float:
    t = os.times()
    return t.user + t.system


# ------------------------------------------------------------------ one process: episodes on threads
def _default_fn() -> Callable[..., dict]:
    from zsip.eval.bench import run_job

    return run_job


def _crash_row(job: Job, message: str, tb: str = "") -> dict:
    return {"task": job.task, "method": job.method, "vlm": job.vlm, "seed": job.seed, "success": False,
            "status": "crashed", "error": message, "traceback": tb, "metrics": {}}


def run_episodes(next_job: Callable[[], Job | None], args: tuple, emit: Callable[[tuple], None], *,
                 in_flight: int | None = None, cap: int = MAX_PER_WORKER, latency_hint_s: float = 0.0,
                 fn: Callable[..., dict] | None = None, stagger_s: float = STAGGER_S) -> int:
    """Run episodes in this process, each on its own thread, until ``next_job()`` returns ``None``.

    ``in_flight``: that many at once (``None`` or 0: sized as it goes, at most ``cap``). Each episode is
    ``fn(job, *args)`` (default :func:`zsip.eval.bench.run_job`, which never raises); ``emit`` gets
    ``("start", job)`` as it begins and ``("row", job, row)`` as it ends, from the episode's thread; the
    row's ``in_flight`` says how many episodes this process was running as it began.
    Returns how many ran. Call :func:`worker_setup` first in a process of its own.
    """
    fn = fn or _default_fn()
    sizer = InFlightSizer(in_flight or None, cap, latency_hint_s)
    cond = threading.Condition()
    active = 0
    threads: list[threading.Thread] = []

    def episode(job: Job, token: int, k: int) -> None:
        nonlocal active
        try:
            emit(("start", job))
            try:
                row = fn(job, *args)
            except BaseException as exc:  # noqa: BLE001 - fn should not raise; a sibling must not go down with it
                row = _crash_row(job, f"{type(exc).__name__}: {exc}", traceback.format_exc(limit=8))
            row["in_flight"] = k
            release_memory()
            sizer.finished(row, token)
            emit(("row", job, row))
        finally:
            with cond:
                active -= 1
                cond.notify_all()

    n = 0
    while True:
        with cond:
            while active >= sizer.target():
                cond.wait(timeout=0.5)  # the target moves as latencies are measured
            job = next_job()
            if job is None:
                break
            active += 1
        token = sizer.started()
        t = threading.Thread(target=episode, args=(job, token, sizer.active), name=f"episode {job.task} {job.method} {job.seed}",
                             daemon=True)
        t.start()
        threads.append(t)
        threads = [x for x in threads if x.is_alive()]
        n += 1
        if stagger_s:
            time.sleep(stagger_s)
    for t in threads:
        t.join()
    return n


# ------------------------------------------------------------------ the process pool
def _die_with_parent() -> None:
    """Linux: this process is killed when the sweep's process dies (a killed sweep leaves no workers behind)."""
    import signal

    libc = _libc()
    if libc is not None and hasattr(libc, "prctl"):
        libc.prctl(1, int(signal.SIGKILL))  # PR_SET_PDEATHSIG


def _worker_main(wid: int, jobs_q, events_q, args: tuple, runtime: Runtime, in_flight: int | None, cap: int,
                 fn: Callable[..., dict] | None) -> None:
    """A worker process: asks for a job (``("want", wid)``) whenever it has room for one more episode, runs
    each on a thread, and reports ``start`` / ``row`` events; a ``None`` job ends it."""
    _die_with_parent()
    import zsip  # noqa: F401  (a spawned worker chooses the OpenGL back end first)

    worker_setup(runtime)
    pid = os.getpid()

    def next_job():
        events_q.put(("want", wid, pid))
        return jobs_q.get()

    def emit(event: tuple) -> None:
        events_q.put((event[0], wid, pid, *event[1:]))

    try:
        run_episodes(next_job, args, emit, in_flight=in_flight, cap=cap, latency_hint_s=runtime.oracle_latency, fn=fn)
    finally:
        events_q.put(("exit", wid, pid))


@dataclass
class SweepMonitor:
    """Live figures of a running sweep, for the progress bar (updated by the executor and by :meth:`finished`)."""

    in_flight: int = 0
    total: int = 0  # episodes in the sweep, set as it starts (those a resumed sweep already has included)
    resumed: int = 0  # ... of which it already had
    started: int = 0
    done: int = 0
    ok: int = 0
    model_calls: int = 0
    cache_hits: int = 0
    rate_waits: int = 0
    rate_wait_s: float = 0.0
    rate_limited: int = 0
    tokens: int = 0
    cost_usd: float | None = 0.0
    t0: float = field(default_factory=time.monotonic)
    _lock: threading.Lock = field(default_factory=threading.Lock, repr=False, compare=False)

    def start(self) -> None:
        with self._lock:
            self.in_flight += 1
            self.started += 1

    def finished(self, row: dict, counted_start: bool = True) -> None:
        calls = row.get("calls") or {}
        m = row.get("metrics") or {}
        with self._lock:
            if counted_start:
                self.in_flight = max(0, self.in_flight - 1)
            self.done += 1
            self.ok += bool(row.get("success"))
            self.model_calls += int(calls.get("model_calls", 0))
            self.cache_hits += int(calls.get("cache_hits", 0))
            self.rate_waits += int(calls.get("rate_waits", 0))
            self.rate_wait_s += float(calls.get("rate_wait_s", 0.0))
            self.rate_limited += int(calls.get("rate_limited", 0))
            self.tokens += int(m.get("input_tokens", 0) or 0) + int(m.get("output_tokens", 0) or 0)
            cost = m.get("cost_usd", 0.0)
            self.cost_usd = None if (cost is None or self.cost_usd is None) else self.cost_usd + float(cost)

    def postfix(self) -> str:
        """``in flight 12 | 41 calls/min | 9.8k tok/min | cache 30 | waits 2 (3 s) | SR 0.91 | $0.12``."""
        with self._lock:
            minutes = max(1e-9, (time.monotonic() - self.t0) / 60.0)
            sr = self.ok / self.done if self.done else 0.0
            cost = "cost ?" if self.cost_usd is None else f"${self.cost_usd:.2f}"
            tok = self.tokens / minutes
            tok_s = f"{tok / 1000:.1f}k" if tok >= 1000 else f"{tok:.0f}"
            waits = f"waits {self.rate_waits} ({self.rate_wait_s:.0f} s)"
            if self.rate_limited:
                waits += f", 429s {self.rate_limited}"
            return (f"in flight {self.in_flight} | {self.model_calls / minutes:.0f} calls/min | {tok_s} tok/min | "
                    f"cache {self.cache_hits} | {waits} | SR {sr:.2f} | {cost}")

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d.pop("_lock", None)
        return d


def plan(cfg: BenchConfig, n_jobs: int) -> tuple[int, int | None, int]:
    """(worker processes, episodes in flight per worker or None for sized-as-it-goes, cap per worker)."""
    workers = max(1, min(cfg.workers, n_jobs))
    if cfg.in_flight:
        workers = max(1, min(workers, cfg.in_flight))
        return workers, max(1, math.ceil(min(cfg.in_flight, n_jobs) / workers)), MAX_PER_WORKER
    return workers, None, memory_cap(workers)


def execute_local(todo: list[Job], args: tuple, cfg: BenchConfig, runtime: Runtime,
                  monitor: SweepMonitor | None = None, fn: Callable[..., dict] | None = None) -> Iterator[dict]:
    """Run ``todo`` on this machine: ``plan(cfg)`` worker processes with their episodes in flight on threads;
    yields each row as its episode ends. With one worker, its episodes run in this process."""
    if not todo:
        return
    workers, per_worker, cap = plan(cfg, len(todo))
    if workers == 1:
        yield from _in_process(todo, args, runtime, per_worker, cap, monitor, fn)
    else:
        yield from _pool(todo, args, runtime, workers, per_worker, cap, monitor, fn)


def _in_process(todo: list[Job], args: tuple, runtime: Runtime, per_worker: int | None, cap: int,
                monitor: SweepMonitor | None, fn: Callable[..., dict] | None) -> Iterator[dict]:
    worker_setup(runtime)
    if per_worker == 1:  # one at a time, on this thread (a person answering; a serial reference run)
        run = fn or _default_fn()
        for job in todo:
            if monitor:
                monitor.start()
            row = run(job, *args)
            row["in_flight"] = 1
            release_memory()
            yield row
        return
    jobs = iter(list(todo))
    lock = threading.Lock()
    events: queue.Queue = queue.Queue()

    def next_job():
        with lock:
            return next(jobs, None)

    def runner() -> None:
        try:
            run_episodes(next_job, args, events.put, in_flight=per_worker, cap=cap,
                         latency_hint_s=runtime.oracle_latency, fn=fn)
        finally:
            events.put(("exit",))

    threading.Thread(target=runner, name="zsip-in-flight", daemon=True).start()
    while True:
        ev = events.get()
        if ev[0] == "start" and monitor:
            monitor.start()
        elif ev[0] == "row":
            yield ev[2]
        elif ev[0] == "exit":
            return


def _pool(todo: list[Job], args: tuple, runtime: Runtime, workers: int, per_worker: int | None, cap: int,
          monitor: SweepMonitor | None, fn: Callable[..., dict] | None) -> Iterator[dict]:
    """Worker processes that ask for jobs; the driver hands them out, so it knows what each holds when one dies."""
    from collections import deque
    from multiprocessing import get_context

    ctx = get_context("spawn")  # no OpenGL state is inherited
    events = ctx.Queue()
    pending = deque(todo)
    procs: dict[int, Any] = {}
    inbox: dict[int, Any] = {}  # worker id -> its job queue
    held: dict[int, dict[tuple, Job]] = {}  # worker id -> the jobs it was given and has not finished
    solo: dict[int, Job | None] = {}  # worker id -> the suspect it runs alone (None once handed out)
    suspects: deque = deque()
    gone: set[int] = set()
    done: set[tuple] = set()
    next_wid = 0

    def spawn(k: int | None, c: int) -> int:
        nonlocal next_wid
        wid, next_wid = next_wid, next_wid + 1
        inbox[wid], held[wid] = ctx.Queue(), {}
        p = ctx.Process(target=_worker_main, args=(wid, inbox[wid], events, args, runtime, k, c, fn), daemon=True,
                        name=f"zsip-worker-{wid}")
        p.start()
        procs[wid] = p
        return wid

    def handle(ev: tuple) -> Iterator[dict]:
        log.debug("event %s", ev[:3] + tuple(getattr(x, "seed", "") for x in ev[3:4]))
        kind, wid = ev[0], ev[1]
        if kind == "want":
            if wid in solo:
                job, solo[wid] = solo[wid], None
            else:
                job = pending.popleft() if pending else None
            if job is not None:
                held[wid][job.key] = job
            inbox[wid].put(job)
        elif kind == "start":
            if monitor:
                monitor.start()
        elif kind == "row":
            job, row = ev[3], ev[4]
            held[wid].pop(job.key, None)
            if job.key not in done:  # a row can arrive after its worker was declared dead: count it once
                done.add(job.key)
                yield row
        elif kind == "exit":
            gone.add(wid)

    def drain() -> Iterator[dict]:
        while True:
            try:
                ev = events.get_nowait()
            except queue.Empty:
                return
            yield from handle(ev)

    for _ in range(workers):
        spawn(per_worker, cap)
    total = len(todo)
    deaths = 0
    last_check = time.monotonic()
    try:
        while len(done) < total:
            try:
                yield from handle(events.get(timeout=0.5))
            except queue.Empty:
                pass
            while suspects and sum(1 for w in solo if w not in gone) < workers:  # each suspect alone
                solo[spawn(1, 1)] = suspects.popleft()
            if time.monotonic() - last_check < 1.0:
                continue
            last_check = time.monotonic()
            dead = [w for w, p in procs.items() if w not in gone and not p.is_alive()]
            if not dead:
                continue
            yield from drain()  # what the dead sent before dying
            for wid in dead:
                gone.add(wid)
                p = procs[wid]
                lost = [j for j in held[wid].values() if j.key not in done]
                held[wid].clear()
                if monitor:
                    monitor.in_flight = max(0, monitor.in_flight - len(lost))
                deaths += 1
                if wid in solo:  # it ran one episode alone: that episode brings its process down
                    for job in lost:
                        done.add(job.key)
                        yield _crash_row(job, f"WorkerDied: the worker process running this episode alone died "
                                              f"(exit code {p.exitcode})")
                    continue
                if deaths > workers + total:  # workers die whatever they run (a broken set-up): stop trying
                    for job in [*lost, *pending, *suspects]:
                        if job.key not in done:
                            done.add(job.key)
                            yield _crash_row(job, f"WorkerDied: worker processes keep dying (exit code {p.exitcode})")
                    pending.clear()
                    suspects.clear()
                    continue
                log.warning("a worker process died (exit code %s) with %d episode(s) in flight; each is run again "
                            "alone to find the one that brought it down", p.exitcode, len(lost))
                suspects.extend(lost)
                if pending:
                    spawn(per_worker, cap)  # a worker in its place for what is still to run
    finally:
        for q in inbox.values():  # workers still asking get told to stop
            with contextlib.suppress(Exception):  # a closed queue
                q.put_nowait(None)
        for p in procs.values():
            p.join(timeout=2)
            if p.is_alive():
                p.terminate()
                p.join(timeout=5)

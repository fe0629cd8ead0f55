"""A sweep's episodes on Ray actors: on a private Ray on this machine, or on a cluster started with ``ray start``.

Where things are written. The driver (the process running ``zsip bench``)
writes everything under ``OUT``: ``results.jsonl``, ``config.json``, the
summaries and every ``OUT/episodes/...`` folder. An episode is written
into a temporary folder on the node that runs it, which returns that folder,
packed, with its results row; the driver unpacks it into
``OUT/episodes/TASK/METHOD/VLM/seedN`` and then appends the row. No shared
file system is needed, and a node lost mid-episode leaves nothing of that
try in ``OUT``.

Episodes in flight. Each Ray worker is a threaded actor (:class:`EpisodeActor`,
one per CPU of the cluster, ``--workers`` on a Ray of this machine) that runs
several episodes at once, one per thread, exactly as a worker process of the
local executor does (:mod:`zsip.eval.inflight`): the actor sizes its count to
the latency it measures (within its node's memory), or ``--in-flight K`` over
the sweep is shared out among the actors; the driver hands each actor work up
to its count. The actor is given the sweep's :class:`~zsip.eval.inflight.Runtime`
(response cache, rate limits, the oracle's latency, clutter) when it starts.

Node loss. An episode whose actor died (its worker process, or its node)
is run again, up to :data:`MAX_RETRIES` times, each time alone on an actor
with nothing else in flight (so an episode that kills its process takes no
sibling down twice); an episode that returned, crashed or not, is never run
again: a crash is already a row. An actor that dies is replaced, and the
replacement gets work once it has started (on a cluster that lost a node,
maybe never). An episode still lost after its retries becomes a ``crashed``
row with the Ray error, and the next ``zsip bench`` over the same folder runs
it again, as it does any crashed episode. Each episode returns one row, which
the driver appends once, so an episode is never recorded twice.

Each row records ``node`` (the Ray node id that ran it), ``host`` (that
node's hostname), ``attempt`` (0 on the first try, 1 after one retry, ...),
``in_flight`` (episodes its actor was running as it began) and ``executor``
(``"ray"``).
"""

from __future__ import annotations

import contextlib
import io
import math
import os
import shutil
import socket
import tarfile
import tempfile
import threading
import time
from collections import deque
from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from zsip.errors import ZsipError

if TYPE_CHECKING:
    from zsip.eval.bench import BenchConfig, Job
    from zsip.eval.inflight import Runtime, SweepMonitor

#: retries of an episode whose worker or node died, before it is recorded as crashed (and run again on resume)
MAX_RETRIES = 3
#: seconds the sweep waits for an actor to start when none is running (a cluster with no CPU free) before it
#: records what is left as crashed
START_TIMEOUT_S = 300.0
#: seconds to wait for the cluster's address to answer before saying it cannot be reached
CONNECT_TIMEOUT_S = 10.0


def ray_address(given: str | None) -> str | None:
    """The cluster to use: ``--ray-address``, else ``RAY_ADDRESS``, else None (a private Ray on this machine)."""
    return (given or "").strip() or os.environ.get("RAY_ADDRESS", "").strip() or None


def execute_ray(todo: list[Job], args: tuple, cfg: BenchConfig, runtime: Runtime | None = None,
                monitor: SweepMonitor | None = None) -> Iterable[dict]:
    """Run ``todo`` on Ray actors, several episodes in flight on each; yields each episode's row as it ends
    (its folder already unpacked under ``out``)."""
    from zsip.eval.inflight import Runtime
    from zsip.extras import require

    ray = require("ray")
    out, task_args = Path(args[0]), args[1:]
    started = False
    if not ray.is_initialized():
        address = ray_address(cfg.ray_address)
        if address:
            _check_reachable(address)
            ray.init(address=address, log_to_driver=False)
        else:  # "local": never attach to a cluster this machine happens to run
            ray.init(address="local", num_cpus=cfg.workers, include_dashboard=False, log_to_driver=False)
        started = True
    pool = _ActorPool(ray, runtime or Runtime(), cfg, len(todo), task_args, monitor)
    try:
        for job, row, packed in pool.run(todo):
            if packed is not None:
                _unpack(packed, job.folder(out))
            yield row | {"executor": "ray"}
    finally:
        pool.close()  # a sweep stopped early leaves no episode running
        if started:
            ray.shutdown()


class _Actor:
    """The driver's view of one :class:`EpisodeActor`: its handle, its count, what it holds."""

    def __init__(self, handle: Any, ready: Any):
        self.handle, self.ready = handle, ready  # ready: its first target() call, answered once it runs
        self.target = 0  # 0 until it has started
        self.held: dict[Any, tuple[Job, int]] = {}  # ref -> (job, attempt)
        self.solo = False  # it runs a retried episode alone
        self.alive = True


class _ActorPool:
    """Hands out episodes to the actors up to each one's count; re-runs those of an actor that died."""

    def __init__(self, ray, runtime: Runtime, cfg: BenchConfig, n_jobs: int, task_args: tuple, monitor):
        from zsip.eval.inflight import MAX_PER_WORKER

        self.ray, self.runtime, self.task_args, self.monitor = ray, runtime, task_args, monitor
        cpus = int(ray.cluster_resources().get("CPU", 1))  # an actor per CPU (a local Ray: --workers of them)
        self.n = max(1, min(cpus, n_jobs))
        self.fixed = None
        if cfg.in_flight:
            self.n = max(1, min(self.n, cfg.in_flight))
            self.fixed = max(1, math.ceil(min(cfg.in_flight, n_jobs) / self.n))
        self.cls = ray.remote(EpisodeActor).options(num_cpus=1, max_concurrency=MAX_PER_WORKER + 1, max_restarts=0)
        self.actors: list[_Actor] = []
        self.deaths = 0
        self.n_jobs = n_jobs

    def spawn(self) -> None:
        handle = self.cls.remote(self.runtime, self.fixed)
        self.actors.append(_Actor(handle, handle.target.remote()))

    def submit(self, a: _Actor, job: Job, attempt: int) -> None:
        a.held[a.handle.run.remote(job, attempt, *self.task_args)] = (job, attempt)
        if self.monitor is not None:
            self.monitor.start()

    def dispatch(self, pending: deque, retry: deque) -> None:
        live = [a for a in self.actors if a.alive and a.target and not a.solo]
        for a in live:  # a retried episode runs alone, on an actor with nothing else in flight
            if retry and not a.held:
                self.submit(a, *retry.popleft())
                a.solo = True
        if retry:  # the others take no new work until every retry has found an idle actor
            return
        for a in live:
            while pending and not a.solo and len(a.held) < a.target:
                self.submit(a, pending.popleft(), 0)

    def died(self, a: _Actor, exc: Exception, retry: deque) -> list[tuple[Job, dict]]:
        """``a`` is gone: its episodes go back for a retry (or become crashed rows); a new actor in its place."""
        a.alive = False
        with contextlib.suppress(Exception):  # already gone
            self.ray.kill(a.handle, no_restart=True)
        lost = list(a.held.values())
        a.held.clear()
        rows = []
        for job, attempt in lost:
            if attempt >= MAX_RETRIES:
                rows.append((job, _lost(job, exc, self.ray) | {"attempt": attempt}))
            else:
                retry.append((job, attempt + 1))
                if self.monitor is not None:  # it starts again when it is handed out
                    self.monitor.in_flight = max(0, self.monitor.in_flight - 1)
        self.deaths += 1
        if self.deaths <= self.n + self.n_jobs:  # actors that die whatever they run are not replaced for ever
            self.spawn()
        return rows

    def run(self, todo: list[Job]) -> Iterable[tuple[Job, dict, bytes | None]]:
        ray = self.ray
        for _ in range(self.n):
            self.spawn()
        pending, retry = deque(todo), deque()
        stalled_since = None
        while pending or retry or any(a.held for a in self.actors):
            self.dispatch(pending, retry)
            waiting = {ref: (a, False) for a in self.actors if a.alive for ref in a.held}
            waiting |= {a.ready: (a, True) for a in self.actors if a.alive and not a.target}
            if not any(a.held for a in self.actors) and not any(a.alive and a.target for a in self.actors):
                stalled_since = stalled_since or time.monotonic()  # no actor running and none has started
                if time.monotonic() - stalled_since > START_TIMEOUT_S or not waiting:
                    for job, attempt in [*((j, 0) for j in pending), *retry]:
                        yield job, _unstarted(job, attempt), None
                    return
            else:
                stalled_since = None
            ready, _ = ray.wait(list(waiting), num_returns=1, timeout=1.0)
            for ref in ready:
                a, is_start = waiting[ref]
                if not a.alive:  # died with an earlier ref of this round
                    continue
                if is_start:
                    try:
                        a.target = max(1, int(ray.get(ref)))
                    except ray.exceptions.RayError as exc:
                        for job, row in self.died(a, exc, retry):
                            yield job, row, None
                    continue
                job, attempt = a.held[ref]
                try:
                    row, packed, target = ray.get(ref)
                except ray.exceptions.RayActorError as exc:  # the actor's process or node died: all it held
                    for lost_job, row in self.died(a, exc, retry):
                        yield lost_job, row, None
                    continue
                except ray.exceptions.RayError as exc:  # the episode raised past run_job: a row, not retried
                    row, packed, target = _lost(job, exc, ray) | {"attempt": attempt}, None, a.target
                del a.held[ref]
                a.target, a.solo = max(1, int(target)), False
                yield job, row, packed

    def close(self) -> None:
        for a in self.actors:
            for ref in a.held:
                with contextlib.suppress(Exception):  # an actor task that already ended or cannot be cancelled
                    self.ray.cancel(ref)
            with contextlib.suppress(Exception):  # already gone
                self.ray.kill(a.handle, no_restart=True)


class EpisodeActor:
    """Episodes in flight in one Ray worker process, one per thread of the actor (``max_concurrency``).

    It installs the sweep's :class:`~zsip.eval.inflight.Runtime` once and keeps an
    :class:`~zsip.eval.inflight.InFlightSizer` (``fixed`` episodes, or sized to the latency it measures
    within its node's memory); every :meth:`run` returns the count it wants next.
    """

    def __init__(self, runtime: Runtime, fixed: int | None = None):
        import zsip  # noqa: F401  (the OpenGL back end before MuJoCo loads)
        from zsip.eval.inflight import InFlightSizer, memory_cap, worker_setup

        worker_setup(runtime)
        self.sizer = InFlightSizer(fixed, memory_cap(_node_cpus()), runtime.oracle_latency)
        self._start_lock = threading.Lock()
        self._last_start = 0.0

    def target(self) -> int:
        return self.sizer.target()

    def run(self, job: Job, attempt: int, *task_args: Any) -> tuple[dict, bytes | None, int]:
        from zsip.eval.inflight import STAGGER_S, release_memory

        with self._start_lock:  # starts STAGGER_S apart, as in a worker process
            time.sleep(max(0.0, self._last_start + STAGGER_S - time.monotonic()))
            self._last_start = time.monotonic()
        token = self.sizer.started()
        n = self.sizer.active
        row: dict = {}
        try:
            row, packed = _run_on_node(job, *task_args)
        finally:
            release_memory()
            self.sizer.finished(row, token)
        row.update(attempt=attempt, in_flight=n)
        return row, packed, self.sizer.target()


def _node_cpus() -> int:
    """CPUs Ray gives this node (its actors share its memory), else the machine's."""
    import ray

    node = ray.get_runtime_context().get_node_id()
    for n in ray.nodes():
        if n.get("NodeID") == node:
            return max(1, int(n.get("Resources", {}).get("CPU", 1)))
    return max(1, os.cpu_count() or 1)


def _run_on_node(job: Job, max_steps: int, oracle_noise: float, save: bool,
                 judge: str | None = None) -> tuple[dict, bytes | None]:
    """One episode in a scratch folder on this node; its row and its folder packed as a tar."""
    import ray

    from zsip.eval.bench import run_job

    scratch = Path(tempfile.mkdtemp(prefix="zsip-episode-"))
    try:
        row = run_job(job, str(scratch), max_steps, oracle_noise, save, judge)
        folder = job.folder(scratch)
        packed = _pack(folder) if save and folder.is_dir() else None
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    row.update(node=ray.get_runtime_context().get_node_id(), host=socket.gethostname())
    return row, packed


def _lost(job: Job, exc: Exception, ray) -> dict:
    """The row of an episode the cluster did not bring back (its task failed, or its retries ran out)."""
    message = " ".join(str(exc).split())[:600]
    if not isinstance(exc, ray.exceptions.RayTaskError):  # a worker or node died on every try
        message = f"lost after {MAX_RETRIES} retries: {message}"
    return {"task": job.task, "method": job.method, "vlm": job.vlm, "seed": job.seed, "success": False,
            "status": "crashed", "error": f"{type(exc).__name__}: {message}", "metrics": {},
            "node": None, "host": None, "attempt": None}


def _unstarted(job: Job, attempt: int) -> dict:
    """The row of an episode no actor could be started for."""
    return {"task": job.task, "method": job.method, "vlm": job.vlm, "seed": job.seed, "success": False,
            "status": "crashed", "error": f"RayWorkerUnavailable: no Ray actor could be started in "
            f"{START_TIMEOUT_S:.0f} s (a cluster with no CPU free?)", "metrics": {}, "node": None, "host": None,
            "attempt": attempt}


def _pack(folder: Path) -> bytes:
    buf = io.BytesIO()
    with tarfile.open(fileobj=buf, mode="w") as tar:  # PNGs and GIFs are compressed already
        tar.add(folder, arcname=".")
    return buf.getvalue()


def _unpack(packed: bytes, dest: Path) -> None:
    """Put an episode folder in place whole: unpacked beside ``dest``, then renamed over it."""
    dest.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{dest.name}-", dir=dest.parent))
    try:
        with tarfile.open(fileobj=io.BytesIO(packed)) as tar:
            tar.extractall(staging, filter="data")
        if dest.exists():  # an earlier run's folder of an episode that crashed and runs again
            shutil.rmtree(dest)
        staging.rename(dest)
    finally:
        shutil.rmtree(staging, ignore_errors=True)


def _check_reachable(address: str) -> None:
    """Fail at once on a cluster address nothing listens on (``ray.init`` would retry for minutes)."""
    if address in ("auto", "local") or "://" in address:
        return
    host, _, port = address.rpartition(":")
    if not host or not port.isdigit():
        raise ZsipError(f"Ray address {address!r} is not HOST:PORT (the head's `ray start --head --port PORT`)")
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=CONNECT_TIMEOUT_S).close()
    except OSError as exc:
        raise ZsipError(f"cannot reach the Ray cluster at {address} ({exc.strerror or exc}); is its head running "
                        f"(`ray start --head --port {port}`), and is this the address it printed?") from exc

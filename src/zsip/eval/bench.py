"""The benchmark sweep: tasks x methods x VLMs x trials, in parallel, appended as it goes, resumable.

Each finished episode becomes one line of ``OUT/results.jsonl``, written
and flushed the moment it ends, so an interrupted sweep loses at most the
episodes still running; a rerun reads the file and skips every episode
already in it (one whose run crashed is tried again). An episode that raises
is recorded with its error and the sweep goes on. Episodes run in a process
pool by default (``workers`` processes, started with ``spawn`` so that no
OpenGL state is shared, each with several episodes in flight on threads
while they wait for the model: :mod:`zsip.eval.inflight`), or on Ray actors (``executor="ray"``, for a
cluster, as many episodes in flight on each: :mod:`zsip.eval.ray_executor`) through the same function, so
both give the same rows; each row also names its executor and node. A VLM
answered by a person (``human``, :data:`SERIAL_PROVIDERS`) runs one episode
at a time in this process (workers 1), so the page keeps one URL.
"""

from __future__ import annotations

import functools
import json
import logging
import os
import socket
import traceback
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass, field, replace
from itertools import product
from pathlib import Path

from zsip.errors import ZsipError
from zsip.eval.records import json_default, prepare_dir

EXECUTORS = ("process", "ray")
#: VLM providers that answer one request at a time in this process (a person's page): one episode at a time
SERIAL_PROVIDERS = ("human",)
log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Job:
    task: str
    method: str
    vlm: str
    seed: int

    @property
    def key(self) -> tuple[str, str, str, int]:
        return (self.task, self.method, self.vlm, self.seed)

    def folder(self, out: Path) -> Path:
        vlm = "".join(c if c.isalnum() or c in "-_." else "_" for c in self.vlm)
        return Path(out) / "episodes" / self.task / self.method / vlm / f"seed{self.seed}"


@dataclass
class BenchConfig:
    tasks: list[str]
    methods: list[str]
    vlms: list[str] = field(default_factory=lambda: ["oracle"])
    trials: int = 10
    first_seed: int = 0
    workers: int = max(1, os.cpu_count() or 1)
    executor: str = "process"
    max_steps: int = 5
    oracle_noise: float = 0.0
    judge: str | None = None  # a model judge's VLM string beside the rule grader (zsip.agent.judge)
    save_episodes: bool = True  # each episode's folder (images, report) under OUT/episodes/
    ray_address: str | None = None  # executor "ray": a cluster's HOST:PORT (None: RAY_ADDRESS, else a local Ray)
    in_flight: int = 0  # episodes at once over the sweep (threads in the workers); 0: sized to the model's latency
    cache: bool = True  # the response cache in OUT/vlm-cache/ (zsip.vlm.cache)
    oracle_latency: float = 0.0  # seconds the oracle waits before each reply (a simulated slow model)
    oracle_jitter: float = 0.0
    rpm: float | None = None  # requests/min for every model provider of the sweep (None: the published defaults)
    tpm: float | None = None  # tokens/min, likewise
    clutter: int | None = None  # the most desk distractors a scene gets (zsip.tasks.clutter); None: the default, 0: none


def validate(cfg: BenchConfig) -> None:
    from zsip.baselines.methods import get_method
    from zsip.tasks import get_task
    from zsip.vlm.factory import parse_spec

    for t in cfg.tasks:
        get_task(t)
    for m in cfg.methods:
        get_method(m)
    for v in cfg.vlms:
        parse_spec(v)
    if cfg.trials < 1:
        raise ZsipError(f"--trials must be at least 1, got {cfg.trials}")
    if cfg.clutter is not None and cfg.clutter < 0:
        raise ZsipError(f"--clutter must be 0 (no distractors) or more, got {cfg.clutter}")
    if cfg.workers < 1:
        raise ZsipError(f"--workers must be at least 1, got {cfg.workers}")
    if cfg.executor not in EXECUTORS:
        raise ZsipError(f"unknown executor {cfg.executor!r}; executors: {', '.join(EXECUTORS)}")
    if cfg.ray_address and cfg.executor != "ray":
        raise ZsipError(f"--ray-address {cfg.ray_address} needs --executor ray")
    if cfg.in_flight < 0:
        raise ZsipError(f"--in-flight must be 0 (sized to the model's latency) or more, got {cfg.in_flight}")
    if cfg.oracle_latency < 0 or cfg.oracle_jitter < 0:
        raise ZsipError(f"--oracle-latency and its jitter must be non-negative, got {cfg.oracle_latency}, "
                        f"{cfg.oracle_jitter}")
    for name in ("rpm", "tpm"):
        if getattr(cfg, name) is not None and getattr(cfg, name) < 0:
            raise ZsipError(f"--{name} must be positive (0: no limit), got {getattr(cfg, name)}")


def jobs(cfg: BenchConfig) -> list[Job]:
    """Every episode of the sweep; a method without a VLM (the expert) runs once per task and seed."""
    from zsip.baselines.methods import get_method

    out = []
    for task, method, seed in product(cfg.tasks, cfg.methods, range(cfg.first_seed, cfg.first_seed + cfg.trials)):
        vlms = cfg.vlms if get_method(method).uses_vlm else ["none"]
        out += [Job(task, method, vlm, seed) for vlm in vlms]
    return out


def longest_first(todo: list[Job], max_steps: int = 5) -> list[Job]:
    """``todo`` with the episodes expected to wait longest on the model first (ties keep their order).

    With a slow model a sweep cannot end before its longest episode does: a
    PIVOT episode of five steps asks some 35 questions, three minutes at 5 s
    each, as long as a whole 32-episode sweep takes at zero latency; started
    last, it alone keeps the sweep running. The guess is the method's calls per
    step times the expert's steps in that scene (at most ``max_steps``), plus
    one for the answer (longest processing time first, the classic rule for a
    pool of machines).
    """
    from zsip.baselines.methods import get_method
    from zsip.tasks import get_task

    @functools.cache
    def steps(task: str, seed: int) -> int:
        try:
            return get_task(task).expert_steps(seed)
        except Exception:  # noqa: BLE001 - a scene that cannot be laid out fails in its episode, not here
            return 0

    def guess(job: Job) -> int:
        m = get_method(job.method)
        if not m.uses_vlm:
            return 0
        return m.calls_per_step * (min(steps(job.task, job.seed), m.max_steps or max_steps) + 1)

    return sorted(todo, key=guess, reverse=True)


def read_results(path: Path) -> list[dict]:
    """The rows of a results file (a line cut short by a crash is skipped)."""
    rows = []
    if Path(path).is_file():
        for line in Path(path).read_text().splitlines():
            try:
                rows.append(json.loads(line))
            except json.JSONDecodeError:
                continue
    return rows


def run_job(job: Job, out: str, max_steps: int, oracle_noise: float, save: bool, judge: str | None = None,
            runtime=None) -> dict:
    """One episode as a results row; never raises (a crash becomes a row with ``error``).

    ``runtime`` (:class:`zsip.eval.inflight.Runtime`; default: the one this process installed with
    ``worker_setup``) gives the response cache and the oracle's latency; the row's ``calls`` say what the
    model calls cost (calls, cache hits, rate-limit waits: :mod:`zsip.vlm.callstats`)."""
    import zsip  # noqa: F401  (a spawned worker chooses the OpenGL back end first)
    from zsip.eval.episode import EpisodeConfig, run_episode
    from zsip.eval.inflight import current_runtime
    from zsip.vlm import callstats

    rt = runtime or current_runtime()
    row = {"task": job.task, "method": job.method, "vlm": job.vlm, "seed": job.seed}
    folder = job.folder(Path(out)) if save else None
    with callstats.collect() as calls:
        try:
            vlm = "oracle" if job.vlm == "none" else job.vlm
            oracle = vlm == "oracle"
            ep = run_episode(job.task, job.seed, folder, EpisodeConfig(
                method=job.method, vlm=vlm, oracle_noise=oracle_noise if oracle else 0.0,
                max_steps=max_steps, animation_period_s=0.0, judge=judge,
                oracle_latency=rt.oracle_latency if oracle else 0.0, oracle_jitter=rt.oracle_jitter if oracle else 0.0,
                cache=rt.cache, clutter=rt.clutter))
            row.update(success=ep.success, status=ep.status, answer=ep.answer, expected=ep.expected,
                       verdict=ep.verdict, grader=ep.grader, verdicts=ep.verdicts,
                       metrics=ep.metrics, episode=str(folder.relative_to(out)) if folder else None)
        except Exception as exc:  # noqa: BLE001 - one broken episode must not stop the sweep
            row.update(success=False, status="crashed", error=f"{type(exc).__name__}: {exc}",
                       traceback=traceback.format_exc(limit=8), metrics={})
    row["calls"] = calls.to_dict()
    return row


def _end_torn_line(path: Path) -> None:
    """A sweep killed mid-write leaves a last line without its newline; end it so new rows start clean."""
    if path.is_file() and path.stat().st_size:
        with open(path, "rb") as f:
            f.seek(-1, os.SEEK_END)
            torn = f.read(1) != b"\n"
        if torn:
            with open(path, "a") as f:
                f.write("\n")


def _append(path: Path, row: dict) -> None:
    with open(path, "a") as f:
        f.write(json.dumps(row, default=json_default) + "\n")
        f.flush()
        os.fsync(f.fileno())


def run_bench(cfg: BenchConfig, out: Path, progress: Callable[[dict, int, int], None] | None = None,
              monitor=None) -> list[dict]:
    """Run what is missing from ``out/results.jsonl``; returns all rows (old and new).

    ``monitor`` (:class:`zsip.eval.inflight.SweepMonitor`) is kept up to date for a progress bar."""
    validate(cfg)
    serial = [v for v in cfg.vlms if v.partition(":")[0].strip().lower() in SERIAL_PROVIDERS]
    if serial and (cfg.workers != 1 or cfg.executor != "process" or cfg.in_flight != 1):
        log.warning("--vlm %s: one episode at a time in this process (workers 1, in flight 1, executor process)",
                    serial[0])
        cfg = replace(cfg, workers=1, executor="process", in_flight=1)
    out = prepare_dir(out)
    (out / "config.json").write_text(json.dumps(asdict(cfg), indent=2))
    results = out / "results.jsonl"
    old = read_results(results)
    _end_torn_line(results)
    done = {(r["task"], r["method"], r["vlm"], r["seed"]) for r in old if not r.get("error")}
    todo = [j for j in dict.fromkeys(jobs(cfg)) if j.key not in done]  # a task or seed named twice runs once
    todo = longest_first(todo, cfg.max_steps)
    rows = [r for r in old if not r.get("error")]
    total = len(rows) + len(todo)
    args = (str(out), cfg.max_steps, cfg.oracle_noise, cfg.save_episodes, cfg.judge)
    if monitor is not None:
        monitor.total, monitor.resumed = total, len(rows)
    for row in _execute(todo, args, cfg, monitor):
        _append(results, row)
        rows.append(row)
        if monitor is not None:
            monitor.finished(row)
        if progress:
            progress(row, len(rows), total)
    return rows


def _execute(todo: list[Job], args: tuple, cfg: BenchConfig, monitor=None) -> Iterable[dict]:
    if not todo:
        return
    if cfg.executor == "ray":  # rows carry node (Ray node id), host, attempt and executor
        from zsip.eval.inflight import runtime_for
        from zsip.eval.ray_executor import execute_ray

        # each actor gets the cache, latency, limits and clutter
        yield from execute_ray(todo, args, cfg, runtime_for(cfg, args[0]), monitor)
        return
    host = socket.gethostname()
    for row in _execute_process(todo, args, cfg, monitor):
        yield row | {"node": host, "host": host, "executor": "process"}


def _execute_process(todo: list[Job], args: tuple, cfg: BenchConfig, monitor=None) -> Iterable[dict]:
    """``workers`` processes (started with ``spawn``), each with its episodes in flight on threads
    (:mod:`zsip.eval.inflight`); one worker runs them in this process."""
    from zsip.eval.inflight import execute_local, runtime_for

    yield from execute_local(todo, args, cfg, runtime_for(cfg, args[0]), monitor)

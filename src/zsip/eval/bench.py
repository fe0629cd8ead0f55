"""The benchmark sweep: tasks x methods x VLMs x trials, in parallel, appended as it goes, resumable.

Each finished episode becomes one line of ``OUT/results.jsonl``, written
and flushed the moment it ends, so an interrupted sweep loses at most the
episodes still running; a rerun reads the file and skips every episode
already in it (one whose run crashed is tried again). An episode that raises
is recorded with its error and the sweep goes on. Episodes run in a process
pool by default (``workers`` processes, started with ``spawn`` so that no
OpenGL state is shared), or as Ray tasks (``executor="ray"``, for a
cluster: :mod:`zsip.eval.ray_executor`) through the same function, so
both give the same rows; each row also names its executor and node. A VLM
answered by a person (``human``, :data:`SERIAL_PROVIDERS`) runs one episode
at a time in this process (workers 1), so the page keeps one URL.
"""

from __future__ import annotations

import json
import logging
import os
import socket
import traceback
from collections.abc import Callable, Iterable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, field, replace
from itertools import product
from multiprocessing import get_context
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
    if cfg.workers < 1:
        raise ZsipError(f"--workers must be at least 1, got {cfg.workers}")
    if cfg.executor not in EXECUTORS:
        raise ZsipError(f"unknown executor {cfg.executor!r}; executors: {', '.join(EXECUTORS)}")
    if cfg.ray_address and cfg.executor != "ray":
        raise ZsipError(f"--ray-address {cfg.ray_address} needs --executor ray")


def jobs(cfg: BenchConfig) -> list[Job]:
    """Every episode of the sweep; a method without a VLM (the expert) runs once per task and seed."""
    from zsip.baselines.methods import get_method

    out = []
    for task, method, seed in product(cfg.tasks, cfg.methods, range(cfg.first_seed, cfg.first_seed + cfg.trials)):
        vlms = cfg.vlms if get_method(method).uses_vlm else ["none"]
        out += [Job(task, method, vlm, seed) for vlm in vlms]
    return out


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


def run_job(job: Job, out: str, max_steps: int, oracle_noise: float, save: bool, judge: str | None = None) -> dict:
    """One episode as a results row; never raises (a crash becomes a row with ``error``)."""
    import zsip  # noqa: F401  (a spawned worker chooses the OpenGL back end first)
    from zsip.eval.episode import EpisodeConfig, run_episode

    row = {"task": job.task, "method": job.method, "vlm": job.vlm, "seed": job.seed}
    folder = job.folder(Path(out)) if save else None
    try:
        vlm = "oracle" if job.vlm == "none" else job.vlm
        ep = run_episode(job.task, job.seed, folder, EpisodeConfig(
            method=job.method, vlm=vlm, oracle_noise=oracle_noise if vlm == "oracle" else 0.0,
            max_steps=max_steps, animation_period_s=0.0, judge=judge))
        row.update(success=ep.success, status=ep.status, answer=ep.answer, expected=ep.expected,
                   verdict=ep.verdict, grader=ep.grader, verdicts=ep.verdicts,
                   metrics=ep.metrics, episode=str(folder.relative_to(out)) if folder else None)
    except Exception as exc:  # noqa: BLE001 - one broken episode must not stop the sweep
        row.update(success=False, status="crashed", error=f"{type(exc).__name__}: {exc}",
                   traceback=traceback.format_exc(limit=8), metrics={})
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


def run_bench(cfg: BenchConfig, out: Path, progress: Callable[[dict, int, int], None] | None = None) -> list[dict]:
    """Run what is missing from ``out/results.jsonl``; returns all rows (old and new)."""
    validate(cfg)
    serial = [v for v in cfg.vlms if v.partition(":")[0].strip().lower() in SERIAL_PROVIDERS]
    if serial and (cfg.workers != 1 or cfg.executor != "process"):
        log.warning("--vlm %s: one episode at a time in this process (workers 1, executor process)", serial[0])
        cfg = replace(cfg, workers=1, executor="process")
    out = prepare_dir(out)
    (out / "config.json").write_text(json.dumps(asdict(cfg), indent=2))
    results = out / "results.jsonl"
    old = read_results(results)
    _end_torn_line(results)
    done = {(r["task"], r["method"], r["vlm"], r["seed"]) for r in old if not r.get("error")}
    todo = [j for j in dict.fromkeys(jobs(cfg)) if j.key not in done]  # a task or seed named twice runs once
    rows = [r for r in old if not r.get("error")]
    total = len(rows) + len(todo)
    args = (str(out), cfg.max_steps, cfg.oracle_noise, cfg.save_episodes, cfg.judge)
    for row in _execute(todo, args, cfg):
        _append(results, row)
        rows.append(row)
        if progress:
            progress(row, len(rows), total)
    return rows


def _execute(todo: list[Job], args: tuple, cfg: BenchConfig) -> Iterable[dict]:
    if not todo:
        return
    if cfg.executor == "ray":  # rows carry node (Ray node id), host, attempt and executor
        from zsip.eval.ray_executor import execute_ray

        yield from execute_ray(todo, args, cfg)
        return
    host = socket.gethostname()
    for row in _execute_process(todo, args, cfg):
        yield row | {"node": host, "host": host, "executor": "process"}


def _execute_process(todo: list[Job], args: tuple, cfg: BenchConfig) -> Iterable[dict]:
    if cfg.workers == 1:
        for job in todo:
            yield run_job(job, *args)
        return
    with ProcessPoolExecutor(max_workers=cfg.workers, mp_context=get_context("spawn")) as pool:
        futures = [pool.submit(run_job, job, *args) for job in todo]
        for fut in as_completed(futures):
            yield fut.result()

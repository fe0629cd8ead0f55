"""A sweep's episodes as Ray tasks: on a private Ray on this machine, or on a cluster started with ``ray start``.

Where things are written. The driver (the process running ``zsip bench``)
writes everything under ``OUT``: ``results.jsonl``, ``config.json``, the
summaries and every ``OUT/episodes/...`` folder. A task writes its episode
into a temporary folder on the node that runs it and returns that folder,
packed, with its results row; the driver unpacks it into
``OUT/episodes/TASK/METHOD/VLM/seedN`` and then appends the row. No shared
file system is needed, and a node lost mid-episode leaves nothing of that
try in ``OUT``.

Node loss. Each task is retried up to :data:`MAX_RETRIES` times when its
worker process or its node dies (Ray's task retries; an episode that
returned, crashed or not, is never retried: a crash is already a row). A
task still lost after that becomes a ``crashed`` row with the Ray error,
and the next ``zsip bench`` over the same folder runs it again, as it does
any crashed episode. Each task returns one row, which the driver appends
once, so an episode is never recorded twice.

Each row records ``node`` (the Ray node id that ran it), ``host`` (that
node's hostname), ``attempt`` (0 on the first try, 1 after one retry, ...)
and ``executor`` (``"ray"``).
"""

from __future__ import annotations

import io
import os
import shutil
import socket
import tarfile
import tempfile
from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING

from zsip.errors import ZsipError

if TYPE_CHECKING:
    from zsip.eval.bench import BenchConfig, Job

#: retries of an episode whose worker or node died, before it is recorded as crashed (and run again on resume)
MAX_RETRIES = 3
#: seconds to wait for the cluster's address to answer before saying it cannot be reached
CONNECT_TIMEOUT_S = 10.0


def ray_address(given: str | None) -> str | None:
    """The cluster to use: ``--ray-address``, else ``RAY_ADDRESS``, else None (a private Ray on this machine)."""
    return (given or "").strip() or os.environ.get("RAY_ADDRESS", "").strip() or None


def execute_ray(todo: list[Job], args: tuple, cfg: BenchConfig) -> Iterable[dict]:
    """Run ``todo`` as Ray tasks; yields each episode's row as it ends (its folder already unpacked under ``out``)."""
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
    pending: list = []
    try:
        remote = ray.remote(num_cpus=1, max_retries=MAX_RETRIES, retry_exceptions=False)(_run_on_node)
        jobs = {remote.remote(job, *task_args): job for job in todo}
        pending = list(jobs)
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            job = jobs.pop(ready[0])
            try:
                row, packed = ray.get(ready[0])
            except ray.exceptions.RayError as exc:
                row, packed = _lost(job, exc, ray), None
            if packed is not None:
                _unpack(packed, job.folder(out))
            yield row | {"executor": "ray"}
    finally:
        for ref in pending:  # the sweep was stopped early: do not leave its episodes running
            ray.cancel(ref)
        if started:
            ray.shutdown()


def _run_on_node(job: Job, max_steps: int, oracle_noise: float, save: bool,
                 judge: str | None = None) -> tuple[dict, bytes | None]:
    """The Ray task: one episode in a scratch folder on this node; its row and its folder packed as a tar."""
    import ray

    from zsip.eval.bench import run_job

    scratch = Path(tempfile.mkdtemp(prefix="zsip-episode-"))
    try:
        row = run_job(job, str(scratch), max_steps, oracle_noise, save, judge)
        folder = job.folder(scratch)
        packed = _pack(folder) if save and folder.is_dir() else None
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    row.update(node=ray.get_runtime_context().get_node_id(), host=socket.gethostname(), attempt=_attempt())
    return row, packed


def _attempt() -> int | None:
    """Which try of its task this is (0: the first). Ray has no public call for it; None if this one goes."""
    try:
        from ray._private.worker import global_worker

        return int(global_worker.core_worker.get_current_task_attempt_number())
    except Exception:  # noqa: BLE001 - a private API: the row goes without it rather than fail
        return None


def _lost(job: Job, exc: Exception, ray) -> dict:
    """The row of an episode the cluster did not bring back (its task failed, or its retries ran out)."""
    message = " ".join(str(exc).split())[:600]
    if not isinstance(exc, ray.exceptions.RayTaskError):  # a worker or node died on every try
        message = f"lost after {MAX_RETRIES} retries: {message}"
    return {"task": job.task, "method": job.method, "vlm": job.vlm, "seed": job.seed, "success": False,
            "status": "crashed", "error": f"{type(exc).__name__}: {message}", "metrics": {},
            "node": None, "host": None, "attempt": None}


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

"""A sweep on a two-node Ray cluster on 127.0.0.1, and a sweep that loses its worker node half-way.

Each node is its own ``ray start --block`` process, in its own session and
process group, with ``--num-cpus 1`` and its own temp dir; the sweeps are
``zsip bench`` processes connected to it. Everything started here is stopped
by its process id (a node: its process group, then whatever is still in its
session, which is where Ray's worker processes are), also when a test fails.
``ray stop`` is never used: it stops every Ray on the machine.

Every address stays 127.0.0.1. Ray rewrites a 127.0.0.1 address to the
machine's outward one (``resolve_ip_for_localhost``) unless
``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0``, and with that variable set it refuses
to start a worker node; so the head and the sweeps run with the variable, and
the worker node's ``ray start`` runs with that one rewrite turned off.
"""

from __future__ import annotations

import collections
import ctypes
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

from zsip.errors import ZsipError
from zsip.eval.bench import BenchConfig, read_results, run_bench
from zsip.eval.ray_executor import ray_address

pytest.importorskip("ray")
linux = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="finds a node's processes in /proc")

RAY = [str(Path(sys.executable).with_name("ray"))]  # the `ray` command of this environment
#: the worker node's `ray start`, keeping the head's 127.0.0.1 address as given (see the module's docstring)
RAY_KEEP_LOOPBACK = [sys.executable, "-c", ("import sys, ray._private.services as s; "
                                           "s.resolve_ip_for_localhost = lambda host: host; sys.argv[0] = 'ray'; "
                                           "from ray.scripts.scripts import main; main()")]
LOOPBACK = {"RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0"}
#: the head notices a lost node in about 3 s (Ray's defaults: about 30 s)
FAST_HEALTH_CHECK = {"RAY_health_check_period_ms": "1000", "RAY_health_check_timeout_ms": "1000",
                     "RAY_health_check_failure_threshold": "3"}
EPISODES = 6
SWEEP = ["--tasks", "task1", "--methods", "zsip", "--vlm", "oracle", "--trials", str(EPISODES), "--executor", "ray"]

NODES_SCRIPT = """
import json, sys, time, ray
ray.init(address=sys.argv[1], log_to_driver=False)
deadline = time.monotonic() + 60
while True:
    nodes = [n for n in ray.nodes() if n["Alive"]]
    if len(nodes) >= int(sys.argv[2]) or time.monotonic() > deadline:
        break
    time.sleep(0.2)
print(json.dumps({n["NodeID"]: n["ObjectStoreSocketName"] for n in nodes}))
"""


_PRCTL = ctypes.CDLL(None).prctl if sys.platform.startswith("linux") else None


def die_with_this_process() -> None:
    """In a child before it runs: SIGTERM when the test's process dies, however it dies (prctl PR_SET_PDEATHSIG,
    as Ray does for its own processes; the function is looked up before the fork)."""
    _PRCTL(1, signal.SIGTERM)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def session_members(sid: int) -> list[int]:
    """Processes in session ``sid`` (Ray's workers leave their node's process group, not its session)."""
    pids = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[3]) == sid:
            pids.append(int(stat.parent.name))
    return pids


def stop(proc: subprocess.Popen, sig: int = signal.SIGTERM) -> None:
    """Stop a process started in its own session: its process group, then anything left in its session."""
    if proc.poll() is None:
        try:
            os.killpg(proc.pid, sig)
            proc.wait(5)
        except ProcessLookupError:
            pass
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(10)
    deadline = time.monotonic() + 10
    while (left := session_members(proc.pid)) and time.monotonic() < deadline:
        for pid in left:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        time.sleep(0.2)


class LocalCluster:
    """Ray nodes on 127.0.0.1, each a ``ray start --block`` process; :meth:`close` stops all it started."""

    def __init__(self, logs: Path):
        self.logs = logs
        self.port = free_port()
        self.address = f"127.0.0.1:{self.port}"
        self.env = os.environ | LOOPBACK | {"RAY_USAGE_STATS_ENABLED": "0"}
        self.nodes: dict[str, tuple[subprocess.Popen, str]] = {}  # name -> (process, temp dir)
        self.drivers: list[subprocess.Popen] = []
        self.files: list = []  # the logs the processes write into

    def start_node(self, name: str) -> None:
        tmp = tempfile.mkdtemp(prefix=f"zsip-ray-{name}-", dir="/tmp")  # short: Ray's socket paths live in it
        (Path(tmp) / "scratch").mkdir()  # the episodes' temporary folders (a lost node's stay): removed with tmp
        common = ["start", "--block", "--node-ip-address", "127.0.0.1", "--num-cpus", "1", "--temp-dir", tmp,
                  "--object-store-memory", str(100 * 2**20), "--disable-usage-stats",
                  "--dashboard-agent-listen-port", str(free_port()), "--metrics-export-port", str(free_port())]
        if name == "head":
            cmd = RAY + common + ["--head", "--port", str(self.port), "--include-dashboard", "false"]
            env = self.env | FAST_HEALTH_CHECK
        else:
            cmd = RAY_KEEP_LOOPBACK + common + ["--address", self.address]
            env = {k: v for k, v in self.env.items() if k not in LOOPBACK}
        env["TMPDIR"] = f"{tmp}/scratch"
        log = open(self.logs / f"ray-{name}.log", "w")  # noqa: SIM115 - the node writes it while it runs
        self.files.append(log)
        proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=env, start_new_session=True,
                                preexec_fn=die_with_this_process)  # noqa: PLW1509
        self.nodes[name] = (proc, tmp)
        deadline = time.monotonic() + 90
        while "Ray runtime started" not in self.log(name):
            assert proc.poll() is None and time.monotonic() < deadline, f"ray node {name}:\n{self.log(name)[-3000:]}"
            time.sleep(0.2)

    def log(self, name: str) -> str:
        return (self.logs / f"ray-{name}.log").read_text(errors="replace")

    def node_ids(self) -> dict[str, str]:
        """name -> Ray node id of every started node, once the head sees them all alive."""
        out = subprocess.run([sys.executable, "-c", NODES_SCRIPT, self.address, str(len(self.nodes))], env=self.env,
                             capture_output=True, text=True, timeout=120, check=False)
        assert out.returncode == 0, out.stderr[-3000:]
        sockets = json.loads(out.stdout.strip().splitlines()[-1])
        ids = {name: node for node, path in sockets.items() for name, (_, tmp) in self.nodes.items()
               if path.startswith(tmp)}
        assert set(ids) == set(self.nodes), (sockets, self.nodes)
        return ids

    def sweep(self, out: Path, *extra: str, env: dict | None = None) -> subprocess.Popen:
        """``zsip bench`` against the cluster, in the background; its output in ``out``.log."""
        log = open(f"{out}.log", "w")  # noqa: SIM115
        self.files.append(log)
        proc = subprocess.Popen([sys.executable, "-m", "zsip.cli", "bench", "--out", str(out), *SWEEP, *extra],
                                stdout=log, stderr=subprocess.STDOUT, env=env or self.env, start_new_session=True,
                                preexec_fn=die_with_this_process)  # noqa: PLW1509
        self.drivers.append(proc)
        return proc

    def lose(self, name: str) -> None:
        """The node dies at once: SIGKILL to its process group and its session (what a power cut leaves)."""
        stop(self.nodes[name][0], signal.SIGKILL)

    def close(self) -> None:
        for proc in self.drivers:
            stop(proc, signal.SIGKILL)
        for name in sorted(self.nodes, key=lambda n: n == "head"):  # workers first, the head last
            proc, tmp = self.nodes[name]
            stop(proc)
            shutil.rmtree(tmp, ignore_errors=True)
        for f in self.files:
            f.close()


@pytest.fixture
def cluster(tmp_path):
    c = LocalCluster(tmp_path)
    try:
        c.start_node("head")
        c.start_node("worker")
        yield c
    finally:
        c.close()


def finished(proc: subprocess.Popen, out: Path, timeout: float = 150) -> None:
    try:
        proc.wait(timeout)
    except subprocess.TimeoutExpired:
        pytest.fail(f"the sweep did not finish in {timeout} s:\n{Path(f'{out}.log').read_text()[-3000:]}")
    assert proc.returncode == 0, Path(f"{out}.log").read_text()[-3000:]


def assert_each_episode_once(out: Path) -> list[dict]:
    rows = read_results(out / "results.jsonl")
    counts = collections.Counter((r["task"], r["method"], r["vlm"], r["seed"]) for r in rows)
    assert counts == {("task1", "zsip", "oracle", s): 1 for s in range(EPISODES)}
    assert not [r for r in rows if r.get("error")], [r["error"] for r in rows if r.get("error")]
    for r in rows:  # every episode's folder is on the driver, shipped back from the node that ran it
        assert r["executor"] == "ray" and r["host"] == socket.gethostname()
        assert (out / r["episode"] / "episode.json").is_file() and (out / r["episode"] / "report.html").is_file()
    return rows


@pytest.mark.slow
@linux
def test_a_sweep_runs_on_both_nodes_and_survives_losing_one(cluster, tmp_path):
    ids = cluster.node_ids()

    # 1. six episodes on two one-CPU nodes: both nodes run some
    first = tmp_path / "two-nodes"
    finished(cluster.sweep(first, "--ray-address", cluster.address), first)
    rows = assert_each_episode_once(first)
    assert {r["node"] for r in rows} == {ids["head"], ids["worker"]}
    assert {r["attempt"] for r in rows} == {0}

    # 2. the worker node dies while it runs an episode (RAY_ADDRESS names the cluster this time)
    second = tmp_path / "node-lost"
    proc = cluster.sweep(second, env=cluster.env | {"RAY_ADDRESS": cluster.address})
    deadline = time.monotonic() + 120
    while not any(r.get("node") == ids["worker"] for r in read_results(second / "results.jsonl")):
        assert proc.poll() is None and time.monotonic() < deadline, Path(f"{second}.log").read_text()[-3000:]
        time.sleep(0.1)
    time.sleep(0.5)  # its next episode is under way
    cluster.lose("worker")
    finished(proc, second)
    rows = assert_each_episode_once(second)
    retried = [r for r in rows if r["attempt"] >= 1]
    assert retried, "no episode was running on the lost node"
    assert {r["node"] for r in retried} == {ids["head"]}

    # 3. the same sweep again over that folder: everything is recorded, nothing runs, nothing is added
    before = (second / "results.jsonl").read_text()
    cfg = BenchConfig(["task1"], ["zsip"], ["oracle"], trials=EPISODES, executor="ray", ray_address=cluster.address)
    ran = []
    assert len(run_bench(cfg, second, progress=lambda row, done, total: ran.append(row))) == EPISODES
    assert not ran and (second / "results.jsonl").read_text() == before


def test_the_address_comes_from_the_option_then_ray_address(monkeypatch):
    monkeypatch.setenv("RAY_ADDRESS", "10.0.0.5:6379")
    assert ray_address("127.0.0.1:7000") == "127.0.0.1:7000"
    assert ray_address(None) == "10.0.0.5:6379"
    monkeypatch.delenv("RAY_ADDRESS")
    assert ray_address(None) is None  # a Ray of its own on this machine


def test_an_address_nothing_answers_on_stops_the_sweep_at_once(tmp_path):
    cfg = BenchConfig(["task1"], ["expert"], trials=1, executor="ray", ray_address=f"127.0.0.1:{free_port()}")
    t0 = time.monotonic()
    with pytest.raises(ZsipError, match="cannot reach the Ray cluster at 127.0.0.1"):
        run_bench(cfg, tmp_path)
    assert time.monotonic() - t0 < 30
    with pytest.raises(ZsipError, match="needs --executor ray"):
        run_bench(BenchConfig(["task1"], ["expert"], trials=1, ray_address="127.0.0.1:6379"), tmp_path)


def test_a_process_pool_row_names_its_executor_and_host(tmp_path):
    (row,) = run_bench(BenchConfig(["task1"], ["expert"], trials=1, workers=1, save_episodes=False), tmp_path)
    assert (row["executor"], row["node"], row["host"]) == ("process", socket.gethostname(), socket.gethostname())

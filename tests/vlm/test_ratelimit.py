"""The rate limiter: one sliding window per provider and key, shared by threads and processes, 429s honoured by all.

The end-to-end tests run the OpenAI-compatible client against a real HTTP
server on 127.0.0.1 that enforces its own rate (429 with ``Retry-After``
above it) and records when every request arrived. Windows are scaled down
(a few seconds instead of a minute) so the tests take seconds.
"""

from __future__ import annotations

import json
import threading
import time
from collections import deque
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from multiprocessing import get_context

import pytest

from zsip.vlm import RateLimit, RetryPolicy, VLMError, callstats, make_vlm, ratelimit
from zsip.vlm.ratelimit import PUBLISHED_LIMITS, FileStore, Limiter, MemoryStore, _decide, limit_for


class RateServer:
    """An OpenAI-compatible chat server serving ``limit`` requests per ``window_s``; above that it answers 429
    with ``Retry-After``. ``arrivals`` holds (time, status) of every request, 429s included."""

    def __init__(self, limit: int, window_s: float, retry_after: float = 1.0):
        self.limit, self.window_s, self.retry_after = limit, window_s, retry_after
        self.arrivals: list[tuple[float, int]] = []
        self._recent: deque[float] = deque()
        self._lock = threading.Lock()
        server = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *args):
                pass

            def do_POST(self):
                n = int(self.headers.get("Content-Length") or 0)
                self.rfile.read(n)
                now = time.time()
                with server._lock:
                    while server._recent and server._recent[0] <= now - server.window_s:
                        server._recent.popleft()
                    over = len(server._recent) >= server.limit
                    if not over:
                        server._recent.append(now)
                    server.arrivals.append((now, 429 if over else 200))
                if over:
                    body = {"error": {"message": "rate limit exceeded", "type": "rate_limit", "code": None}}
                    status, headers = 429, {"Retry-After": f"{server.retry_after:g}"}
                else:
                    body = {"id": "c", "object": "chat.completion", "created": 0, "model": "m",
                            "choices": [{"index": 0, "message": {"role": "assistant", "content": "- Output: go"},
                                         "finish_reason": "stop"}],
                            "usage": {"prompt_tokens": 40, "completion_tokens": 5, "total_tokens": 45}}
                    status, headers = 200, {}
                data = json.dumps(body).encode()
                try:
                    self.send_response(status)
                    self.send_header("Content-Type", "application/json")
                    self.send_header("Content-Length", str(len(data)))
                    for k, v in headers.items():
                        self.send_header(k, v)
                    self.end_headers()
                    self.wfile.write(data)
                except (BrokenPipeError, ConnectionResetError):
                    pass

        class Server(ThreadingHTTPServer):
            daemon_threads = True

        self.httpd = Server(("127.0.0.1", 0), Handler)
        self.thread = threading.Thread(target=self.httpd.serve_forever, kwargs={"poll_interval": 0.05}, daemon=True)
        self.thread.start()

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.httpd.server_address[1]}/v1"

    def max_in_window(self, window_s: float | None = None) -> int:
        """The most requests that arrived within any span of ``window_s`` (the server's window)."""
        w = window_s or self.window_s
        times = sorted(t for t, _ in self.arrivals)
        best, j = 0, 0
        for i, t in enumerate(times):
            while times[j] <= t - w:
                j += 1
            best = max(best, i - j + 1)
        return best

    def stop(self):
        self.httpd.shutdown()
        self.httpd.server_close()


@pytest.fixture
def rate_server():
    servers = []

    def start(*a, **kw):
        s = RateServer(*a, **kw)
        servers.append(s)
        return s

    yield start
    for s in servers:
        s.stop()


def quick_retry() -> RetryPolicy:
    return RetryPolicy(max_attempts=6, initial_s=0.05, max_wait_s=0.5, jitter_s=0.05)


# ------------------------------------------------------------------ the window itself
def test_no_window_ever_holds_more_than_the_budget():
    state, limit = {}, RateLimit(requests=5, window_s=10.0, margin_s=0.0)
    now, granted = 0.0, []
    while len(granted) < 23:
        wait = _decide(state, limit, 0.0, now, f"r{len(granted)}")
        if wait == 0:
            granted.append(now)
        else:
            now += wait
    for t in granted:
        assert sum(1 for u in granted if t <= u < t + 10.0) <= 5
    assert granted[5] == pytest.approx(10.0) and granted[:5] == [0.0] * 5  # the sixth waits for the first to age out


def test_tokens_per_window_and_a_request_above_the_whole_budget():
    state, limit = {}, RateLimit(tokens=1000, window_s=60.0, margin_s=0.0)
    assert _decide(state, limit, 600, 0.0, "a") == 0
    assert _decide(state, limit, 300, 1.0, "b") == 0
    assert _decide(state, limit, 300, 2.0, "c") == pytest.approx(58.0)  # 1200 > 1000: until "a" ages out
    ratelimit._settle(state, "a", 100)  # "a" used far fewer tokens than it reserved
    assert _decide(state, limit, 300, 2.0, "c") == 0
    assert _decide(state, limit, 5000, 3.0, "big") == pytest.approx(59.0)  # alone above the budget: waits for
    assert _decide({}, limit, 5000, 3.0, "big") == 0  # ... an empty window, then goes


def test_published_defaults_apply_only_on_the_providers_own_endpoint():
    ratelimit.configure(MemoryStore())
    try:
        assert limit_for("openai", None) == PUBLISHED_LIMITS["openai"]
        assert limit_for("openai", "http://localhost:8000/v1") is None  # another server: no default
        assert limit_for("openai-compatible", "http://localhost:8000/v1") is None
        assert limit_for("openai", None, "60/10000") == RateLimit.per_minute(60, 10000)  # the client's own wins
        assert limit_for("gemini", None, {"requests": 0.5, "window_s": 1}) == RateLimit(0.5, None, 1)
        ratelimit.configure(MemoryStore(), {"*": "120"})
        assert limit_for("anthropic", None) == RateLimit.per_minute(120) == limit_for("vllm", "http://x/v1")
        ratelimit.configure(MemoryStore(), {"*": RateLimit()})  # explicitly unlimited
        assert limit_for("openai", None) is None
    finally:
        ratelimit.configure()
    with pytest.raises(VLMError, match="RPM/TPM"):
        RateLimit.coerce("fast")
    with pytest.raises(VLMError, match="positive"):
        RateLimit(requests=-1)


def test_a_store_file_that_is_corrupt_is_started_afresh(tmp_path, caplog):
    store = FileStore(tmp_path)
    lim = Limiter("openai-abc", RateLimit(requests=2, window_s=30), store)
    lim.acquire()
    (tmp_path / "openai-abc.json").write_text("{not json")
    with caplog.at_level("WARNING"):
        lim.acquire()
        lim.acquire()  # the corrupt state was dropped: two fit again
    assert "starting it afresh" in caplog.text
    assert store.acquire("openai-abc", lim.limit, 0, "x") > 25  # and now the window is full


def test_the_key_is_never_stored(tmp_path):
    ident = ratelimit.identity("openai", None, "sk-test-SECRET123")
    assert "SECRET" not in ident and ident.startswith("openai-")
    assert ident != ratelimit.identity("openai", None, "sk-other") != ratelimit.identity("openai", "http://h/v1", "sk-test-SECRET123")
    FileStore(tmp_path).acquire(ident, RateLimit(requests=3), 10, "r")
    assert "SECRET" not in "".join(p.read_text() + p.name for p in tmp_path.iterdir())


# ------------------------------------------------------------------ against a server, threads and processes
def _client_process(url: str, store_dir: str, limit: RateLimit, threads: int, calls: int, results) -> None:
    """One worker process: ``threads`` "episodes", each making ``calls`` requests one after another."""
    from zsip.vlm import make_vlm as mk
    from zsip.vlm import ratelimit as rl

    rl.configure(FileStore(store_dir))
    vlm = mk(f"openai-compatible:m@{url}", rate_limit=limit, retry=quick_retry())
    outcomes = []

    def episode():
        for _ in range(calls):
            try:
                outcomes.append(vlm.complete("Go?").text)
            except Exception as exc:  # noqa: BLE001 - a failed call is what the test looks for
                outcomes.append(f"error: {exc}")

    ts = [threading.Thread(target=episode) for _ in range(threads)]
    for t in ts:
        t.start()
    for t in ts:
        t.join()
    results.put(outcomes)


def test_workers_in_several_processes_keep_to_one_budget_against_a_429_server(rate_server, tmp_path):
    """3 processes x 6 in-flight "episodes" x 2 calls, a budget of 8 per 2 s: the server never sees more than
    the budget in any of its windows (up to 2 over for clock jitter), and every call succeeds."""
    window, budget = 2.0, 8
    srv = rate_server(budget, window)
    ctx = get_context("spawn")
    results = ctx.Queue()
    limit = RateLimit(requests=budget, window_s=window)
    procs = [ctx.Process(target=_client_process, args=(srv.url, str(tmp_path), limit, 6, 2, results))
             for _ in range(3)]
    t0 = time.time()
    for p in procs:
        p.start()
    outcomes = [o for _ in procs for o in results.get(timeout=120)]
    for p in procs:
        p.join(timeout=30)
    assert len(outcomes) == 36 and all(o == "- Output: go" for o in outcomes), outcomes
    assert len(srv.arrivals) >= 36
    assert srv.max_in_window() <= budget + 2
    assert time.time() - t0 >= (36 / budget - 1) * window  # it was held back: 36 requests need 4 more windows


def test_a_429_holds_back_every_user_of_the_key_until_retry_after(rate_server, tmp_path):
    """The server serves 1 request per 4 s (Retry-After 4); the client's own budget is far higher, so only
    the shared pause keeps the next request of another thread away from the server."""
    srv = rate_server(1, 4.0, retry_after=4.0)
    ratelimit.configure(FileStore(tmp_path))
    try:
        vlm = make_vlm(f"openai-compatible:m@{srv.url}", rate_limit=RateLimit(requests=1000, window_s=60),
                       retry=quick_retry())
        assert vlm.complete("first").text == "- Output: go"
        got, stats = {}, {}

        def call(name):
            with callstats.collect() as s:
                got[name] = vlm.complete(name).text
            stats[name] = s

        seen = callstats.process_totals().rate_limited
        a = threading.Thread(target=call, args=("a",))
        a.start()  # 429: the key pauses 4 s
        deadline = time.time() + 10
        while time.time() < deadline and callstats.process_totals().rate_limited == seen:
            time.sleep(0.01)  # until a's client has had its 429 and paused the key
        t429 = next(t for t, st in srv.arrivals if st == 429)
        b = threading.Thread(target=call, args=("b",))
        b.start()  # another episode, same key: waits for the pause instead of meeting a 429 of its own
        a.join(30)
        b.join(30)
    finally:
        ratelimit.configure()
    assert got == {"a": "- Output: go", "b": "- Output: go"}
    after = [t for t, _ in srv.arrivals if t > t429]
    assert after and min(after) >= t429 + 4.0 - 0.15  # nobody came back before Retry-After
    assert stats["a"].rate_limited >= 1 and stats["b"].rate_waits >= 1
    assert sum(1 for _, st in srv.arrivals if st == 429) <= 3  # one burst backs off once, not once per user


def test_without_a_limit_a_local_server_sees_no_limiter(rate_server):
    srv = rate_server(100, 1.0)
    vlm = make_vlm(f"openai-compatible:m@{srv.url}")
    assert vlm.rate_limiter() is None
    with callstats.collect() as s:
        vlm.complete("hi")
    assert s.model_calls == 1 and s.rate_waits == 0

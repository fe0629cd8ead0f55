"""One rate limiter per provider and key, shared by every episode, thread and process that uses it.

A provider limits requests and tokens per minute for each key. Episodes in
flight on many threads of several worker processes must keep to that budget
together, and a ``429`` one of them receives must hold all of them back,
so that a burst backs off once instead of once per episode.

* :class:`RateLimit` — the budget: ``requests`` and ``tokens`` per
  ``window_s`` seconds (60: requests/min and tokens/min). A request is let
  through when the requests started in the last window number fewer than
  ``requests`` and their tokens plus its own are within ``tokens``: a sliding
  window, so no 60 s span ever holds more than the budget (a token bucket
  would allow twice it across a window's edge).
* :data:`PUBLISHED_LIMITS` — the providers' published defaults for a new key
  on their own endpoints (the lowest paid tier for OpenAI and Anthropic,
  Gemini's free tier), as published when this table was written. A client
  pointed at another server (``base_url``: vLLM, a proxy, a test server)
  has no default: set one. Override them with the ``rate_limit`` setting of
  a client (``make_vlm("openai:gpt-4o", rate_limit=RateLimit(5000, 800_000))``),
  for a whole process with :func:`configure`, or ``zsip bench --rpm --tpm``.
* The limiter's state lives in a *store*: :class:`FileStore` (the default:
  one small JSON file per provider and key under
  ``$ZSIP_RATELIMIT_DIR``, else ``$XDG_CACHE_HOME/zsip/ratelimit``, guarded
  by ``fcntl`` locks, so every process of this machine shares it: a sweep's
  workers, two sweeps, a ``zsip run`` beside them), :class:`MemoryStore` (one
  process) or :class:`RayStore` (a named Ray actor, for a sweep across a Ray
  cluster's nodes).

What a request does (:meth:`BaseVLM._complete <zsip.vlm.base.BaseVLM._complete>`
calls :meth:`Limiter.acquire` before every attempt, retries included, since the
server counts those too): it reserves one request and its estimated tokens
(the input's estimate plus the output-token limit, as OpenAI counts them),
waiting while the window is full; when the reply comes, the reservation is
corrected to the tokens the provider reported. A ``429`` pauses every user of
the key until its ``Retry-After`` (1 s when the server gives none). The key
itself is never stored: a store knows a key by a hash of the provider, the
base URL and the key.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import logging
import os
import threading
import time
import uuid
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

from zsip.vlm import callstats
from zsip.vlm.errors import VLMError

log = logging.getLogger(__name__)
#: how long all users of a key pause after a 429 that named no Retry-After
DEFAULT_PAUSE_S = 1.0
STATE_VERSION = 1


@dataclass(frozen=True)
class RateLimit:
    """A budget per ``window_s`` seconds: ``requests`` and ``tokens`` (``None``: no limit on that)."""

    requests: float | None = None
    tokens: float | None = None
    window_s: float = 60.0
    #: seconds a request is still counted after its window has passed: the server sees it a little
    #: after it was let through, so its own window must not find one request too many
    margin_s: float = 0.25

    def __post_init__(self):
        for name in ("requests", "tokens"):
            v = getattr(self, name)
            if v is not None and not v > 0:
                raise VLMError(f"a rate limit's {name} must be positive (or None for no limit), got {v!r}")
        if not self.window_s > 0:
            raise VLMError(f"a rate limit's window must be positive seconds, got {self.window_s!r}")

    @property
    def unlimited(self) -> bool:
        return self.requests is None and self.tokens is None

    @classmethod
    def per_minute(cls, requests: float | None = None, tokens: float | None = None) -> RateLimit:
        """Requests/min and tokens/min; 0 or ``None`` means no limit."""
        return cls(requests or None, tokens or None, 60.0)

    @classmethod
    def coerce(cls, value: Any) -> RateLimit | None:
        """A :class:`RateLimit` from itself, ``None``, a mapping of its fields, or ``"RPM"`` / ``"RPM/TPM"``."""
        if value is None or isinstance(value, RateLimit):
            return value
        if isinstance(value, Mapping):
            return cls(**dict(value))
        if isinstance(value, str):
            rpm, _, tpm = value.partition("/")
            try:
                return cls.per_minute(float(rpm) if rpm.strip() else None, float(tpm) if tpm.strip() else None)
            except ValueError as exc:
                raise VLMError(f"a rate limit is 'RPM' or 'RPM/TPM' (per minute), got {value!r}") from exc
        raise VLMError(f"a rate limit is a RateLimit, a mapping or 'RPM/TPM', got {type(value).__name__}")

    def to_dict(self) -> dict[str, Any]:
        return {"requests": self.requests, "tokens": self.tokens, "window_s": self.window_s, "margin_s": self.margin_s}


#: published defaults per provider, for a key on the provider's own endpoint (requests/min, tokens/min):
#: OpenAI tier 1 (gpt-4o), Anthropic tier 1 (Claude 3.5 Sonnet, input tokens), Gemini free tier (2.0 Flash)
PUBLISHED_LIMITS: dict[str, RateLimit] = {
    "openai": RateLimit.per_minute(500, 30_000),
    "anthropic": RateLimit.per_minute(50, 40_000),
    "gemini": RateLimit.per_minute(15, 1_000_000),
}


# ------------------------------------------------------------------ the window (pure state)
def _decide(state: dict[str, Any], limit: RateLimit, tokens: float, now: float, rid: str) -> float:
    """Reserve a request in ``state`` (``{"events": [[t, tokens, id]], "pause_until": t}``) and return 0, or
    return the seconds to wait before asking again (``state`` untouched but pruned)."""
    span = limit.window_s + limit.margin_s
    events = [e for e in state.get("events", []) if e[0] > now - span]
    state["events"] = events
    pause = float(state.get("pause_until", 0.0))
    if now < pause:
        return pause - now
    wait = 0.0
    if limit.requests is not None and len(events) >= limit.requests:
        oldest_to_go = events[len(events) - int(limit.requests)]
        wait = max(wait, oldest_to_go[0] + span - now)
    if limit.tokens is not None and events:
        total = sum(e[1] for e in events)
        if total + tokens > limit.tokens:
            k = 0
            while k < len(events) and total + tokens > limit.tokens:  # a request above the whole budget waits
                total -= events[k][1]  # for an empty window, then goes alone
                k += 1
            wait = max(wait, events[k - 1][0] + span - now)
    if wait > 0:
        return max(wait, 0.005)
    events.append([now, float(tokens), rid])
    return 0.0


def _settle(state: dict[str, Any], rid: str, tokens: float) -> None:
    for e in state.get("events", []):
        if e[2] == rid:
            e[1] = float(tokens)
            return


def _pause(state: dict[str, Any], until: float) -> None:
    state["pause_until"] = max(float(state.get("pause_until", 0.0)), until)


# ------------------------------------------------------------------ stores
class Store(Protocol):
    """Where the windows live; ``ident`` names a provider and key (a hash, never the key)."""

    def acquire(self, ident: str, limit: RateLimit, tokens: float, rid: str) -> float: ...

    def settle(self, ident: str, rid: str, tokens: float) -> None: ...

    def pause(self, ident: str, seconds: float) -> None: ...


class MemoryStore:
    """Windows in this process's memory: every thread shares them, other processes do not."""

    def __init__(self):
        self._states: dict[str, dict[str, Any]] = {}
        self._lock = threading.Lock()

    def __getstate__(self) -> dict[str, Any]:  # a copy in another process starts empty
        return {}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__init__()

    def _apply(self, ident: str, fn: Callable[[dict[str, Any]], Any]) -> Any:
        with self._lock:
            return fn(self._states.setdefault(ident, {}))

    def acquire(self, ident: str, limit: RateLimit, tokens: float, rid: str) -> float:
        return self._apply(ident, lambda s: _decide(s, limit, tokens, time.time(), rid))

    def settle(self, ident: str, rid: str, tokens: float) -> None:
        self._apply(ident, lambda s: _settle(s, rid, tokens))

    def pause(self, ident: str, seconds: float) -> None:
        self._apply(ident, lambda s: _pause(s, time.time() + seconds))


def default_dir() -> Path:
    """``$ZSIP_RATELIMIT_DIR``, else ``$XDG_CACHE_HOME/zsip/ratelimit`` (``~/.cache/zsip/ratelimit``)."""
    env = os.environ.get("ZSIP_RATELIMIT_DIR", "").strip()
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME", "").strip() or str(Path.home() / ".cache")
    return Path(base) / "zsip" / "ratelimit"


class FileStore:
    """Windows in JSON files under ``folder``, one per provider and key, each read and written under an
    exclusive ``fcntl`` lock: every process on this machine (or on a file system with working locks) shares them."""

    def __init__(self, folder: str | Path | None = None):
        self.folder = Path(folder) if folder is not None else default_dir()
        self._local = threading.Lock()  # flock is per open file; threads of a process also take this

    def __repr__(self) -> str:
        return f"FileStore({str(self.folder)!r})"

    def __getstate__(self) -> dict[str, Any]:
        return {"folder": str(self.folder)}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__init__(state["folder"])

    def _apply(self, ident: str, fn: Callable[[dict[str, Any]], Any]) -> Any:
        import fcntl

        self.folder.mkdir(parents=True, exist_ok=True)
        path = self.folder / f"{ident}.json"
        with self._local, open(path, "a+", encoding="utf-8") as f:
            fcntl.flock(f.fileno(), fcntl.LOCK_EX)
            try:
                f.seek(0)
                raw = f.read()
                try:
                    state = json.loads(raw) if raw.strip() else {}
                    if not isinstance(state, dict) or state.get("v") != STATE_VERSION:
                        raise ValueError("not a rate-limit state of this version")
                except ValueError:
                    if raw.strip():
                        log.warning("rate limiter: %s is unreadable or from another version; starting it afresh", path)
                    state = {"v": STATE_VERSION}
                out = fn(state)
                f.seek(0)
                f.truncate()
                f.write(json.dumps(state, separators=(",", ":")))
                f.flush()
            finally:
                fcntl.flock(f.fileno(), fcntl.LOCK_UN)
        return out

    def acquire(self, ident: str, limit: RateLimit, tokens: float, rid: str) -> float:
        return self._apply(ident, lambda s: _decide(s, limit, tokens, time.time(), rid))

    def settle(self, ident: str, rid: str, tokens: float) -> None:
        self._apply(ident, lambda s: _settle(s, rid, tokens))

    def pause(self, ident: str, seconds: float) -> None:
        self._apply(ident, lambda s: _pause(s, time.time() + seconds))


class _WindowsActor:
    """The Ray actor behind :class:`RayStore` (a MemoryStore in one process of the cluster)."""

    def __init__(self):
        self.store = MemoryStore()

    def acquire(self, ident, limit, tokens, rid):
        return self.store.acquire(ident, limit, tokens, rid)

    def settle(self, ident, rid, tokens):
        self.store.settle(ident, rid, tokens)

    def pause(self, ident, seconds):
        self.store.pause(ident, seconds)


class RayStore:
    """Windows in one named, detached Ray actor, shared by every node of the cluster ``ray.init`` joined."""

    def __init__(self, name: str = "zsip-ratelimit", namespace: str = "zsip"):
        self.name, self.namespace = name, namespace
        self._actor = None

    def __getstate__(self) -> dict[str, Any]:
        return {"name": self.name, "namespace": self.namespace}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__init__(state["name"], state["namespace"])

    def _handle(self):
        if self._actor is None:
            from zsip.extras import require

            ray = require("ray")
            self._actor = ray.remote(num_cpus=0)(_WindowsActor).options(
                name=self.name, namespace=self.namespace, get_if_exists=True, lifetime="detached").remote()
        return self._actor

    def acquire(self, ident: str, limit: RateLimit, tokens: float, rid: str) -> float:
        import ray

        return ray.get(self._handle().acquire.remote(ident, limit, tokens, rid))

    def settle(self, ident: str, rid: str, tokens: float) -> None:
        self._handle().settle.remote(ident, rid, tokens)

    def pause(self, ident: str, seconds: float) -> None:
        import ray

        ray.get(self._handle().pause.remote(ident, seconds))


# ------------------------------------------------------------------ the process's configuration
_config_lock = threading.Lock()
_store: Store | None = None
_overrides: dict[str, RateLimit] = {}


def configure(store: Store | None = None, limits: Mapping[str, Any] | None = None) -> None:
    """This process's store (``None``: a :class:`FileStore` in :func:`default_dir`) and limits per provider
    (``{"openai": RateLimit(...), "*": ...}``; ``"*"`` applies to every provider without a row of its own,
    published default or not). A client's own ``rate_limit`` setting still comes first."""
    global _store, _overrides
    with _config_lock:
        _store = store
        _overrides = {k.lower(): RateLimit.coerce(v) for k, v in (limits or {}).items()}


def current_store() -> Store:
    global _store
    with _config_lock:
        if _store is None:
            _store = FileStore()
        return _store


def limit_for(provider: str, base_url: str | None, own: Any = None) -> RateLimit | None:
    """The budget a client keeps to: its own setting, else this process's for its provider (or ``"*"``),
    else the provider's published default when it talks to the provider's own endpoint; ``None``: no limit."""
    own = RateLimit.coerce(own)
    if own is not None:
        return None if own.unlimited else own
    with _config_lock:
        over = _overrides.get(provider.lower(), _overrides.get("*"))
    if over is not None:
        return None if over.unlimited else over
    return None if base_url else PUBLISHED_LIMITS.get(provider.lower())


def identity(provider: str, base_url: str | None, key: str | None) -> str:
    """The name a store knows a provider and key by (a hash: the key is never stored)."""
    raw = json.dumps([provider.lower(), (base_url or "").rstrip("/"), key or ""])
    return f"{provider.lower()}-{hashlib.sha256(raw.encode()).hexdigest()[:20]}"


_ids = itertools.count()
_PROC = uuid.uuid4().hex[:8]


class Limiter:
    """The limit of one provider and key, kept in a store shared with every other user of that key."""

    def __init__(self, ident: str, limit: RateLimit, store: Store | None = None,
                 sleep: Callable[[float], None] = time.sleep):
        self.ident, self.limit = ident, limit
        self._store = store
        self.sleep = sleep

    @property
    def store(self) -> Store:
        return self._store if self._store is not None else current_store()

    def acquire(self, tokens: float = 0.0) -> str:
        """Wait until the window has room for a request of ``tokens``; returns its reservation's id."""
        rid = f"{_PROC}-{os.getpid()}-{next(_ids)}"
        waited, t0 = 0, time.monotonic()
        while True:
            wait = self.store.acquire(self.ident, self.limit, float(tokens), rid)
            if wait <= 0:
                break
            if waited == 0:
                log.debug("rate limit %s: waiting %.2f s", self.ident, wait)
            waited += 1
            self.sleep(min(wait, 5.0))  # ask again at least every 5 s: a pause may have been lifted or moved
        if waited:
            callstats.note(rate_waits=1, rate_wait_s=time.monotonic() - t0)
        return rid

    def settle(self, rid: str, tokens: float) -> None:
        """The reservation ``rid`` used ``tokens`` (the provider's count)."""
        if self.limit.tokens is not None:
            self.store.settle(self.ident, rid, float(tokens))

    def rate_limited(self, retry_after: float | None) -> None:
        """A 429: every user of this key waits ``retry_after`` seconds (:data:`DEFAULT_PAUSE_S` if none)."""
        seconds = DEFAULT_PAUSE_S if retry_after is None else max(0.0, float(retry_after))
        log.info("rate limit %s: the server said 429; every request with this key waits %.2f s", self.ident, seconds)
        self.store.pause(self.ident, seconds)
        callstats.note(rate_limited=1)

"""Counters of what the model calls of an episode cost in time: calls, cache hits, rate-limit waits.

The model clients, the response cache (:mod:`zsip.vlm.cache`) and the rate
limiter (:mod:`zsip.vlm.ratelimit`) call :func:`note`; whoever runs an
episode wraps it in :func:`collect` and reads the :class:`CallStats` it
yields (the sweep puts them in each results row). The counters follow the
running thread's context, so episodes in flight on several threads of one
process each count their own; :func:`process_totals` sums every episode of
the process (what sizes how many episodes a worker keeps in flight).
"""

from __future__ import annotations

import threading
from collections.abc import Iterator
from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import asdict, dataclass, fields


@dataclass
class CallStats:
    """What one episode's model calls did."""

    model_calls: int = 0  # requests a model answered (a cache hit is not one; each counts once, retries apart)
    attempts: int = 0  # requests sent, retries included
    model_wall_s: float = 0.0  # seconds spent in model calls, retries and rate-limit waits included
    model_wait_s: float = 0.0  # ... of which the calling thread did not compute (latency, waits): what overlaps
    cache_hits: int = 0
    cache_writes: int = 0
    rate_waits: int = 0  # times a request waited for the rate limiter
    rate_wait_s: float = 0.0
    rate_limited: int = 0  # 429 replies received

    def add(self, **counts: float) -> None:
        for k, v in counts.items():
            setattr(self, k, getattr(self, k) + v)

    def to_dict(self) -> dict[str, float]:
        d = asdict(self)
        d["model_wall_s"] = round(d["model_wall_s"], 3)
        d["model_wait_s"] = round(d["model_wait_s"], 3)
        d["rate_wait_s"] = round(d["rate_wait_s"], 3)
        return d


_current: ContextVar[CallStats | None] = ContextVar("zsip_call_stats", default=None)
_process = CallStats()
_process_lock = threading.Lock()
_NAMES = {f.name for f in fields(CallStats)}


def note(**counts: float) -> None:
    """Add to the running episode's counters (if one collects) and to the process's."""
    unknown = set(counts) - _NAMES
    if unknown:
        raise KeyError(f"unknown call counters: {', '.join(sorted(unknown))}")
    stats = _current.get()
    if stats is not None:
        stats.add(**counts)
    with _process_lock:
        _process.add(**counts)


@contextmanager
def collect() -> Iterator[CallStats]:
    """Count the calls made in the block on this thread."""
    stats = CallStats()
    token = _current.set(stats)
    try:
        yield stats
    finally:
        _current.reset(token)


def process_totals() -> CallStats:
    """A copy of the counters of every call this process made."""
    with _process_lock:
        return CallStats(**asdict(_process))

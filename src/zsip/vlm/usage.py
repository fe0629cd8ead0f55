"""Token usage, image-token estimates, per-episode totals and cost.

* :class:`Usage` — one call: input and output tokens as the provider reported
  them; ``image_tokens`` is the part of the input spent on images (reported
  where the provider says, estimated otherwise); ``estimated`` is true when
  the provider reported no usage and the counts are ours (about four
  characters a token for text plus the image estimate).
* :class:`PriceTable` — USD per million input / output tokens per model,
  matched by the longest model-name prefix (``gpt-4o-2024-08-06`` uses the
  ``gpt-4o`` row). The defaults are the public list prices of the models the
  paper used and close relatives, as published when this table was written;
  prices change, so override them (``PriceTable({...})``,
  :meth:`PriceTable.from_file`) for a report you publish. A model with no row
  has an unknown cost (``None``), never a made-up one; local models
  (``hf:``) and replayed runs cost 0.
* :class:`UsageTracker` — totals per episode (calls, tokens, latency, cost,
  a per-model breakdown). Each VLM owns one (``vlm.usage``); call
  :meth:`UsageTracker.reset` at the start of an episode, or read
  :meth:`UsageTracker.totals` at its end.
"""

from __future__ import annotations

import json
import logging
import math
import threading
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Usage:
    """Token usage of one call."""

    input_tokens: int = 0
    output_tokens: int = 0
    image_tokens: int = 0
    estimated: bool = False

    @property
    def total_tokens(self) -> int:
        return self.input_tokens + self.output_tokens

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Usage:
        return cls(
            input_tokens=int(d.get("input_tokens", 0)),
            output_tokens=int(d.get("output_tokens", 0)),
            image_tokens=int(d.get("image_tokens", 0)),
            estimated=bool(d.get("estimated", False)),
        )


# ------------------------------------------------------------------ estimates
def estimate_text_tokens(text: str) -> int:
    """About four characters per token (the usual rule of thumb for English BPE vocabularies)."""
    return max(1, math.ceil(len(text) / 4)) if text else 0


def openai_image_tokens(width: int, height: int, detail: str = "auto") -> int:
    """OpenAI's published rule for GPT-4o-class models: 85 for ``low``; otherwise
    fit in 2048², shortest side to 768, then 85 + 170 per 512-px tile."""
    if detail == "low":
        return 85
    w, h = float(width), float(height)
    s = min(1.0, 2048.0 / max(w, h))
    w, h = w * s, h * s
    s = min(1.0, 768.0 / min(w, h))
    w, h = w * s, h * s
    tiles = math.ceil(w / 512) * math.ceil(h / 512)
    return 85 + 170 * tiles


def anthropic_image_tokens(width: int, height: int, detail: str = "auto") -> int:
    """Anthropic's published rule: about width*height/750 after fitting the long edge in 1568 px."""
    s = min(1.0, 1568.0 / max(width, height))
    return max(1, math.ceil((width * s) * (height * s) / 750.0))


def gemini_image_tokens(width: int, height: int, detail: str = "auto") -> int:
    """Gemini's published rule: 258 for an image up to 384 px a side, else 258 per 768-px tile."""
    if width <= 384 and height <= 384:
        return 258
    return 258 * math.ceil(width / 768) * math.ceil(height / 768)


# ------------------------------------------------------------------ prices
@dataclass(frozen=True)
class Price:
    """USD per one million tokens."""

    input_per_mtok: float
    output_per_mtok: float

    def cost(self, usage: Usage) -> float:
        return (usage.input_tokens * self.input_per_mtok + usage.output_tokens * self.output_per_mtok) / 1e6


#: list prices (USD / 1M tokens, input, output) of the models the paper compared and close relatives
DEFAULT_PRICES: dict[str, Price] = {
    "gpt-4o-mini": Price(0.15, 0.60),
    "gpt-4o": Price(2.50, 10.00),
    "gpt-4-turbo": Price(10.00, 30.00),
    "gpt-4.1-mini": Price(0.40, 1.60),
    "gpt-4.1": Price(2.00, 8.00),
    "claude-3-5-sonnet": Price(3.00, 15.00),
    "claude-3-5-haiku": Price(0.80, 4.00),
    "claude-3-7-sonnet": Price(3.00, 15.00),
    "claude-sonnet-4": Price(3.00, 15.00),
    "gemini-2.0-flash-lite": Price(0.075, 0.30),
    "gemini-2.0-flash": Price(0.10, 0.40),
    "gemini-1.5-pro": Price(1.25, 5.00),
    "gemini-1.5-flash": Price(0.075, 0.30),
}


class PriceTable:
    """Prices per model, matched by the longest prefix of the model name (case-insensitive)."""

    def __init__(self, prices: Mapping[str, Price | tuple[float, float] | Mapping[str, float]] | None = None,
                 *, include_defaults: bool = True):
        self.prices: dict[str, Price] = dict(DEFAULT_PRICES) if include_defaults else {}
        for name, p in (prices or {}).items():
            self.prices[name.lower()] = _as_price(p)

    @classmethod
    def from_file(cls, path: str | Path, *, include_defaults: bool = True) -> PriceTable:
        """A JSON file ``{"model": [input_per_mtok, output_per_mtok], ...}`` (or objects with those keys)."""
        data = json.loads(Path(path).read_text())
        return cls(data, include_defaults=include_defaults)

    def lookup(self, model: str) -> Price | None:
        m = model.lower().rsplit("/", 1)[-1]  # "models/gemini-2.0-flash", "openai/gpt-4o"
        best = None
        for name in self.prices:
            if m.startswith(name) and (best is None or len(name) > len(best)):
                best = name
        return self.prices[best] if best is not None else None

    def cost(self, model: str, usage: Usage) -> float | None:
        price = self.lookup(model)
        return None if price is None else price.cost(usage)


def _as_price(p: Any) -> Price:
    if isinstance(p, Price):
        return p
    if isinstance(p, Mapping):
        return Price(float(p["input_per_mtok"]), float(p["output_per_mtok"]))
    a, b = p
    return Price(float(a), float(b))


# ------------------------------------------------------------------ totals
@dataclass
class UsageTotals:
    """Sums over the calls of one episode (or any span between resets).

    ``cost_usd`` is ``None`` when some call's model has no price.
    """

    calls: int = 0
    input_tokens: int = 0
    output_tokens: int = 0
    image_tokens: int = 0
    estimated_calls: int = 0
    latency_s: float = 0.0
    cost_usd: float | None = 0.0
    by_model: dict[str, dict[str, Any]] = field(default_factory=dict)
    cached_calls: int = 0  # of ``calls``, those the response cache answered (free, no model called)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def as_metrics(self) -> dict[str, Any]:
        """The keys ``episode.json`` metrics use: ``vlm_calls``, ``input_tokens``, ``output_tokens``, ``cost_usd``."""
        return {
            "vlm_calls": self.calls,
            "input_tokens": self.input_tokens,
            "output_tokens": self.output_tokens,
            "image_tokens": self.image_tokens,
            "cost_usd": self.cost_usd,
        }


class UsageTracker:
    """Collects :class:`Usage` per call and sums it; thread-safe."""

    def __init__(self, prices: PriceTable | Mapping[str, Any] | str | Path | None = None, *, free: bool = False):
        if isinstance(prices, (str, Path)):
            prices = PriceTable.from_file(prices)
        elif prices is not None and not isinstance(prices, PriceTable):
            prices = PriceTable(prices)
        self.prices = prices or PriceTable()
        self.free = free  # local model or replay: tokens counted, cost 0
        self._lock = threading.Lock()
        self._totals = UsageTotals()
        self._unpriced_warned: set[str] = set()

    def __getstate__(self) -> dict[str, Any]:
        state = dict(self.__dict__)
        del state["_lock"]
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._lock = threading.Lock()

    def reset(self) -> UsageTotals:
        """Start a new episode; returns the totals of the one that ended."""
        with self._lock:
            old, self._totals = self._totals, UsageTotals()
        return old

    def add(self, model: str, usage: Usage, latency_s: float, *, cached: bool = False) -> float | None:
        """Record one call; returns its cost in USD (``None`` if the model has no price).

        ``cached``: the response cache answered it (its recorded tokens count, its cost is 0)."""
        cost = 0.0 if (self.free or cached) else self.prices.cost(model, usage)
        if cost is None and model not in self._unpriced_warned:
            self._unpriced_warned.add(model)
            log.warning("no price for VLM model %r: its cost is reported as unknown; add it to the PriceTable", model)
        with self._lock:
            t = self._totals
            t.calls += 1
            t.input_tokens += usage.input_tokens
            t.output_tokens += usage.output_tokens
            t.image_tokens += usage.image_tokens
            t.estimated_calls += int(usage.estimated)
            t.latency_s += latency_s
            t.cached_calls += int(cached)
            t.cost_usd = None if (cost is None or t.cost_usd is None) else t.cost_usd + cost
            m = t.by_model.setdefault(model, {"calls": 0, "input_tokens": 0, "output_tokens": 0, "cost_usd": 0.0})
            m["calls"] += 1
            m["input_tokens"] += usage.input_tokens
            m["output_tokens"] += usage.output_tokens
            m["cost_usd"] = None if (cost is None or m["cost_usd"] is None) else m["cost_usd"] + cost
        return cost

    def totals(self) -> UsageTotals:
        """A copy of the running totals."""
        with self._lock:
            t = self._totals
            return UsageTotals(
                t.calls, t.input_tokens, t.output_tokens, t.image_tokens, t.estimated_calls,
                t.latency_s, t.cost_usd, {k: dict(v) for k, v in t.by_model.items()}, t.cached_calls,
            )

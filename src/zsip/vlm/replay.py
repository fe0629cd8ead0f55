"""Record and replay: a JSONL cassette keyed by a hash of the request.

Record an episode with a paid model, then re-run it exactly and for free::

    vlm = make_vlm("openai:gpt-4o", record="runs/ep1/vlm.jsonl")   # or RecordingVLM(inner, path)
    ...                                                              # the episode
    vlm = make_vlm("replay:runs/ep1/vlm.jsonl")                      # same prompts -> same replies

Each line of the cassette is one call: ``key`` (SHA-256 of the canonical
request: every message's role and text, every image's SHA-256, size, type and
detail, the JSON schema, the temperature and the output-token limit),
``content_key`` (the same without temperature and token limit), the
recording VLM's ``spec``, a readable ``request`` summary (texts, image hashes)
and the ``reply`` (text, usage, latency, model, the provider's raw reply).
Images are stored as hashes, never as pixels; nothing of the HTTP exchange
(headers, keys) is stored.

Replay looks a request up by ``key``, then by ``content_key`` (so a replay
with other generation settings still finds the recording). A request recorded
several times replays its replies in order, then repeats the last one. A
request that was never recorded raises :class:`~zsip.vlm.errors.ReplayMiss`.
A replayed call costs nothing; its tokens are the recorded ones.
"""

from __future__ import annotations

import hashlib
import json
import logging
import threading
import time
from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from zsip.vlm.base import VLM, BaseVLM, ImagePart, JsonSchema, Message, ProviderReply, Request, VLMReply, VLMSettings, as_messages
from zsip.vlm.errors import ReplayMiss, VLMError

log = logging.getLogger(__name__)
CASSETTE_VERSION = 1


def _canonical_messages(messages: Sequence[Message]) -> list[dict[str, Any]]:
    return [
        {"role": m.role, "parts": m.map_parts(
            text=lambda p: {"text": p.text},
            image=lambda p: {"image": p.sha256, "mime": p.mime, "size": [p.width, p.height], "detail": p.detail},
        )}
        for m in messages
    ]


def request_keys(
    messages: Sequence[Message], json_schema: JsonSchema | None, temperature: float | None, max_tokens: int | None
) -> tuple[str, str]:
    """(key, content_key) of a request."""
    content = {
        "messages": _canonical_messages(messages),
        "json_schema": None if json_schema is None else {"name": json_schema.name, "schema": json_schema.schema},
    }
    full = dict(content, temperature=temperature, max_tokens=max_tokens)

    def h(obj: Any) -> str:
        return hashlib.sha256(json.dumps(obj, sort_keys=True, ensure_ascii=False, separators=(",", ":")).encode()).hexdigest()

    return h(full), h(content)


def _effective(vlm: Any, temperature: float | None, max_tokens: int | None) -> tuple[float | None, int | None]:
    s: VLMSettings | None = getattr(vlm, "settings", None)
    t = temperature if temperature is not None else (s.temperature if s else None)
    n = max_tokens or (s.max_tokens if s else None)
    return t, n


def cassette_line(spec: str, msgs: Sequence[Message], json_schema: JsonSchema | None, temperature: float | None,
                  max_tokens: int | None, reply: VLMReply) -> dict[str, Any]:
    """One cassette record (see the module docstring): what :class:`RecordingVLM` and the response cache write."""
    key, ckey = request_keys(msgs, json_schema, temperature, max_tokens)
    return {
        "v": CASSETTE_VERSION,
        "key": key,
        "content_key": ckey,
        "spec": spec,
        "recorded_at": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "request": {
            "messages": _canonical_messages(msgs),
            "json_schema": json_schema.name if json_schema else None,
            "temperature": temperature,
            "max_tokens": max_tokens,
        },
        "reply": reply.to_dict(),
    }


class RecordingVLM:
    """Wraps any VLM and appends each successful call to a JSONL cassette (flushed per line)."""

    def __init__(self, inner: VLM, path: str | Path):
        self.inner = inner
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._lock = threading.Lock()

    # the VLM protocol, delegated
    provider = property(lambda self: self.inner.provider)
    model = property(lambda self: self.inner.model)
    spec = property(lambda self: self.inner.spec)
    settings = property(lambda self: self.inner.settings)
    usage = property(lambda self: self.inner.usage)
    supports_json_schema = property(lambda self: self.inner.supports_json_schema)

    def __repr__(self) -> str:
        return f"RecordingVLM({self.inner!r}, {str(self.path)!r})"

    def __getstate__(self) -> dict[str, Any]:
        return {"inner": self.inner, "path": self.path}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._lock = threading.Lock()

    def notify(self, text: str) -> None:
        self.inner.notify(text)

    def encode_image(self, image: Any) -> ImagePart:
        return self.inner.encode_image(image)

    def complete(self, messages: Request, *, json_schema: JsonSchema | None = None, temperature: float | None = None,
                 max_tokens: int | None = None, question: Any = None) -> VLMReply:
        msgs = as_messages(messages)
        reply = self.inner.complete(msgs, json_schema=json_schema, temperature=temperature, max_tokens=max_tokens,
                                    question=question)
        t, n = _effective(self.inner, temperature, max_tokens)
        line = cassette_line(self.inner.spec, msgs, json_schema, t, n, reply)
        with self._lock, self.path.open("a", encoding="utf-8") as f:
            f.write(json.dumps(line, ensure_ascii=False) + "\n")
            f.flush()
        return reply

    def close(self) -> None:
        close = getattr(self.inner, "close", None)
        if close:
            close()


class ReplayVLM(BaseVLM):
    """``replay:FILE`` — answers from a cassette; no network, no model, no cost."""

    provider = "replay"
    free = True
    spec_needs = "a cassette file: replay:FILE, e.g. replay:runs/ep1/vlm.jsonl"

    def __init__(self, path: str | Path, settings: VLMSettings | None = None, *, spec: str | None = None, **kwargs: Any):
        self.path = Path(path)
        if not self.path.is_file():
            raise VLMError(f"replay: no cassette at {str(self.path)!r} (record one with make_vlm(..., record=PATH))")
        self._by_key: dict[str, list[dict[str, Any]]] = defaultdict(list)
        self._by_content: dict[str, list[dict[str, Any]]] = defaultdict(list)
        self._served: dict[str, int] = defaultdict(int)
        self._lock = threading.Lock()
        schema_seen = False
        first_model = ""
        n = 0
        with self.path.open(encoding="utf-8") as f:
            for lineno, line in enumerate(f, 1):
                if not line.strip():
                    continue
                try:
                    rec = json.loads(line)
                    rec["key"], rec["content_key"], rec["reply"]["text"]
                except (ValueError, KeyError, TypeError) as exc:
                    raise VLMError(f"replay: line {lineno} of {str(self.path)!r} is not a cassette record ({exc})") from exc
                self._by_key[rec["key"]].append(rec)
                self._by_content[rec["content_key"]].append(rec)
                schema_seen |= bool(rec.get("request", {}).get("json_schema"))
                first_model = first_model or rec["reply"].get("model", "")
                n += 1
        self.n_records = n
        super().__init__(first_model or "replay", settings, spec=spec or f"replay:{self.path}", **kwargs)
        self.supports_json_schema = schema_seen

    def _send(self, messages, *, json_schema, temperature, max_tokens, question=None) -> ProviderReply:
        """The recorded reply as a provider reply (replay serves whole replies in :meth:`_complete`)."""
        reply = self.complete(messages, json_schema=json_schema, temperature=temperature, max_tokens=max_tokens)
        return ProviderReply(reply.text, reply.usage, reply.raw, reply.model)

    def _complete(
        self, msgs: list[Message], *, json_schema: JsonSchema | None, temperature: float | None, max_tokens: int,
        question: Any = None,
    ) -> VLMReply:
        """The recorded reply, without retries or timing (the settings' temperature and token limit are filled in)."""
        key, ckey = request_keys(msgs, json_schema, temperature, max_tokens)
        with self._lock:
            recs, slot = self._by_key.get(key), key
            if not recs:
                recs, slot = self._by_content.get(ckey), "c:" + ckey
            if not recs:
                preview = next((m.text for m in reversed(msgs) if m.role == "user" and m.text), "")[:160]
                raise ReplayMiss(
                    f"replay: {str(self.path)!r} holds no reply for this request (key {key[:12]}…; the cassette has "
                    f"{self.n_records} record(s)); the prompt, an image or the schema differs from the recorded run. "
                    f"Last user text: {preview!r}",
                    provider=self.provider,
                )
            i = self._served[slot]
            self._served[slot] = i + 1
            rec = recs[min(i, len(recs) - 1)]
        reply = VLMReply.from_dict(rec["reply"])
        reply.replayed = True
        reply.cost_usd = self.usage.add(reply.model, reply.usage, reply.latency_s)
        log.debug("replay: served %s (%d chars)", key[:12], len(reply.text))
        return reply

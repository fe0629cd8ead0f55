"""The response cache: a request asked before is answered from disk, free and at once.

``make_vlm(spec, cache=WHERE)`` wraps the client in a :class:`CachedVLM`.
``WHERE`` is a ``.jsonl`` file, or a folder that gets one file per VLM
string (``oracle.jsonl``, ``openai_gpt-4o.jsonl``). ``zsip bench`` keeps
one in the sweep folder (``OUT/vlm-cache/``, on unless ``--no-cache``);
``zsip run`` uses one only when asked (``--cache WHERE``).

**Key.** A request is keyed by the SHA-256 of the client's identity (the
provider, the model, its VLM string, the effective temperature and output
limit, the seed, the image settings, and what else its replies depend on:
``cache_identity()`` where a client has one, e.g. the oracle's scene: its
replies read the world) and of the request: every message's role and text, every image's
SHA-256 of its encoded bytes, size, type and detail, and the JSON schema
(:func:`zsip.vlm.replay.request_keys`). A request asked several times in an
episode (a re-look at an unchanged scene) gets the replies recorded for it in
order, as a cassette replays them; asked more often than recorded, the model
is asked and the new reply is added.

**Format.** Each line is a cassette record of :mod:`zsip.vlm.replay` (so
``replay:OUT/vlm-cache/oracle.jsonl`` replays a cached sweep anywhere) with
``cache_v``, ``cache_key``, ``identity`` and ``check`` (a digest of the key
and the reply) added. Lines are appended under an ``fcntl`` lock and
flushed one by one, so the worker processes and threads of a sweep share one
file, and a killed sweep keeps every reply it received (a line the kill cut
short is cut off at the next write). A line that is corrupt or from another
version is skipped with a warning, never trusted; a file with no usable line
at all is moved aside (``NAME.skipped-TIME``) and started afresh.

**A cache never changes a sweep's results.** A hit must be the reply the
client would give: so everything the reply depends on besides the request is
in the key, and a client whose replies are not a function of the key is not
cached. Such a client's ``cache_identity()`` returns ``None``: the oracle
with noise (a reply depends on how many random draws the earlier ones took,
which a hit skips, so a resumed or rerun sweep would draw differently from a
fresh one) and the oracle without a simulated latency (it costs nothing). A
model sampled at a temperature above 0 is cached: its hit is one of its
replies, recorded, as a cassette keeps it (``--no-cache`` asks it afresh).

Hits count as calls in the client's usage (their recorded tokens) at no cost
(``UsageTotals.cached_calls`` says how many), and in
:mod:`zsip.vlm.callstats` as ``cache_hits``: no model is called. Replies of
a person or a reader (``human``, ``files:``) and replays are not cached.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import threading
import time
from collections import defaultdict
from pathlib import Path
from typing import Any, ClassVar

from zsip.vlm import callstats
from zsip.vlm.base import VLM, ImagePart, JsonSchema, Request, VLMReply, as_messages
from zsip.vlm.replay import CASSETTE_VERSION, _effective, cassette_line, request_keys

log = logging.getLogger(__name__)
CACHE_VERSION = 1
#: providers whose replies are never cached: a person's or a reader's (they keep their own), and replays
UNCACHED_PROVIDERS = ("replay", "human", "files")


def cache_file(where: str | Path, spec: str) -> Path:
    """The cache file of VLM ``spec`` at ``where`` (a ``.jsonl`` file as given; a folder: one file per spec)."""
    where = Path(where)
    if where.suffix == ".jsonl":
        return where
    slug = "".join(c if c.isalnum() or c in "-_." else "_" for c in spec)[:120] or "vlm"
    return where / f"{slug}.jsonl"


def identity(vlm: Any, temperature: float | None, max_tokens: int | None) -> dict[str, Any] | None:
    """What a client's replies depend on besides the request; ``None`` where its ``cache_identity()`` says
    its replies are not a function of that and the request (it is then not cached)."""
    extra = getattr(vlm, "cache_identity", None)
    extra = extra() if callable(extra) else {}
    if extra is None:
        return None
    s = getattr(vlm, "settings", None)
    ident: dict[str, Any] = {
        "provider": vlm.provider, "model": vlm.model, "spec": vlm.spec,
        "temperature": temperature, "max_tokens": max_tokens,
        "seed": getattr(s, "seed", None),
        "image": [getattr(s, "image_max_side", None), getattr(s, "image_detail", None), getattr(s, "image_format", None)],
        "structured": getattr(vlm, "structured", None),
    }
    if extra:
        ident["extra"] = extra
    return ident


def _digest(obj: Any) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, ensure_ascii=False, separators=(",", ":")).encode()).hexdigest()


def cache_key(ident: dict[str, Any], request_key: str) -> str:
    return _digest({"cache_v": CACHE_VERSION, "identity": ident, "request": request_key})


def _check(key: str, reply: dict[str, Any]) -> str:
    return _digest([key, reply])[:16]


def _verdict(line: bytes) -> tuple[str, dict[str, Any] | None]:
    """("ok", record), ("corrupt", None) or ("version", None) for one line of a cache file."""
    try:
        rec = json.loads(line)
    except (ValueError, UnicodeDecodeError):
        return "corrupt", None
    if not isinstance(rec, dict):
        return "corrupt", None
    if rec.get("v") != CASSETTE_VERSION or rec.get("cache_v") != CACHE_VERSION:
        return "version", None
    key, reply = rec.get("cache_key"), rec.get("reply")
    if not (isinstance(key, str) and isinstance(reply, dict) and isinstance(reply.get("text"), str)):
        return "corrupt", None
    if rec.get("check") != _check(key, reply):
        return "corrupt", None
    return "ok", rec


class ResponseCache:
    """One cache file, indexed in memory; one instance per file and process (:meth:`at`), shared by its threads."""

    _open: ClassVar[dict[Path, ResponseCache]] = {}
    _open_lock: ClassVar[threading.Lock] = threading.Lock()

    @classmethod
    def at(cls, path: str | Path) -> ResponseCache:
        path = Path(path).resolve()
        with cls._open_lock:
            cache = cls._open.get(path)
            if cache is None:
                cache = cls._open[path] = cls(path)
            return cache

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._index: dict[str, list[dict[str, Any]]] = defaultdict(list)
        self._offset = 0
        self._inode: int | None = None
        self._lock = threading.Lock()
        self.skipped = {"corrupt": 0, "version": 0}
        with self._lock:
            self._first_load()

    def __len__(self) -> int:
        return sum(len(v) for v in self._index.values())

    # -- reading
    def _first_load(self) -> None:
        if not self.path.is_file() or self.path.stat().st_size == 0:
            return
        import fcntl

        with open(self.path, "rb+") as f:
            fcntl.flock(f.fileno(), fcntl.LOCK_EX)
            try:
                if os.fstat(f.fileno()).st_ino != self.path.stat().st_ino:  # moved aside meanwhile
                    return
                good, bad = self._scan(f)
                if not good and bad:  # nothing usable at all: not ours to trust, not ours to delete either
                    aside = self.path.with_name(f"{self.path.name}.skipped-{time.strftime('%Y%m%d-%H%M%S')}")
                    os.replace(self.path, aside)
                    log.warning("response cache %s holds no usable record (%d corrupt line(s), %d from another "
                                "version): moved aside to %s; starting a new cache", self.path,
                                self.skipped["corrupt"], self.skipped["version"], aside.name)
                    self._index.clear()
                    self._offset, self._inode = 0, None
                    return
            finally:
                fcntl.flock(f.fileno(), fcntl.LOCK_UN)
        if bad:
            log.warning("response cache %s: skipped %d corrupt line(s) and %d from another version; they are "
                        "not used", self.path, self.skipped["corrupt"], self.skipped["version"])

    def _scan(self, f) -> tuple[int, int]:
        """Index the complete lines from the last offset on; (usable, skipped) counts."""
        inode = os.fstat(f.fileno()).st_ino
        if self._inode is not None and inode != self._inode:  # the file was replaced: read it from its start
            self._index.clear()
            self._offset = 0
        self._inode = inode
        f.seek(self._offset)
        data = f.read()
        end = data.rfind(b"\n") + 1  # a last line without its newline is still being written (or was cut)
        good = bad = 0
        for line in data[:end].splitlines():
            if not line.strip():
                continue
            verdict, rec = _verdict(line)
            if rec is None:
                self.skipped[verdict] += 1
                bad += 1
                continue
            self._index[rec["cache_key"]].append(rec["reply"])
            good += 1
        self._offset += end
        return good, bad

    def _refresh(self) -> None:
        """Read what other processes appended since."""
        if not self.path.is_file():
            return
        with open(self.path, "rb") as f:
            _, bad = self._scan(f)
        if bad:
            log.warning("response cache %s: skipped %d more unusable line(s)", self.path, bad)

    def get(self, key: str, occurrence: int = 0) -> dict[str, Any] | None:
        """The reply recorded ``occurrence``-th (from 0) for ``key``, or ``None``."""
        with self._lock:
            replies = self._index.get(key, ())
            if occurrence >= len(replies):
                self._refresh()
                replies = self._index.get(key, ())
            return dict(replies[occurrence]) if occurrence < len(replies) else None

    # -- writing
    def put(self, record: dict[str, Any]) -> None:
        """Append a record (a cassette line with ``cache_key``); ``cache_v`` and ``check`` are filled in here."""
        import fcntl

        record = dict(record, cache_v=CACHE_VERSION, check=_check(record["cache_key"], record["reply"]))
        line = (json.dumps(record, ensure_ascii=False) + "\n").encode()
        with self._lock, open(self.path, "ab+") as f:
            fcntl.flock(f.fileno(), fcntl.LOCK_EX)
            try:
                _cut_torn_line(f)
                f.write(line)
                f.flush()
                self._scan(f)
            finally:
                fcntl.flock(f.fileno(), fcntl.LOCK_UN)


def _cut_torn_line(f) -> None:
    """A writer killed mid-line left a last line without its newline: cut it off (it was never a record)."""
    size = f.seek(0, os.SEEK_END)
    if size == 0:
        return
    f.seek(size - 1)
    if f.read(1) == b"\n":
        return
    pos, chunk = size, 1 << 16
    while pos > 0:
        start = max(0, pos - chunk)
        f.seek(start)
        block = f.read(pos - start)
        nl = block.rfind(b"\n")
        if nl >= 0:
            f.truncate(start + nl + 1)
            return
        pos = start
    f.truncate(0)


class CachedVLM:
    """Any VLM behind a :class:`ResponseCache` (see the module docstring); everything else is the inner client's."""

    def __init__(self, inner: VLM, cache: ResponseCache | str | Path):
        self.inner = inner
        self.cache = cache if isinstance(cache, ResponseCache) else ResponseCache.at(cache_file(cache, inner.spec))
        self._seen: dict[str, int] = defaultdict(int)
        self._lock = threading.Lock()

    def __getattr__(self, name: str) -> Any:  # provider, model, spec, settings, usage, supports_json_schema, ...
        if name in ("inner", "cache", "_seen", "_lock"):
            raise AttributeError(name)
        return getattr(self.inner, name)

    def __repr__(self) -> str:
        return f"CachedVLM({self.inner!r}, {str(self.cache.path)!r})"

    def __getstate__(self) -> dict[str, Any]:
        return {"inner": self.inner, "path": str(self.cache.path)}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__init__(state["inner"], ResponseCache.at(state["path"]))

    def encode_image(self, image: Any) -> ImagePart:
        return self.inner.encode_image(image)

    def notify(self, text: str) -> None:
        self.inner.notify(text)

    def close(self) -> None:
        close = getattr(self.inner, "close", None)
        if close:
            close()

    def complete(self, messages: Request, *, json_schema: JsonSchema | None = None, temperature: float | None = None,
                 max_tokens: int | None = None, question: Any = None) -> VLMReply:
        msgs = as_messages(messages)
        t, n = _effective(self.inner, temperature, max_tokens)
        key, _ = request_keys(msgs, json_schema, t, n)
        ident = identity(self.inner, t, n)
        if ident is None:  # not cacheable now (the module docstring): the client answers, nothing is kept
            return self.inner.complete(msgs, json_schema=json_schema, temperature=temperature,
                                       max_tokens=max_tokens, question=question)
        ck = cache_key(ident, key)
        with self._lock:
            occurrence = self._seen[ck]
            self._seen[ck] += 1
        hit = self.cache.get(ck, occurrence)
        if hit is not None:
            reply = VLMReply.from_dict(hit)
            reply.cached, reply.latency_s, reply.wall_s, reply.attempts = True, 0.0, 0.0, 0
            reply.cost_usd = self.inner.usage.add(reply.model, reply.usage, 0.0, cached=True)
            callstats.note(cache_hits=1)
            log.debug("cache: hit %s (%d chars)", ck[:12], len(reply.text))
            return reply
        reply = self.inner.complete(msgs, json_schema=json_schema, temperature=temperature, max_tokens=max_tokens,
                                    question=question)
        line = cassette_line(self.inner.spec, msgs, json_schema, t, n, reply)
        line.update(cache_key=ck, identity=ident)
        self.cache.put(line)
        callstats.note(cache_writes=1)
        return reply


def cacheable(vlm: VLM) -> bool:
    """Whether ``vlm``'s replies may be cached (see the module docstring)."""
    if str(getattr(vlm, "provider", "")).lower() in UNCACHED_PROVIDERS:
        return False
    extra = getattr(vlm, "cache_identity", None)
    return not callable(extra) or extra() is not None


def with_cache(vlm: VLM, where: str | Path | None) -> VLM:
    """``vlm`` behind the cache at ``where`` (``None``, or a client that is not cached: ``vlm`` itself)."""
    if where is None or not cacheable(vlm):
        return vlm
    return CachedVLM(vlm, where)

"""``files:DIR`` — any reader of files is the model: each request is a folder, the reply a file.

Every request the provider receives becomes a folder ``DIR/NNN/`` (``000``,
``001``, … in the order the requests come; a re-ask after a malformed reply
is simply the next request). The provider writes, in this order:

=================  ==============================================================================
``imgK.png``       the request's images, ``K`` = 1, 2, … in message order
``prompt.md``      every message in order under a ``## ROLE`` heading; each image is named where
                   it appears: ``![image 1: RGB image](img1.png)``
``question.json``  the typed question (``question.describe()``): ``kind``, ``options`` (per field,
                   each option's ``id``, ``note``, world ``meaning``, ``image`` index and
                   ``mark_px``), ``fields`` (free inputs with type and range), ``schema`` (the JSON
                   schema a reply must fit) and ``images`` (captions); a request without a typed
                   question has ``kind: "free"`` and the schema the caller asked for (or ``null``).
                   The provider adds ``request`` (the folder's number) and ``reply_format``.
``request.json``   ``sha256``: the hash of the request (every message's role and text, every
                   image's SHA-256, the JSON schema) — what resuming matches on
``ready``          written **last**: the folder is complete and may be read
=================  ==============================================================================

The reader answers by writing ``reply.tmp`` and renaming it to ``reply.txt``
(a rename is atomic, so the provider never reads half a reply). The reply is
text as a model would write it: JSON fitting ``schema``, or the prompt's
``- Field: value`` lines. The provider polls for ``reply.txt`` (every
``poll_s``, 0.2 s) and hands the text to the same parser as any model's reply.

Time-out: each request waits at most ``timeout_s`` (30 minutes by default;
``files:DIR?timeout=600`` or ``make_vlm("files:DIR", timeout_s=600)``), then
:class:`ReaderTimeout` names the folder that was not answered. It is not
retried: the episode ends with a VLM error, and a rerun picks up where it was.

Resume: a rerun with the same ``DIR`` (an interrupted episode, a resumed
``zsip bench``) reuses the replies already there. A request is looked up by
its hash; the k-th time a run asks a request with hash H it gets the k-th
folder holding H (so a request asked twice is answered twice). A folder that
already has ``reply.txt`` answers at once without a new request; one still
unanswered is waited on again. A request whose hash no folder holds — the
run went another way, because the code, the scene or an answer changed —
gets a **new** folder after the last one: folders are never overwritten or
deleted, so a reader's work is never lost (the stale folders are left as
they are). Folder numbers are claimed with an atomic ``mkdir``, so several
processes may share one ``DIR``.

Progress: :meth:`FilesVLM.notify` appends a line to ``DIR/progress.log``
(the loop may call it as each step begins and ends). ``DIR/README.txt`` says
in a few lines how to answer.

``DIR`` is created when missing; a ``DIR`` that cannot be written raises
:class:`~zsip.vlm.errors.VLMError` at once, naming the path and what is
needed. Replies cost nothing; tokens are estimated as for any provider that
reports none.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import re
import threading
import time
from collections import defaultdict
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from zsip.vlm.base import BaseVLM, Describable, ImagePart, JsonSchema, Message, ProviderReply, TextPart, VLMSettings
from zsip.vlm.errors import VLMError, VLMSpecError, VLMTimeout

log = logging.getLogger(__name__)

#: how long a reader has to answer one request, by default (seconds)
DEFAULT_TIMEOUT_S = 1800.0
POLL_S = 0.2
_OPTION = re.compile(r"^(?P<key>timeout|timeout_s|poll|poll_s)=(?P<val>\d+(?:\.\d*)?)$")

README = """\
Requests from zsip's `files:` provider: one folder per request (000, 001, ...).

A folder is complete once it holds the file `ready`. Read `prompt.md` (the messages, in order,
with the images beside it) and `question.json` (kind, options with ids and what each means,
free fields, and `schema`, the JSON schema a reply must fit). Answer by writing the reply to
`reply.tmp` and renaming it to `reply.txt`. A reply is JSON fitting `schema`, or the prompt's
"- Field: value" lines. A reply that cannot be used is re-asked in the next folder.
"""


class ReaderTimeout(VLMTimeout):
    """No reply came from the reader (a file reader or a person) within the time-out; never retried."""

    retryable = False


# ------------------------------------------------------------------ shared with the human page
def split_options(arg: str) -> tuple[str, dict[str, float]]:
    """``"DIR?timeout=600&poll=0.5"`` -> (``"DIR"``, ``{"timeout_s": 600.0, "poll_s": 0.5}``).

    Only a trailing ``?`` part made entirely of known ``key=number`` pairs is
    read as options; anything else stays in the argument.
    """
    head, sep, tail = arg.rpartition("?")
    if not sep:
        return arg, {}
    opts: dict[str, float] = {}
    for item in tail.split("&"):
        m = _OPTION.match(item.strip())
        if m is None:
            return arg, {}
        key = m.group("key")
        opts[key if key.endswith("_s") else key + "_s"] = float(m.group("val"))
    return head, opts


def _image_hash(p: ImagePart) -> str:
    return p.sha256 or hashlib.sha256(p.data).hexdigest()


def request_hash(messages: Sequence[Message], json_schema: JsonSchema | None) -> str:
    """SHA-256 of a request: roles, texts, image hashes and sizes, the JSON schema (not the generation settings)."""
    canon = {
        "messages": [
            {"role": m.role, "parts": [
                {"text": p.text} if isinstance(p, TextPart)
                else {"image": _image_hash(p), "size": [p.width, p.height]}
                for p in m.parts
            ]}
            for m in messages
        ],
        "json_schema": None if json_schema is None else json_schema.schema,
    }
    blob = json.dumps(canon, sort_keys=True, ensure_ascii=False, separators=(",", ":"), default=str)
    return hashlib.sha256(blob.encode()).hexdigest()


def images_of(messages: Sequence[Message]) -> list[ImagePart]:
    return [p for m in messages for p in m.parts if isinstance(p, ImagePart)]


def describe_request(
    messages: Sequence[Message], json_schema: JsonSchema | None, question: Any
) -> dict[str, Any]:
    """The question as a reader sees it: ``question.describe()`` or, without one, a ``free`` question.

    Always has ``kind``, ``options``, ``fields``, ``schema`` and ``images``
    (one caption per image of the request, in message order).
    """
    n_images = len(images_of(messages))
    if question is not None and isinstance(question, Describable):
        d = dict(question.describe())
    else:
        d = {"kind": "free"}
    d.setdefault("kind", getattr(question, "kind", "free") or "free")
    d["options"] = dict(d.get("options") or {})
    d["fields"] = dict(d.get("fields") or {})
    if not d.get("schema"):
        d["schema"] = json_schema.schema if json_schema is not None else None
    caps = [str(c) for c in (d.get("images") or [])]
    d["images"] = caps[:n_images] + [f"image {k}" for k in range(len(caps) + 1, n_images + 1)]
    return d


def prompt_markdown(messages: Sequence[Message], captions: Sequence[str], *, title: str = "",
                    image_name: Callable[[int], str] = lambda k: f"img{k}.png") -> str:
    """Every message in order under ``## ROLE``; image ``k`` (1-based) as ``![image k: CAPTION](imgk.png)``."""
    out = [f"# {title}", ""] if title else []
    k = 0
    for i, m in enumerate(messages, 1):
        out += [f"## {m.role} (message {i})", ""]
        for p in m.parts:
            if isinstance(p, TextPart):
                out += [p.text.rstrip(), ""]
            else:
                k += 1
                cap = captions[k - 1] if k - 1 < len(captions) else f"image {k}"
                out += [f"![image {k}: {cap}]({image_name(k)})", ""]
    return "\n".join(out).rstrip() + "\n"


def reply_format(desc: dict[str, Any]) -> str:
    """One line telling a reader what a reply looks like."""
    names = list((desc.get("schema") or {}).get("properties", {})) or [*desc["options"], *desc["fields"]]
    if names:
        return ("a JSON object fitting `schema` with the fields " + ", ".join(names) +
                ", or the prompt's '- Field: value' lines")
    return "free text, as the prompt asks"


def _write_atomic(path: Path, data: bytes | str) -> None:
    tmp = path.with_name(path.name + ".part")
    if isinstance(data, str):
        tmp.write_text(data, encoding="utf-8")
    else:
        tmp.write_bytes(data)
    os.replace(tmp, path)


# ------------------------------------------------------------------ the provider
class FilesVLM(BaseVLM):
    """``files:DIR`` — requests as folders, replies as files (see the module docstring for the format)."""

    provider = "files"
    supports_json_schema = True  # the schema (with the option enums) goes into question.json
    schema_note = ("\n\nGive your reply as one JSON object that fits `schema` in question.json beside this prompt "
                   "(its fields are those of the output format above), or in the output format's \"- Field: value\" "
                   "lines.")
    free = True

    def __init__(
        self,
        folder: str | Path,
        settings: VLMSettings | None = None,
        *,
        spec: str | None = None,
        poll_s: float = POLL_S,
        **kwargs: Any,
    ):
        if settings is None:  # a person or a program reads slowly: 30 min, not an HTTP client's 60 s
            kwargs.setdefault("timeout_s", DEFAULT_TIMEOUT_S)
        super().__init__(str(folder), settings, spec=spec or f"files:{folder}", **kwargs)
        self.folder = Path(folder).expanduser()
        self.poll_s = float(poll_s)
        self._seen: dict[str, int] = defaultdict(int)  # hash -> times this run asked it
        self._lock = threading.Lock()
        self.requests_made = 0  # folders this instance created (a resumed run makes none for answered ones)
        self.replies_reused = 0
        self._check_writable()

    @classmethod
    def from_spec(cls, arg: str, **settings: Any) -> FilesVLM:
        folder, opts = split_options(arg.strip())
        if not folder:
            raise VLMSpecError("files needs a folder: files:DIR, e.g. files:runs/reader (options: ?timeout=SECONDS)")
        for k, v in opts.items():
            settings.setdefault(k, v)
        return cls(folder, **settings)

    @property
    def timeout_s(self) -> float:
        return float(self.settings.timeout_s)

    def __getstate__(self) -> dict[str, Any]:
        state = super().__getstate__()
        state["_lock"] = None
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        super().__setstate__(state)
        self._lock = threading.Lock()

    # -- folders
    def _check_writable(self) -> None:
        d = self.folder
        try:
            if d.exists() and not d.is_dir():
                raise OSError(f"{d} exists and is not a folder")
            d.mkdir(parents=True, exist_ok=True)
            probe = d / f".zsip-write-test-{os.getpid()}"
            probe.write_bytes(b"")
            probe.unlink()
            readme = d / "README.txt"
            if not readme.exists():
                _write_atomic(readme, README)
        except OSError as exc:
            why = exc.strerror or str(exc)
            raise VLMError(
                f"files: cannot write request folders into {str(d)!r} ({why}); the provider needs a folder it may "
                "create and write (and the reader one it may read and write reply.txt in): choose another DIR in "
                "files:DIR or fix its permissions", provider=self.provider,
            ) from exc

    def _folders(self) -> list[Path]:
        return sorted((p for p in self.folder.iterdir() if p.is_dir() and p.name.isdigit()), key=lambda p: int(p.name))

    @staticmethod
    def _hash_of(folder: Path) -> str | None:
        try:
            return json.loads((folder / "request.json").read_text(encoding="utf-8")).get("sha256")
        except (OSError, ValueError, AttributeError):
            return None

    def _find(self, digest: str, occurrence: int) -> Path | None:
        hits = [p for p in self._folders() if self._hash_of(p) == digest]
        return hits[occurrence] if occurrence < len(hits) else None

    def _claim(self) -> Path:
        """A new folder after the last one (atomic ``mkdir``; another process may claim at the same time)."""
        folders = self._folders()
        n = int(folders[-1].name) + 1 if folders else 0
        while True:
            path = self.folder / f"{n:03d}"
            try:
                path.mkdir()
                return path
            except FileExistsError:
                n += 1

    def _write_request(self, path: Path, messages: Sequence[Message], json_schema: JsonSchema | None,
                       question: Any, digest: str) -> None:
        desc = describe_request(messages, json_schema, question)
        desc["request"] = path.name
        desc["reply_format"] = reply_format(desc)
        for k, img in enumerate(images_of(messages), 1):
            if img.mime == "image/png":
                _write_atomic(path / f"img{k}.png", img.data)
            else:
                img.to_pil().save(path / f"img{k}.png")
        _write_atomic(path / "prompt.md", prompt_markdown(messages, desc["images"], title=f"Request {path.name}"))
        _write_atomic(path / "question.json", json.dumps(desc, indent=2, ensure_ascii=False, default=str))
        _write_atomic(path / "request.json", json.dumps({"sha256": digest, "spec": self.spec}, indent=2))
        (path / "ready").write_text(time.strftime("%Y-%m-%dT%H:%M:%S%z") + "\n")

    def _wait(self, path: Path) -> str:
        reply = path / "reply.txt"
        deadline = time.monotonic() + self.timeout_s
        while True:
            if reply.is_file():
                return reply.read_text(encoding="utf-8")
            if time.monotonic() >= deadline:
                raise ReaderTimeout(
                    f"files: no reply in {str(reply)!r} within {self.timeout_s:g} s; the reader writes reply.tmp and "
                    f"renames it to reply.txt (a rerun with the same DIR waits on this folder again; set the time-out "
                    f"with files:DIR?timeout=SECONDS)", provider=self.provider,
                )
            time.sleep(self.poll_s)

    # -- one request
    def _send(self, messages: Sequence[Message], *, json_schema: JsonSchema | None, temperature: float | None,
              max_tokens: int, question: Any = None) -> ProviderReply:
        digest = request_hash(messages, json_schema)
        with self._lock:
            occurrence = self._seen[digest]
            self._seen[digest] += 1
            try:
                path = self._find(digest, occurrence)
                if path is not None and (path / "reply.txt").is_file():
                    self.replies_reused += 1
                    log.info("files: request %s answered before; reusing %s", path.name, path / "reply.txt")
                elif path is not None and (path / "ready").is_file():
                    log.info("files: request %s was asked before and not answered yet; waiting on it", path.name)
                else:
                    if path is None:
                        path = self._claim()
                        self.requests_made += 1
                    self._write_request(path, messages, json_schema, question, digest)
                    log.info("files: request %s ready in %s; waiting for %s", path.name, path, path / "reply.txt")
            except OSError as exc:
                raise VLMError(
                    f"files: cannot write the request into {str(self.folder)!r} ({exc.strerror or exc}); "
                    "the folder must stay writable while the episode runs", provider=self.provider,
                ) from exc
        text = self._wait(path)
        return ProviderReply(text=text, usage=None, raw={"folder": str(path)}, model=self.model)

    def notify(self, text: str) -> None:
        """Tell the reader how the episode goes (a step began, an action's outcome): appended to ``DIR/progress.log``."""
        try:
            with open(self.folder / "progress.log", "a", encoding="utf-8") as f:
                f.write(f"{time.strftime('%H:%M:%S')} {text.strip()}\n")
        except OSError as exc:
            log.warning("files: cannot append to %s: %s", self.folder / "progress.log", exc)

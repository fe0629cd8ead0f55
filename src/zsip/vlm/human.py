"""``human`` / ``human:PORT`` — a person answers every request on a local web page.

The provider serves one page on ``http://127.0.0.1:PORT/`` (``human`` lets
the system choose a free port; ``human:8765`` takes that one) from the
standard library's ``http.server`` in a daemon thread, with Jinja2 templates
(``templates/human_*.html`` beside this file). The URL is printed on
standard error and logged when the server starts. Nothing is fetched from
the network: the page is one HTML document with its own CSS, a few lines of
plain JavaScript (highlighting the chosen mark) and the request's images,
served by the same server.

What the page shows, for the request in hand:

* the episode's progress: the question's number and kind, the time step and
  the last outcome read from the prompt, and every line the loop sent
  through :meth:`HumanVLM.notify`;
* a notice when the request is a re-ask (the parser could not use the last
  reply: the text says why);
* the request's images, large (the natural pixels, up to the page's width),
  each with its caption, and on them a clickable mark for each option whose
  ``mark_px`` is given (in the pixels of the image as sent);
* the options of each field as buttons (choosing a mark or a button is the
  same choice), the free fields as inputs (numbers accept fractions, e.g. a
  grid place 3.5), the remaining fields of the reply schema as inputs by
  their type, and a free-text box for the analyser's answer;
* "write the reply yourself": a text box whose text is sent as it is;
* every message of the request (the system prompt folded).

Submitting builds the reply as a JSON object of the filled fields (blank
ones left out) and :meth:`HumanVLM._send` returns it as the reply text, so it
goes through the same parser as any model's reply; a reply that cannot be
used is re-asked as the next question. While the robot works, the page
says so and reloads itself every second until the next question comes.

A request waits for the person at most ``timeout_s`` (30 minutes by default;
``human?timeout=600``, ``human:8765?timeout=600`` or ``timeout_s=``), then
:class:`~zsip.vlm.files_client.ReaderTimeout` (not retried).

One page serves a whole process: every ``HumanVLM`` made for the same port
(``human`` reuses whichever page is already running) shares it, so a
``zsip bench --vlm human`` keeps one URL for all its episodes, which run
one at a time (the sweep forces one worker). Requests from several threads
queue up and are shown in order.
"""

from __future__ import annotations

import json
import logging
import re
import sys
import threading
import time
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any
from urllib.parse import parse_qs, urlsplit

from zsip.vlm.base import BaseVLM, ImagePart, JsonSchema, Message, ProviderReply, TextPart, VLMSettings
from zsip.vlm.errors import VLMError, VLMSpecError
from zsip.vlm.files_client import DEFAULT_TIMEOUT_S, ReaderTimeout, describe_request, reply_format, split_options

log = logging.getLogger(__name__)

HOST = "127.0.0.1"
TEMPLATES = Path(__file__).with_name("templates")
RAW_FIELD = "__raw__"
_NUMBER_TYPES = ("number", "integer")


# ------------------------------------------------------------------ what a page shows
@dataclass
class Pending:
    """One request waiting for the person."""

    n: int
    desc: dict[str, Any]
    messages: Sequence[Message]
    images: list[ImagePart]
    reply: str | None = None
    done: threading.Event = field(default_factory=threading.Event)
    asked_at: float = field(default_factory=time.time)


def progress_from_messages(messages: Sequence[Message]) -> dict[str, str]:
    """The time step and the last outcome, as the prompt tells them (empty when it tells neither)."""
    text = "\n".join(m.text for m in messages if m.role == "user")
    out: dict[str, str] = {}
    steps = re.findall(r"time step:?\s*(\d+)", text, re.IGNORECASE)
    if steps:
        out["step"] = steps[-1]
    outcomes = re.findall(r"^\s*Outcome:\s*(.+)$", text, re.MULTILINE)
    if outcomes:
        out["outcome"] = outcomes[-1].strip()
    return out


def _input_spec(name: str, spec: dict[str, Any], required: bool) -> dict[str, Any]:
    """A free input of the form from a ``fields`` entry or a schema property."""
    typ = spec.get("type")
    if isinstance(typ, list):
        typ = next((t for t in typ if t != "null"), "string")
    if typ is None and "anyOf" in spec:
        alts = [a for a in spec["anyOf"] if isinstance(a, dict) and a.get("type") != "null"]
        if alts:
            return _input_spec(name, {**alts[0], **{k: v for k, v in spec.items() if k != "anyOf"}}, required)
    typ = typ or "string"
    enum = spec.get("enum")
    note = spec.get("note") or spec.get("description") or ""
    label = spec.get("title") or name.replace("_", " ").capitalize()
    item: dict[str, Any] = {"name": name, "label": label, "note": note, "required": required, "type": typ,
                            "min": spec.get("min", spec.get("minimum")), "max": spec.get("max", spec.get("maximum"))}
    if enum:
        item["kind"] = "choice"
        item["choices"] = [str(e) for e in enum]
    elif typ in _NUMBER_TYPES:
        item["kind"] = "number"
        item["step"] = "1" if typ == "integer" else "any"
    elif typ == "boolean":
        item["kind"] = "choice"
        item["choices"] = ["true", "false"]
    elif typ == "array":
        items = spec.get("prefixItems") or []
        inner = spec.get("items") if isinstance(spec.get("items"), dict) else {}
        numeric = (items and all(i.get("type") in _NUMBER_TYPES for i in items)) or inner.get("type") in _NUMBER_TYPES
        if numeric:
            n = int(spec.get("length") or len(items) or spec.get("minItems") or 2)
            item["kind"] = "numbers"
            item["count"] = n
            item["step"] = "any"
        else:
            item["kind"] = "list"
    else:
        long = any(w in name.lower() for w in ("answer", "thought", "analysis", "reason", "text"))
        item["kind"] = "textarea" if long else "text"
    return item


def form_of(desc: dict[str, Any]) -> dict[str, Any]:
    """The page's form: option groups (buttons and marks) and free inputs, in the schema's field order."""
    schema = desc.get("schema") or {}
    props: dict[str, Any] = schema.get("properties") or {}
    required = set(schema.get("required") or [])
    options: dict[str, list] = desc.get("options") or {}
    fields: dict[str, dict] = desc.get("fields") or {}
    order = list(props) + [k for k in [*options, *fields] if k not in props]
    groups, inputs, marks = [], [], []
    for name in order:
        if name in options:
            opts = []
            for o in options[name]:
                oid = str(o.get("id"))
                dom = "opt-" + re.sub(r"[^A-Za-z0-9_-]+", "_", f"{name}-{oid}")
                opts.append({"id": oid, "note": o.get("note") or "", "dom": dom,
                             "meaning": json.dumps(o.get("meaning"), ensure_ascii=False) if o.get("meaning") else ""})
                px, img = o.get("mark_px"), o.get("image")
                if px is not None and img is not None:
                    marks.append({"image": int(img), "x": float(px[0]), "y": float(px[1]), "id": oid, "dom": dom,
                                  "field": name, "note": o.get("note") or ""})
            spec = props.get(name, {})
            groups.append({"name": name, "label": spec.get("title") or name.replace("_", " ").capitalize(),
                           "note": spec.get("description") or "", "options": opts, "required": name in required})
        elif name in fields:
            prop = props.get(name, {})
            merged = {**prop, **{k: v for k, v in fields[name].items() if v is not None}}
            if prop.get("type") == "array":  # a grid place [x; y]: the field gives the range, the schema the shape
                merged["type"] = "array"
            inputs.append(_input_spec(name, merged, name in required))
        else:
            inputs.append(_input_spec(name, props[name], name in required))
    return {"groups": groups, "inputs": inputs, "marks": marks}


def _value(raw: str, item: dict[str, Any]) -> Any:
    raw = raw.strip()
    if item["type"] == "integer":
        try:
            return int(float(raw))
        except ValueError:
            return raw
    if item["type"] == "number":
        try:
            return float(raw)
        except ValueError:
            return raw
    if item["type"] == "boolean":
        return raw.lower() == "true"
    return raw


def reply_from_form(desc: dict[str, Any], form: dict[str, list[str]]) -> str:
    """The reply text from the submitted form: the typed text as it is, or a JSON object of the filled fields."""
    raw = (form.get(RAW_FIELD) or [""])[0]
    if raw.strip():
        return raw
    layout = form_of(desc)
    reply: dict[str, Any] = {}
    for g in layout["groups"]:
        v = (form.get(g["name"]) or [""])[0]
        if v.strip():
            reply[g["name"]] = v.strip()
    for item in layout["inputs"]:
        name = item["name"]
        if item["kind"] == "numbers":
            vals = [(form.get(f"{name}.{i}") or [""])[0].strip() for i in range(item["count"])]
            if any(vals):
                reply[name] = [_value(v, {"type": "number"}) for v in vals]
        elif item["kind"] == "list":
            v = (form.get(name) or [""])[0]
            if v.strip():
                reply[name] = [x.strip() for x in v.split(",") if x.strip()]
        else:
            v = (form.get(name) or [""])[0]
            if v.strip():
                reply[name] = _value(v, item)
    return json.dumps(reply, ensure_ascii=False)


# ------------------------------------------------------------------ the server
class HumanServer:
    """The page: a ``ThreadingHTTPServer`` on 127.0.0.1 in a daemon thread, and the queue of requests."""

    def __init__(self, port: int = 0):
        import jinja2

        self.env = jinja2.Environment(loader=jinja2.FileSystemLoader(str(TEMPLATES)),
                                      autoescape=jinja2.select_autoescape(["html"]), trim_blocks=True,
                                      lstrip_blocks=True)
        self._cond = threading.Condition()
        self.queue: deque[Pending] = deque()
        self.notes: list[str] = []
        self.answered = 0
        self.last_answer = ""
        self._n = 0
        server = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, fmt: str, *args: Any) -> None:
                log.debug("human page: " + fmt, *args)

            def do_GET(self) -> None:
                server._guard(server._get, self)

            def do_POST(self) -> None:
                server._guard(server._post, self)

        try:
            self.httpd = ThreadingHTTPServer((HOST, port), Handler)
        except OSError as exc:
            raise VLMError(
                f"human: cannot serve the page on {HOST}:{port} ({exc.strerror or exc}); choose a free port with "
                "human:PORT, or let zsip choose one with plain human", provider="human",
            ) from exc
        self.httpd.daemon_threads = True
        self.port = self.httpd.server_address[1]
        self.url = f"http://{HOST}:{self.port}/"
        self._thread = threading.Thread(target=self.httpd.serve_forever, name=f"zsip-human-{self.port}", daemon=True)
        self._thread.start()
        log.info("human: the page is at %s", self.url)
        print(f"zsip human: answer the robot's questions at {self.url}", file=sys.stderr, flush=True)

    # -- the provider's side
    def ask(self, desc: dict[str, Any], messages: Sequence[Message], images: list[ImagePart], timeout_s: float) -> str:
        with self._cond:
            self._n += 1
            p = Pending(self._n, desc, messages, images)
            self.queue.append(p)
            self._cond.notify_all()
        log.info("human: question %d (%s) is on %s", p.n, desc.get("kind"), self.url)
        if not p.done.wait(timeout_s):
            with self._cond:
                if p.reply is None:
                    self.queue.remove(p)
                    self.notes.append(f"question {p.n} timed out after {timeout_s:g} s")
            if p.reply is None:
                raise ReaderTimeout(
                    f"human: nobody answered question {p.n} on {self.url} within {timeout_s:g} s "
                    "(set the time-out with human?timeout=SECONDS)", provider="human",
                )
        return p.reply or ""

    def notify(self, text: str) -> None:
        with self._cond:
            self.notes.append(text.strip())

    def current(self) -> Pending | None:
        with self._cond:
            return self.queue[0] if self.queue else None

    def stop(self) -> None:
        """Stop serving (the port is freed); a later ``HumanVLM`` on it starts a new page."""
        self.httpd.shutdown()
        self.httpd.server_close()
        with _REGISTRY_LOCK:
            for k, s in list(_SERVERS.items()):
                if s is self:
                    del _SERVERS[k]

    # -- HTTP
    def _guard(self, handler: Any, h: BaseHTTPRequestHandler) -> None:
        try:
            handler(h)
        except (BrokenPipeError, ConnectionResetError):
            pass
        except Exception as exc:
            log.exception("human page: %s %s failed", h.command, h.path)
            try:
                self._send_bytes(h, 500, f"zsip human page error: {type(exc).__name__}: {exc}".encode(),
                                 "text/plain; charset=utf-8")
            except OSError:
                pass

    def _send_bytes(self, h: BaseHTTPRequestHandler, status: int, body: bytes, ctype: str,
                    headers: dict[str, str] | None = None) -> None:
        h.send_response(status)
        h.send_header("Content-Type", ctype)
        h.send_header("Content-Length", str(len(body)))
        h.send_header("Cache-Control", "no-store")
        for k, v in (headers or {}).items():
            h.send_header(k, v)
        h.end_headers()
        h.wfile.write(body)

    def _page(self, h: BaseHTTPRequestHandler, name: str, status: int = 200, **ctx: Any) -> None:
        body = self.env.get_template(name).render(**ctx).encode("utf-8")
        self._send_bytes(h, status, body, "text/html; charset=utf-8")

    def _get(self, h: BaseHTTPRequestHandler) -> None:
        path = urlsplit(h.path).path
        p = self.current()
        if path in ("/", "/index.html"):
            if p is None:
                self._page(h, "human_waiting.html", notes=self.notes[-8:][::-1], answered=self.answered,
                           last_answer=self.last_answer)
            else:
                self._page(h, "human_question.html", **self._context(p))
            return
        if path == "/state.json":
            state = {"question": p.n if p else None, "answered": self.answered, "notes": self.notes[-8:]}
            self._send_bytes(h, 200, json.dumps(state).encode(), "application/json")
            return
        m = re.fullmatch(r"/q/(\d+)/img(\d+)\.(png|jpg)", path)
        if m and p is not None and int(m.group(1)) == p.n and 1 <= int(m.group(2)) <= len(p.images):
            img = p.images[int(m.group(2)) - 1]
            self._send_bytes(h, 200, img.data, img.mime, {"Cache-Control": "max-age=3600"})
            return
        if path == "/favicon.ico":
            self._send_bytes(h, HTTPStatus.NO_CONTENT, b"", "image/x-icon")
            return
        self._send_bytes(h, 404, b"not found", "text/plain; charset=utf-8")

    def _post(self, h: BaseHTTPRequestHandler) -> None:
        if urlsplit(h.path).path != "/answer":
            self._send_bytes(h, 404, b"not found", "text/plain; charset=utf-8")
            return
        size = int(h.headers.get("Content-Length") or 0)
        form = parse_qs(h.rfile.read(size).decode("utf-8"), keep_blank_values=True) if size else {}
        n = (form.get("question") or ["0"])[0]
        with self._cond:
            p = self.queue[0] if self.queue else None
            if p is None or str(p.n) != n:
                stale = True
            else:
                stale = False
                p.reply = reply_from_form(p.desc, form)
                self.queue.popleft()
                self.answered += 1
                self.last_answer = p.reply
        if stale:
            self._page(h, "human_waiting.html", status=409, notes=self.notes[-8:][::-1], answered=self.answered,
                       last_answer=f"question {n} was answered already or has timed out")
            return
        p.done.set()
        h.send_response(HTTPStatus.SEE_OTHER)
        h.send_header("Location", "/")
        h.send_header("Content-Length", "0")
        h.end_headers()

    def _context(self, p: Pending) -> dict[str, Any]:
        desc = p.desc
        layout = form_of(desc)
        blocks, k = [], 0
        for i, m in enumerate(p.messages):
            parts = []
            for part in m.parts:
                if isinstance(part, TextPart):
                    parts.append({"text": part.text})
                else:
                    k += 1
                    parts.append({"image": k, "caption": desc["images"][k - 1] if k - 1 < len(desc["images"]) else ""})
            blocks.append({"role": m.role, "parts": parts, "index": i + 1})
        images = []
        for k, img in enumerate(p.images, 1):
            marks = [dict(mk, left=100.0 * mk["x"] / max(1, img.width), top=100.0 * mk["y"] / max(1, img.height))
                     for mk in layout["marks"] if mk["image"] == k - 1]
            images.append({"k": k, "src": f"/q/{p.n}/img{k}.{'png' if img.mime == 'image/png' else 'jpg'}",
                           "width": img.width, "height": img.height, "marks": marks,
                           "caption": desc["images"][k - 1] if k - 1 < len(desc["images"]) else f"image {k}"})
        msgs = list(p.messages)
        reask = (msgs[-1].text if len(msgs) >= 3 and msgs[-2].role == "assistant" and msgs[-1].role == "user" else "")
        free = not layout["groups"] and not layout["inputs"]
        return {"q": p, "desc": desc, "kind": desc.get("kind", "free"), "layout": layout, "images": images,
                "blocks": blocks, "reask": reask, "free": free, "raw_field": RAW_FIELD,
                "progress": progress_from_messages(msgs), "notes": self.notes[-8:][::-1], "answered": self.answered,
                "reply_format": reply_format(desc)}


_SERVERS: dict[int, HumanServer] = {}
_REGISTRY_LOCK = threading.Lock()


def shared_server(port: int = 0) -> HumanServer:
    """The page for ``port`` in this process, started on first use; port 0 reuses any page already running."""
    with _REGISTRY_LOCK:
        if port == 0 and _SERVERS:
            return next(iter(_SERVERS.values()))
        if port in _SERVERS:
            return _SERVERS[port]
        server = HumanServer(port)
        _SERVERS[port or server.port] = server
        return server


# ------------------------------------------------------------------ the provider
class HumanVLM(BaseVLM):
    """``human`` / ``human:PORT`` — a person at a local web page is the model (see the module docstring)."""

    provider = "human"
    supports_json_schema = True  # the schema's option enums shape the page's buttons
    schema_note = "\n\nAnswer with the buttons and fields below; they fill in the output format above."
    free = True

    def __init__(self, port: int | str = 0, settings: VLMSettings | None = None, *, spec: str | None = None,
                 **kwargs: Any):
        if settings is None:
            kwargs.setdefault("timeout_s", DEFAULT_TIMEOUT_S)
        kwargs.pop("poll_s", None)
        try:
            port = int(port or 0)
        except ValueError:
            raise VLMSpecError(f"human takes a port number: human or human:PORT, got {port!r}") from None
        if not 0 <= port <= 65535:
            raise VLMSpecError(f"human: port {port} is not between 0 and 65535")
        super().__init__("person", settings, spec=spec or ("human" if not port else f"human:{port}"), **kwargs)
        self.port = port
        self.server = shared_server(port)

    @classmethod
    def from_spec(cls, arg: str, **settings: Any) -> HumanVLM:
        port, opts = split_options(arg.strip())  # "8765?timeout=600" or "?timeout=600"
        for k, v in opts.items():
            settings.setdefault(k, v)
        return cls(port.strip() or 0, **settings)

    @property
    def url(self) -> str:
        return self.server.url

    def __getstate__(self) -> dict[str, Any]:
        state = super().__getstate__()
        state.pop("server", None)  # a page belongs to its process; a copy elsewhere serves its own
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        super().__setstate__(state)
        self.server = shared_server(self.port)

    def notify(self, text: str) -> None:
        """Show a line of the episode's progress on the page (a step began, an action's outcome)."""
        self.server.notify(text)

    def _send(self, messages: Sequence[Message], *, json_schema: JsonSchema | None, temperature: float | None,
              max_tokens: int, question: Any = None) -> ProviderReply:
        desc = describe_request(messages, json_schema, question)
        images = [p for m in messages for p in m.parts if isinstance(p, ImagePart)]
        text = self.server.ask(desc, messages, images, float(self.settings.timeout_s))
        return ProviderReply(text=text, usage=None, raw={"page": self.server.url}, model=self.model)

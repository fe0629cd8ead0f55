"""Messages, replies, settings, the :class:`VLM` protocol and the shared client machinery.

A request is a list of :class:`Message` (role ``system``, ``user`` or
``assistant``), each a tuple of parts: :class:`TextPart` and
:class:`ImagePart`. An :class:`ImagePart` holds an image **already encoded**
(PNG by default, base64) together with its size and detail setting: encode
each camera image once per step (``vlm.encode_image(rgb)`` or
:meth:`ImagePart.from_image`) and put the same part into every message of
that step; no client re-encodes it.

Every client returns a :class:`VLMReply`: the text, the :class:`Usage`
(tokens from the provider, image tokens estimated where the provider gives
none), the latency, the model that answered and the provider's raw reply as
plain JSON data.

Defaults a researcher expects: temperature 0 (the paper ran GPT-4o at 0),
1024 output tokens, a 60 s timeout per request, five attempts with
exponential backoff (see :mod:`zsip.vlm.retry`), images capped at 1024 px on
the long side (640×480 camera frames pass unchanged), ``detail="auto"``.
``detail="low"`` also caps the encoded image at 512 px, so every provider
sees the same pixels.

API keys are read from environment variables only (each client names its
variable), passed straight to the SDK, and never logged, stored in a
cassette or put into an error message.
"""

from __future__ import annotations

import base64
import functools
import hashlib
import io
import logging
import os
import re
import threading
import time
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any, ClassVar, Literal, Protocol, Self, runtime_checkable

import numpy as np

from zsip.vlm import callstats, ratelimit
from zsip.vlm.errors import MissingAPIKey, VLMError, VLMSpecError
from zsip.vlm.retry import RetryPolicy, call_with_retries
from zsip.vlm.usage import PriceTable, Usage, UsageTracker, estimate_text_tokens, openai_image_tokens

log = logging.getLogger(__name__)

Role = Literal["system", "user", "assistant"]
DETAILS = ("auto", "low", "high")
FORMATS = ("png", "jpeg")


# ------------------------------------------------------------------ parts
@dataclass(frozen=True)
class TextPart:
    text: str


@dataclass(frozen=True)
class ImagePart:
    """An encoded image: base64 of PNG/JPEG bytes, its pixel size, and the detail hint.

    ``sha256`` is the digest of the encoded bytes; the record/replay cassette
    keys requests by it instead of the pixels.
    """

    data_b64: str = field(repr=False)
    mime: str
    width: int
    height: int
    detail: str = "auto"
    sha256: str = ""

    @classmethod
    def from_image(
        cls,
        image: Any,
        *,
        max_side: int = 1024,
        detail: str = "auto",
        fmt: str = "png",
        jpeg_quality: int = 90,
    ) -> ImagePart:
        """Encode once: a numpy array (H×W or H×W×3/4, uint8, or float in [0, 1]), a PIL image,
        a file path or encoded bytes. An :class:`ImagePart` is returned as it is."""
        return encode_image(image, max_side=max_side, detail=detail, fmt=fmt, jpeg_quality=jpeg_quality)

    @functools.cached_property
    def data(self) -> bytes:
        return base64.b64decode(self.data_b64)

    @functools.cached_property
    def data_url(self) -> str:
        return f"data:{self.mime};base64,{self.data_b64}"

    def to_pil(self):
        from PIL import Image

        img = Image.open(io.BytesIO(self.data))
        img.load()
        return img.convert("RGB")


Part = TextPart | ImagePart


def _to_pil(image: Any):
    from PIL import Image

    if isinstance(image, Image.Image):
        return image
    if isinstance(image, (str, Path)):
        p = Path(image)
        if not p.is_file():
            raise VLMError(f"image file {str(p)!r} does not exist")
        img = Image.open(p)
        img.load()
        return img
    if isinstance(image, (bytes, bytearray)):
        img = Image.open(io.BytesIO(bytes(image)))
        img.load()
        return img
    arr = np.asarray(image)
    if arr.dtype != np.uint8:
        if np.issubdtype(arr.dtype, np.floating) and arr.size and float(np.nanmax(arr)) <= 1.0:
            arr = np.clip(np.nan_to_num(arr) * 255.0 + 0.5, 0, 255).astype(np.uint8)
        else:
            arr = np.clip(arr, 0, 255).astype(np.uint8)
    if arr.ndim == 2 or (arr.ndim == 3 and arr.shape[2] in (3, 4)):
        return Image.fromarray(arr)
    raise VLMError(f"cannot encode an image of shape {arr.shape}; accepted: H×W, H×W×3 (RGB) or H×W×4 (RGBA)")


def encode_image(
    image: Any, *, max_side: int = 1024, detail: str = "auto", fmt: str = "png", jpeg_quality: int = 90
) -> ImagePart:
    """Encode ``image`` to a base64 PNG/JPEG :class:`ImagePart`, shrinking it to ``max_side`` on its long edge."""
    if isinstance(image, ImagePart):
        return image
    if detail not in DETAILS:
        raise VLMError(f"unknown image detail {detail!r}; accepted: {', '.join(DETAILS)}")
    fmt = fmt.lower().replace("jpg", "jpeg")
    if fmt not in FORMATS:
        raise VLMError(f"unknown image format {fmt!r}; accepted: png, jpeg")
    from PIL import Image

    img = _to_pil(image)
    img = img.convert("RGBA" if (fmt == "png" and img.mode in ("RGBA", "LA", "P")) else "RGB")
    side = min(max_side, 512) if detail == "low" else max_side
    if max(img.size) > side:
        s = side / max(img.size)
        img = img.resize((max(1, round(img.width * s)), max(1, round(img.height * s))), Image.Resampling.LANCZOS)
    buf = io.BytesIO()
    if fmt == "png":
        img.save(buf, format="PNG", optimize=False)
        mime = "image/png"
    else:
        img.convert("RGB").save(buf, format="JPEG", quality=int(jpeg_quality))
        mime = "image/jpeg"
    raw = buf.getvalue()
    return ImagePart(
        data_b64=base64.b64encode(raw).decode("ascii"),
        mime=mime,
        width=img.width,
        height=img.height,
        detail=detail,
        sha256=hashlib.sha256(raw).hexdigest(),
    )


# ------------------------------------------------------------------ messages
@dataclass(frozen=True)
class Message:
    """One turn of the conversation."""

    role: Role
    parts: tuple[Part, ...]

    def __post_init__(self):
        if self.role not in ("system", "user", "assistant"):
            raise VLMError(f"unknown message role {self.role!r}; accepted: system, user, assistant")

    @classmethod
    def make(cls, role: Role, *content: Any) -> Message:
        """A message from strings, parts and images (images are encoded here with the default settings)."""
        parts: list[Part] = []
        for c in content:
            if isinstance(c, (TextPart, ImagePart)):
                parts.append(c)
            elif isinstance(c, str):
                parts.append(TextPart(c))
            else:
                parts.append(encode_image(c))
        return cls(role, tuple(parts))

    @classmethod
    def user(cls, *content: Any) -> Message:
        return cls.make("user", *content)

    @classmethod
    def system(cls, text: str) -> Message:
        return cls("system", (TextPart(text),))

    @classmethod
    def assistant(cls, text: str) -> Message:
        return cls("assistant", (TextPart(text),))

    @property
    def text(self) -> str:
        return "\n".join(p.text for p in self.parts if isinstance(p, TextPart))

    @property
    def images(self) -> list[ImagePart]:
        return [p for p in self.parts if isinstance(p, ImagePart)]

    def map_parts(self, text: Callable[[TextPart], Any], image: Callable[[ImagePart], Any]) -> list[Any]:
        """Each part in order through ``text`` or ``image`` (a provider's content blocks); ``None`` results are left out."""
        out = (text(p) if isinstance(p, TextPart) else image(p) for p in self.parts)
        return [b for b in out if b is not None]


#: what a request may be: a bare prompt, one message or a sequence of them (see :func:`as_messages`)
Request = str | Message | Sequence[Message]


def split_system(messages: Sequence[Message]) -> tuple[str | None, list[Message]]:
    """(the system messages' text joined by blank lines, or ``None``; the other messages), for APIs that take it apart."""
    system = "\n\n".join(m.text for m in messages if m.role == "system") or None
    return system, [m for m in messages if m.role != "system"]


def as_messages(messages: str | Message | Iterable[Message]) -> list[Message]:
    """Accept a bare prompt string, one message or a sequence of them."""
    if isinstance(messages, str):
        return [Message.user(messages)]
    if isinstance(messages, Message):
        return [messages]
    out = list(messages)
    for m in out:
        if not isinstance(m, Message):
            raise VLMError(f"a request is a list of zsip.vlm.Message, got {type(m).__name__}")
    if not out:
        raise VLMError("a request needs at least one message")
    return out


@dataclass(frozen=True, eq=False)
class JsonSchema:
    """A JSON schema for native structured output (``name`` is the schema's / tool's name)."""

    name: str
    schema: dict[str, Any]
    description: str = ""

    @property
    def safe_name(self) -> str:
        """The name as a tool / response-format name: letters, digits, ``_`` and ``-``, at most 64 of them."""
        return re.sub(r"[^A-Za-z0-9_-]", "_", self.name)[:64] or "reply"


# ------------------------------------------------------------------ reply
@dataclass
class VLMReply:
    """What a call returns. ``latency_s`` is the successful request; ``wall_s`` includes retries."""

    text: str
    usage: Usage
    latency_s: float
    model: str
    provider: str
    raw: dict[str, Any] | None = None
    cost_usd: float | None = None
    attempts: int = 1
    wall_s: float = 0.0
    replayed: bool = False
    cached: bool = False  # served by the response cache (zsip.vlm.cache): no model was called

    def to_dict(self) -> dict[str, Any]:
        return {
            "text": self.text,
            "usage": self.usage.to_dict(),
            "latency_s": self.latency_s,
            "model": self.model,
            "provider": self.provider,
            "raw": self.raw,
            "cost_usd": self.cost_usd,
            "attempts": self.attempts,
            "wall_s": self.wall_s,
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> VLMReply:
        return cls(
            text=d["text"],
            usage=Usage.from_dict(d.get("usage", {})),
            latency_s=float(d.get("latency_s", 0.0)),
            model=d.get("model", ""),
            provider=d.get("provider", ""),
            raw=d.get("raw"),
            cost_usd=d.get("cost_usd"),
            attempts=int(d.get("attempts", 1)),
            wall_s=float(d.get("wall_s", 0.0)),
        )


@dataclass
class ProviderReply:
    """What a client's ``_send`` hands back; ``usage`` is ``None`` when the provider reported none."""

    text: str
    usage: Usage | None
    raw: dict[str, Any] | None
    model: str


# ------------------------------------------------------------------ settings
@dataclass
class VLMSettings:
    """Settings every client shares; provider-specific ones are keyword arguments of the client."""

    temperature: float | None = 0.0  # None: leave it to the provider's default
    max_tokens: int = 1024
    timeout_s: float = 60.0
    retry: RetryPolicy = field(default_factory=RetryPolicy)
    seed: int | None = None  # passed where the provider takes one (OpenAI, vLLM, Gemini)
    image_max_side: int = 1024
    image_detail: str = "auto"  # auto | low | high
    image_format: str = "png"  # png | jpeg
    prices: PriceTable | dict[str, Any] | str | Path | None = None  # a table, {model: (in, out)}, or a JSON file
    #: requests and tokens per minute this client keeps to, with every other user of its provider and key
    #: (a zsip.vlm.ratelimit.RateLimit, a mapping of its fields, or "RPM/TPM"); None: the process's setting,
    #: else the provider's published default (hosted providers on their own endpoint only)
    rate_limit: Any = None

    @classmethod
    def field_names(cls) -> set[str]:
        return {f.name for f in fields(cls)}


def split_settings(settings: VLMSettings | None, kwargs: dict[str, Any]) -> tuple[VLMSettings, dict[str, Any]]:
    """Apply the keyword arguments that are :class:`VLMSettings` fields; return the rest."""
    names = VLMSettings.field_names()
    common = {k: kwargs.pop(k) for k in list(kwargs) if k in names}
    base = settings or VLMSettings()
    return (replace(base, **common) if common else base), kwargs


# ------------------------------------------------------------------ protocol
@runtime_checkable
class Describable(Protocol):
    """What a request's ``question`` offers a provider that shows it to a reader (``files:``, ``human``).

    The model clients ignore it; the question types live above this layer
    (:mod:`zsip.agent.questions`), so a provider knows only this shape:
    ``describe()`` gives ``{"kind", "options": {field: [{"id", "meaning", "note"}]}, "schema", "images"}``
    (JSON-ready; ``images`` are the captions in message order).
    """

    kind: str

    def describe(self) -> dict[str, Any]: ...


@runtime_checkable
class VLM(Protocol):
    """A vision-language model: messages of text and images in, a :class:`VLMReply` out."""

    provider: str
    model: str
    spec: str
    settings: VLMSettings
    usage: UsageTracker
    supports_json_schema: bool

    def complete(self, messages: Request, *, json_schema: JsonSchema | None = None, temperature: float | None = None,
                 max_tokens: int | None = None, question: Any = None) -> VLMReply: ...

    def encode_image(self, image: Any) -> ImagePart: ...


def api_key_from_env(env_var: str, *alternatives: str, provider: str = "") -> str:
    """The key from the first set variable; :class:`MissingAPIKey` naming ``env_var`` otherwise."""
    for name in (env_var, *alternatives):
        val = os.environ.get(name, "").strip()
        if val:
            return val
    raise MissingAPIKey(env_var, provider=provider, alternatives=tuple(alternatives))


class BaseVLM(ABC):
    """Shared machinery: settings, retries, timing, usage filling and accounting, logging.

    A client implements :meth:`_send` (one request, SDK errors translated to
    :mod:`zsip.vlm.errors`) and, if the provider has a rule, :meth:`image_tokens`.
    """

    provider: ClassVar[str] = "base"
    supports_json_schema: bool = False
    #: what a prompt adds when this client is sent the reply's JSON schema (where the reader finds it); None: default
    schema_note: ClassVar[str | None] = None
    free: ClassVar[bool] = False  # tokens cost nothing (a local model)
    #: a provider's service whose published rate limits apply by default (zsip.vlm.ratelimit); any client
    #: keeps to its own ``rate_limit`` setting
    hosted: ClassVar[bool] = False
    #: what ``provider:ARG`` must give, e.g. ``"a model name: openai:MODEL, e.g. openai:gpt-4o"``;
    #: empty: :meth:`from_spec` passes ``ARG`` on as it is, even when empty
    spec_needs: ClassVar[str] = ""

    def __init__(self, model: str, settings: VLMSettings | None = None, *, spec: str | None = None, **kwargs: Any):
        settings, rest = split_settings(settings, dict(kwargs))
        if rest:
            raise VLMError(
                f"unknown setting(s) for {self.provider}: {', '.join(sorted(rest))}; "
                f"common settings: {', '.join(sorted(VLMSettings.field_names()))}"
            )
        self.model = model
        self.settings = settings
        self.spec = spec or f"{self.provider}:{model}"
        self.usage = UsageTracker(settings.prices, free=self.free)

    @classmethod
    def from_spec(cls, arg: str, **settings: Any) -> Self:
        """The client for ``provider:ARG`` (what :func:`~zsip.vlm.factory.make_vlm` calls)."""
        if not cls.spec_needs:
            return cls(arg, **settings)
        if not arg.strip():
            raise VLMSpecError(f"{cls.provider} needs {cls.spec_needs}")
        return cls(arg.strip(), **settings)

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.spec!r})"

    # -- the SDK client: built on first use, never pickled (it holds the key; a worker re-reads the environment)
    _sdk: Any = None

    def _make_sdk(self) -> Any:
        """The provider SDK's client; a client without an SDK (a local model, the oracle) has none."""
        return None

    @property
    def sdk(self) -> Any:
        if self._sdk is None:
            self._sdk = self._make_sdk()
        return self._sdk

    def __getstate__(self) -> dict[str, Any]:
        state = dict(self.__dict__)
        state.pop("_sdk", None)
        if "_lock" in state:
            state["_lock"] = None
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        if "_lock" in state:
            self._lock = threading.Lock()

    # -- images
    def encode_image(self, image: Any) -> ImagePart:
        s = self.settings
        return encode_image(image, max_side=s.image_max_side, detail=s.image_detail, fmt=s.image_format)

    def image_tokens(self, part: ImagePart) -> int:
        """Estimated input tokens of one image (OpenAI's tile rule unless the client knows better)."""
        return openai_image_tokens(part.width, part.height, part.detail)

    # -- the call
    def complete(self, messages: Request, *, json_schema: JsonSchema | None = None, temperature: float | None = None,
                 max_tokens: int | None = None, question: Any = None) -> VLMReply:
        """One request; ``question`` is the typed question the messages render (opaque here, see :class:`Describable`).

        Unset ``temperature`` and ``max_tokens`` come from the settings; :meth:`_complete` makes the call.
        """
        temp = self.settings.temperature if temperature is None else temperature
        return self._complete(as_messages(messages), json_schema=json_schema, temperature=temp,
                              max_tokens=max_tokens or self.settings.max_tokens, question=question)

    def _complete(
        self, msgs: list[Message], *, json_schema: JsonSchema | None, temperature: float | None, max_tokens: int,
        question: Any = None,
    ) -> VLMReply:
        """:meth:`_send` under the retry policy, timed, with its usage filled in and accounted."""
        n_images = sum(len(m.images) for m in msgs)
        log.debug(
            "%s: request of %d message(s), %d image(s), json_schema=%s",
            self.spec, len(msgs), n_images, json_schema.name if json_schema else None,
        )
        attempts = 0
        latency = 0.0
        limiter = self.rate_limiter()
        reserved = ""
        if limiter is not None:  # what the provider counts against the budget: the input and the output limit
            tokens = sum(estimate_text_tokens(m.text) for m in msgs) + sum(self.image_tokens(p) for m in msgs
                                                                           for p in m.images) + max_tokens

        def once() -> ProviderReply:
            nonlocal attempts, latency, reserved
            attempts += 1
            if limiter is not None:  # every attempt: the server counts retries too
                reserved = limiter.acquire(tokens)
            t = time.perf_counter()
            try:
                out = self._send(msgs, json_schema=json_schema, temperature=temperature, max_tokens=max_tokens,
                                 question=question)
            except VLMError as exc:  # before the retry policy logs it: a server may echo the key back
                scrub_secrets(exc, self._secrets())
                if limiter is not None and getattr(exc, "status", None) == 429:
                    limiter.rate_limited(getattr(exc, "retry_after", None))  # all users of the key back off
                raise
            latency = time.perf_counter() - t
            return out

        t0, c0 = time.perf_counter(), time.thread_time()
        try:
            got = call_with_retries(once, self.settings.retry, what=self.spec)
        except BaseException:
            wall = time.perf_counter() - t0
            callstats.note(attempts=attempts, model_wall_s=wall, model_wait_s=max(0.0, wall - time.thread_time() + c0))
            raise
        wall = time.perf_counter() - t0
        # the wait is what this thread did not compute: a model's latency, a rate-limit wait (a local model's or
        # the oracle's own reasoning is CPU, not wait)
        callstats.note(model_calls=1, attempts=attempts, model_wall_s=wall,
                       model_wait_s=max(0.0, wall - (time.thread_time() - c0)))
        usage = self._fill_usage(got.usage, msgs, got.text)
        if limiter is not None:
            limiter.settle(reserved, usage.total_tokens)
        model = got.model or self.model
        cost = self.usage.add(model, usage, latency)
        log.debug(
            "%s: reply of %d chars, %d in / %d out tokens%s, %.2f s, %d attempt(s)",
            self.spec, len(got.text), usage.input_tokens, usage.output_tokens,
            " (estimated)" if usage.estimated else "", latency, attempts,
        )
        return VLMReply(
            text=got.text, usage=usage, latency_s=latency, model=model, provider=self.provider,
            raw=got.raw, cost_usd=cost, attempts=attempts, wall_s=wall,
        )

    def rate_limiter(self) -> ratelimit.Limiter | None:
        """The limiter this client's requests wait for (:mod:`zsip.vlm.ratelimit`), or ``None``: no limit."""
        own = self.settings.rate_limit
        if own is None and not self.hosted:
            return None
        base_url = getattr(self, "base_url", None)
        limit = ratelimit.limit_for(self.provider, base_url, own)
        if limit is None:
            return None
        ident = self.__dict__.get("_rate_ident")
        if ident is None:
            try:
                key = self._key() if callable(getattr(self, "_key", None)) else ""
            except VLMError:
                key = ""
            ident = self._rate_ident = ratelimit.identity(self.provider, base_url, key)
        return ratelimit.Limiter(ident, limit)

    #: the environment variables that may hold this client's key (their values are scrubbed from errors)
    secret_envs: ClassVar[tuple[str, ...]] = ()

    def _secrets(self) -> list[str]:
        names = (getattr(self, "api_key_env", None), *self.secret_envs)
        return [v.strip() for v in (os.environ.get(n, "") for n in names if n) if v.strip()]

    def _fill_usage(self, usage: Usage | None, msgs: Sequence[Message], text: str) -> Usage:
        img = sum(self.image_tokens(p) for m in msgs for p in m.images)
        if usage is None:
            txt = sum(estimate_text_tokens(m.text) for m in msgs)
            return Usage(input_tokens=txt + img, output_tokens=estimate_text_tokens(text), image_tokens=img, estimated=True)
        if not usage.image_tokens and img:
            return replace(usage, image_tokens=img)
        return usage

    @abstractmethod
    def _send(
        self, messages: Sequence[Message], *, json_schema: JsonSchema | None, temperature: float | None, max_tokens: int,
        question: Any = None,
    ) -> ProviderReply:
        """One request to the provider (errors translated to zsip.vlm.errors); each client writes its own."""

    def close(self) -> None:
        """Release the client's connections (optional)."""

    def notify(self, text: str) -> None:
        """The episode's progress in a line (a step's outcome); a model ignores it, a reader's page shows it."""


def scrub_secrets(exc: BaseException, secrets: Iterable[str]) -> None:
    """Replace every secret in the error's message, ``raw`` and ``body`` by ``***``; drop a cause that holds one."""
    secrets = [s for s in secrets if s and len(s) >= 6]
    if not secrets:
        return

    def clean(v: Any) -> Any:
        if isinstance(v, str):
            for s in secrets:
                v = v.replace(s, "***")
        return v

    exc.args = tuple(clean(a) for a in exc.args)
    for attr in ("raw", "body"):
        if isinstance(getattr(exc, attr, None), str):
            setattr(exc, attr, clean(getattr(exc, attr)))
    cause = exc.__cause__ or exc.__context__
    if cause is not None and any(s in f"{cause!s} {cause!r} {getattr(cause, 'body', '')}" for s in secrets):
        exc.__cause__ = None
        exc.__suppress_context__ = True


def check_base_url(url: str | None, *, key_env: str, provider: str) -> None:
    """Refuse credentials inside a base URL: keys come from environment variables only."""
    if not url:
        return
    from urllib.parse import parse_qs, urlsplit

    parts = urlsplit(url)
    if parts.scheme not in ("http", "https") or not parts.netloc:
        raise VLMError(f"{provider}: base URL {parts.scheme + '://' + parts.netloc if parts.netloc else '(malformed)'}"
                       " must be an http(s) URL such as http://localhost:8000/v1", provider=provider)
    query_keys = {k.lower() for k in parse_qs(parts.query)}
    if parts.username or parts.password or query_keys & {"key", "api_key", "apikey", "token", "access_token"}:
        raise VLMError(
            f"{provider}: the base URL holds credentials; put the key in the environment variable {key_env} instead",
            provider=provider,
        )


def exception_chain_names(exc: BaseException) -> set[str]:
    """Class names in the MRO of ``exc`` and of its causes (to classify transport errors without importing httpx)."""
    names: set[str] = set()
    seen = 0
    e: BaseException | None = exc
    while e is not None and seen < 8:
        names.update(c.__name__ for c in type(e).__mro__)
        e = e.__cause__ or e.__context__
        seen += 1
    return names

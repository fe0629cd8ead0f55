"""One factory from a VLM string: ``make_vlm("openai:gpt-4o")``.

Accepted forms (``PROVIDERS`` is the one table; adding a provider is one
file plus one row here, or a call to :func:`register_provider`):

=====================================  ==================================================
``oracle``                              the simulator's scripted reasoner (an entry point of the package: zsip.oracle)
``openai:MODEL``                        OpenAI (``OPENAI_API_KEY``)
``openai-compatible:MODEL@BASE_URL``    vLLM, SGLang, Ollama, LM Studio, llama.cpp server
``anthropic:MODEL``                     Anthropic (``ANTHROPIC_API_KEY``)
``gemini:MODEL``                        Google Gemini (``GEMINI_API_KEY`` or ``GOOGLE_API_KEY``)
``hf:PATH_OR_ID``                       a local ``transformers`` image-text-to-text model
``replay:FILE``                         replies from a recorded cassette
``files:DIR``                           a reader of files answers each request folder (``?timeout=SECONDS``)
``human`` / ``human:PORT``              a person answers on a local web page (``?timeout=SECONDS``)
=====================================  ==================================================

The provider name is what comes before the first ``:``; the rest (which may
hold more colons, as Ollama model tags do) goes to the provider. Keyword
arguments are the :class:`~zsip.vlm.base.VLMSettings` fields (``temperature``,
``max_tokens``, ``timeout_s``, ``retry``, ``image_max_side``, ``image_detail``,
``prices``, …) and the provider's own (``base_url``, ``api_key_env``,
``structured``, ``device``, …). ``record=PATH`` wraps the client in a
:class:`~zsip.vlm.replay.RecordingVLM`; ``cache=WHERE`` in a :class:`~zsip.vlm.cache.CachedVLM`.

A row's constructor is ``"module:attr"`` (imported only when used, so no SDK
is imported before it is needed) or a callable; it is called as
``ctor(arg, spec=SPEC, **settings)``, using ``ctor.from_spec`` when it has one.
"""

from __future__ import annotations

import importlib
import importlib.metadata
import threading
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from zsip.vlm.base import VLM
from zsip.vlm.errors import VLMError, VLMSpecError


@dataclass(frozen=True)
class ProviderInfo:
    """One row of the table: the name, the accepted form, the constructor, and a line of help."""

    name: str
    form: str
    constructor: str | Callable[..., Any]
    help: str = ""
    needs_arg: bool = True
    #: said when the constructor's module does not exist (a provider that registers itself later)
    unavailable: str = ""


PROVIDERS: dict[str, ProviderInfo] = {
    "openai": ProviderInfo("openai", "openai:MODEL", "zsip.vlm.openai_client:OpenAIVLM", "OpenAI (OPENAI_API_KEY)"),
    "openai-compatible": ProviderInfo(
        "openai-compatible", "openai-compatible:MODEL@BASE_URL", "zsip.vlm.openai_client:OpenAICompatibleVLM",
        "vLLM, SGLang, Ollama, LM Studio, llama.cpp server",
    ),
    "anthropic": ProviderInfo("anthropic", "anthropic:MODEL", "zsip.vlm.anthropic_client:AnthropicVLM", "Anthropic (ANTHROPIC_API_KEY)"),
    "gemini": ProviderInfo("gemini", "gemini:MODEL", "zsip.vlm.gemini_client:GeminiVLM", "Google Gemini (GEMINI_API_KEY)"),
    "hf": ProviderInfo("hf", "hf:PATH_OR_ID", "zsip.vlm.hf_client:HFVLM", "local transformers model"),
    "replay": ProviderInfo("replay", "replay:FILE", "zsip.vlm.replay:ReplayVLM", "replies from a recorded cassette"),
    "files": ProviderInfo("files", "files:DIR", "zsip.vlm.files_client:FilesVLM",
                          "a reader answers each request folder DIR/NNN/ (reply.txt)"),
    "human": ProviderInfo("human", "human", "zsip.vlm.human:HumanVLM",
                          "a person answers on a local web page (human or human:PORT, on 127.0.0.1)", needs_arg=False),
}


#: entry-point group through which an installed package adds providers (zsip's own oracle is one)
ENTRY_POINT_GROUP = "zsip.vlm"


def _load_entry_points() -> None:
    """Add the providers that installed packages declare (``[project.entry-points."zsip.vlm"]``), once.

    Thread-safe: episodes in flight on several threads make their first VLM at the same moment, and none
    may look a provider up before the table is complete.
    """
    global _ENTRY_POINTS_LOADED
    if _ENTRY_POINTS_LOADED:
        return
    with _ENTRY_POINTS_LOCK:
        if _ENTRY_POINTS_LOADED:
            return
        for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP):
            if ep.name not in PROVIDERS:
                PROVIDERS[ep.name] = ProviderInfo(ep.name, ep.name, ep.value, f"registered by an installed package "
                                                  f"({ep.value})", needs_arg=False)
        _ENTRY_POINTS_LOADED = True


_ENTRY_POINTS_LOADED = False
_ENTRY_POINTS_LOCK = threading.Lock()


def accepted_forms() -> list[str]:
    _load_entry_points()
    return [p.form for p in PROVIDERS.values()]


def _forms_text() -> str:
    return "accepted forms: " + ", ".join(accepted_forms())


def register_provider(
    name: str,
    constructor: str | Callable[..., Any],
    *,
    form: str | None = None,
    help: str = "",
    needs_arg: bool | None = None,
) -> None:
    """Add or replace a provider (``register_provider("oracle", OracleVLM)``).

    ``constructor`` is called as ``constructor(arg, spec=SPEC, **settings)``
    (or its ``from_spec``); ``arg`` is what follows ``NAME:`` (``""`` if nothing).
    """
    key = name.strip().lower()
    if not key or ":" in key:
        raise VLMSpecError(f"a provider name is a non-empty word without ':', got {name!r}")
    old = PROVIDERS.get(key)
    PROVIDERS[key] = ProviderInfo(
        name=key,
        form=form or (old.form if old else f"{key}:ARG"),
        constructor=constructor,
        help=help or (old.help if old else ""),
        needs_arg=needs_arg if needs_arg is not None else (old.needs_arg if old else False),
    )


def parse_spec(spec: str) -> tuple[ProviderInfo, str]:
    """(provider row, argument) of a VLM string; :class:`VLMSpecError` naming the accepted forms."""
    if not isinstance(spec, str) or not spec.strip():
        raise VLMSpecError(f"a VLM string is needed, got {spec!r}; {_forms_text()}")
    s = spec.strip()
    name, _, arg = s.partition(":")
    key = name.strip().lower()
    _load_entry_points()
    info = PROVIDERS.get(key)
    if info is None:
        raise VLMSpecError(f"unknown VLM provider {name!r} in {spec!r}; {_forms_text()}")
    if info.needs_arg and not arg.strip():
        raise VLMSpecError(f"malformed VLM string {spec!r}: expected {info.form}; {_forms_text()}")
    return info, arg


def _resolve(info: ProviderInfo) -> Callable[..., Any]:
    ctor = info.constructor
    if callable(ctor):
        return ctor
    module, _, attr = ctor.partition(":")
    try:
        mod = importlib.import_module(module)
    except ModuleNotFoundError as exc:
        if exc.name and (module == exc.name or module.startswith(exc.name + ".")):
            raise VLMSpecError(
                info.unavailable or f"the {info.name!r} VLM provider's module {module!r} is missing; {_forms_text()}"
            ) from exc
        raise
    try:
        return getattr(mod, attr)
    except AttributeError as exc:
        raise VLMError(f"{module!r} defines no {attr!r} for the {info.name!r} VLM provider") from exc


def make_vlm(spec: str | VLM, *, record: str | Path | None = None, cache: str | Path | None = None,
             **settings: Any) -> VLM:
    """A VLM client from its string (see the module docstring); ``record=PATH`` records every call;
    ``cache=WHERE`` answers a request asked before from the response cache there (:mod:`zsip.vlm.cache`)."""
    if not isinstance(spec, str):
        if isinstance(spec, VLM):
            vlm = spec
        else:
            raise VLMSpecError(f"a VLM string is needed, got {type(spec).__name__}; {_forms_text()}")
    else:
        info, arg = parse_spec(spec)
        ctor = _resolve(info)
        build = getattr(ctor, "from_spec", ctor)
        try:
            vlm = build(arg, spec=spec.strip(), **settings)
        except VLMSpecError as exc:
            if "accepted forms" in str(exc):
                raise
            raise VLMSpecError(f"{exc} (in {spec!r}); {_forms_text()}") from exc
    if record is not None:
        from zsip.vlm.replay import RecordingVLM

        vlm = RecordingVLM(vlm, record)
    if cache is not None:
        from zsip.vlm.cache import with_cache

        vlm = with_cache(vlm, cache)
    return vlm

"""OpenAI and every OpenAI-compatible server, through the official ``openai`` SDK (Chat Completions).

* ``openai:MODEL`` — api.openai.com; the key comes from ``OPENAI_API_KEY``.
* ``openai-compatible:MODEL@BASE_URL`` — vLLM, SGLang, Ollama, LM Studio,
  llama.cpp server, or any other server with ``/v1/chat/completions``
  (``BASE_URL`` ends in ``/v1``, e.g. ``http://localhost:8000/v1``; Ollama is
  ``http://localhost:11434/v1``). A key is optional: it is read from
  ``OPENAI_COMPATIBLE_API_KEY`` if set (or the variable named by
  ``api_key_env=``), otherwise the placeholder ``"EMPTY"`` is sent, as vLLM
  expects.

Native structured output (``structured=``):

* ``"json_schema"`` (default) — ``response_format={"type": "json_schema", ...}``;
  OpenAI, vLLM, SGLang, LM Studio, llama.cpp server and Ollama accept it.
* ``"guided_json"`` — vLLM's older ``extra_body={"guided_json": schema}``.
* ``"json_object"`` — JSON mode only (the schema is not sent).
* ``"none"`` — plain text; the tolerant parser reads the reply.

Images go as ``data:`` URLs with the part's ``detail``. OpenAI takes
``max_completion_tokens``; compatible servers get ``max_tokens``, which they
all understand. The SDK's own retries are off; :mod:`zsip.vlm.retry` retries.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from typing import Any

from zsip.extras import require
from zsip.vlm.base import ImagePart, JsonSchema, Message, ProviderReply, VLMSettings
from zsip.vlm.errors import VLMError, VLMSpecError
from zsip.vlm.hosted import HostedVLM, translate_sdk_error  # noqa: F401  (translate_sdk_error: its home before hosted.py)
from zsip.vlm.usage import Usage

STRUCTURED_MODES = ("json_schema", "guided_json", "json_object", "none")


def to_openai_messages(messages: Sequence[Message]) -> list[dict[str, Any]]:
    """Our messages as Chat Completions messages (text-only system/assistant turns as plain strings)."""
    out: list[dict[str, Any]] = []
    for m in messages:
        if m.role != "user" and not m.images:
            out.append({"role": m.role, "content": m.text})
            continue
        content = m.map_parts(
            text=lambda p: {"type": "text", "text": p.text},
            image=lambda p: {"type": "image_url", "image_url": _image_url(p)},
        )
        out.append({"role": m.role, "content": content})
    return out


def _image_url(p: ImagePart) -> dict[str, Any]:
    url: dict[str, Any] = {"url": p.data_url}
    if p.detail != "auto":
        url["detail"] = p.detail
    return url


class OpenAIVLM(HostedVLM):
    """``openai:MODEL`` through the ``openai`` SDK."""

    provider = "openai"
    sdk_module = "openai"
    key_env = "OPENAI_API_KEY"
    key_required = True
    max_tokens_param = "max_completion_tokens"
    spec_needs = "a model name: openai:MODEL, e.g. openai:gpt-4o"

    def __init__(
        self, model: str, settings: VLMSettings | None = None, *, structured: str = "json_schema",
        extra_body: dict[str, Any] | None = None, **kwargs: Any,
    ):
        """``base_url``, ``api_key_env`` and ``spec`` as for every :class:`~zsip.vlm.hosted.HostedVLM`."""
        self.extra_body = dict(extra_body or {})
        super().__init__(model, settings, structured=structured, **kwargs)

    def _set_structured(self, structured: str) -> None:
        if structured not in STRUCTURED_MODES:
            raise VLMError(f"unknown structured mode {structured!r}; accepted: {', '.join(STRUCTURED_MODES)}")
        self.structured = structured
        self.supports_json_schema = structured != "none"

    def _key(self) -> str:
        try:
            return super()._key()
        except VLMError:
            if self.key_required:
                raise
            return "EMPTY"

    def _make_sdk(self) -> Any:
        openai = require("openai")
        return openai.OpenAI(
            api_key=self._key(), base_url=self.base_url, timeout=self.settings.timeout_s, max_retries=0
        )

    def _send(
        self, messages: Sequence[Message], *, json_schema: JsonSchema | None, temperature: float | None, max_tokens: int,
        question: Any = None,
    ) -> ProviderReply:
        kwargs: dict[str, Any] = {
            "model": self.model,
            "messages": to_openai_messages(messages),
            self.max_tokens_param: max_tokens,
        }
        if temperature is not None:
            kwargs["temperature"] = temperature
        if self.settings.seed is not None:
            kwargs["seed"] = self.settings.seed
        extra = dict(self.extra_body)
        if json_schema is not None:
            if self.structured == "json_schema":
                kwargs["response_format"] = {
                    "type": "json_schema",
                    "json_schema": {"name": json_schema.safe_name, "schema": json_schema.schema, "strict": False},
                }
            elif self.structured == "guided_json":
                extra["guided_json"] = json_schema.schema
            elif self.structured == "json_object":
                kwargs["response_format"] = {"type": "json_object"}
        if extra:
            kwargs["extra_body"] = extra
        completion = self._request(self.sdk.chat.completions.create, **kwargs)
        if not completion.choices:
            raise VLMError(f"{self.provider}: the reply had no choices", provider=self.provider)
        msg = completion.choices[0].message
        text = msg.content or ""
        u = completion.usage
        usage = None
        if u is not None and (u.prompt_tokens or u.completion_tokens):
            usage = Usage(input_tokens=int(u.prompt_tokens or 0), output_tokens=int(u.completion_tokens or 0))
        return ProviderReply(text=text, usage=usage, raw=completion.model_dump(mode="json"), model=completion.model or self.model)


_MODEL_AT_URL = re.compile(r"^(?P<model>.+?)@(?P<url>https?://\S+)$")


class OpenAICompatibleVLM(OpenAIVLM):
    """``openai-compatible:MODEL@BASE_URL``: vLLM, SGLang, Ollama, LM Studio, llama.cpp server."""

    provider = "openai-compatible"
    key_env = "OPENAI_COMPATIBLE_API_KEY"
    key_required = False
    max_tokens_param = "max_tokens"

    def __init__(self, model: str, settings: VLMSettings | None = None, *, base_url: str | None = None, **kwargs: Any):
        if not base_url:
            raise VLMSpecError(
                "openai-compatible needs a base URL: openai-compatible:MODEL@BASE_URL, "
                "e.g. openai-compatible:Qwen/Qwen2.5-VL-7B-Instruct@http://localhost:8000/v1"
            )
        super().__init__(model, settings, base_url=base_url, **kwargs)

    @classmethod
    def from_spec(cls, arg: str, **settings: Any) -> OpenAICompatibleVLM:
        m = _MODEL_AT_URL.match(arg.strip())
        if m:
            return cls(m.group("model"), base_url=m.group("url"), **settings)
        if arg.strip() and settings.get("base_url"):
            return cls(arg.strip(), **settings)
        raise VLMSpecError(
            f"openai-compatible needs MODEL@BASE_URL with an http(s) URL, got {arg!r}; "
            "e.g. openai-compatible:qwen2.5vl:7b@http://localhost:11434/v1"
        )

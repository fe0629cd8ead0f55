"""``gemini:MODEL`` through the official ``google-genai`` SDK (Gemini Developer API).

The key comes from ``GEMINI_API_KEY`` (or ``GOOGLE_API_KEY``; ``api_key_env=``
names another); ``base_url=`` points the SDK elsewhere (``HttpOptions.base_url``).
System messages become ``system_instruction``; assistant turns are the
``model`` role. Native structured output is the response schema
(``response_mime_type="application/json"`` with ``response_json_schema``).
The SDK's retries are off (``HttpRetryOptions(attempts=1)``); the timeout is
``HttpOptions.timeout`` (milliseconds). Image tokens are estimated with
Google's rule (258 per image up to 384 px, else per 768-px tile).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from zsip.extras import require
from zsip.vlm.base import ImagePart, JsonSchema, Message, ProviderReply, exception_chain_names, split_system
from zsip.vlm.errors import VLMError
from zsip.vlm.hosted import HostedVLM, connection_error, http_error, timeout_error
from zsip.vlm.retry import parse_retry_after
from zsip.vlm.usage import Usage, gemini_image_tokens

_TIMEOUT_NAMES = {"TimeoutException", "ReadTimeout", "ConnectTimeout", "WriteTimeout", "PoolTimeout", "TimeoutError"}
_CONNECT_NAMES = {"ConnectError", "NetworkError", "TransportError", "RemoteProtocolError", "ConnectionError"}


def _genai() -> tuple[Any, Any, Any]:
    """``google.genai`` and its ``types`` and ``errors`` modules (MissingDependencyError naming the extra)."""
    genai = require("google.genai")
    from google.genai import errors, types

    return genai, types, errors


class GeminiVLM(HostedVLM):
    """Gemini models through ``google.genai``."""

    provider = "gemini"
    sdk_module = "google.genai"
    key_env = "GEMINI_API_KEY"
    key_alternatives = ("GOOGLE_API_KEY",)
    secret_envs = ("GEMINI_API_KEY", "GOOGLE_API_KEY")
    spec_needs = "a model name: gemini:MODEL, e.g. gemini:gemini-2.0-flash"

    def _make_sdk(self) -> Any:
        genai, types, _ = _genai()
        opts = types.HttpOptions(
            base_url=self.base_url,
            timeout=max(1, int(self.settings.timeout_s * 1000)),
            retry_options=types.HttpRetryOptions(attempts=1),
        )
        return genai.Client(api_key=self._key(), vertexai=False, http_options=opts)

    def image_tokens(self, part: ImagePart) -> int:
        return gemini_image_tokens(part.width, part.height, part.detail)

    def _contents(self, messages: Sequence[Message]) -> tuple[str | None, list[Any]]:
        _, types, _ = _genai()
        system, turns = split_system(messages)
        contents: list[Any] = []
        for m in turns:
            parts = m.map_parts(
                text=lambda p: types.Part(text=p.text) if p.text else None,
                image=lambda p: types.Part.from_bytes(data=p.data, mime_type=p.mime),
            )
            if parts:
                contents.append(types.Content(role="model" if m.role == "assistant" else "user", parts=parts))
        return system, contents

    def _send(
        self, messages: Sequence[Message], *, json_schema: JsonSchema | None, temperature: float | None, max_tokens: int,
        question: Any = None,
    ) -> ProviderReply:
        _, types, _ = _genai()
        system, contents = self._contents(messages)
        cfg: dict[str, Any] = {"max_output_tokens": max_tokens}
        if system:
            cfg["system_instruction"] = system
        if temperature is not None:
            cfg["temperature"] = temperature
        if self.settings.seed is not None:
            cfg["seed"] = self.settings.seed
        if json_schema is not None:
            cfg["response_mime_type"] = "application/json"
            cfg["response_json_schema"] = json_schema.schema
        resp = self._request(
            self.sdk.models.generate_content, model=self.model, contents=contents, config=types.GenerateContentConfig(**cfg)
        )
        text = ""
        cands = resp.candidates or []
        if cands and cands[0].content and cands[0].content.parts:
            text = "".join(p.text for p in cands[0].content.parts if getattr(p, "text", None) and not getattr(p, "thought", False))
        um = resp.usage_metadata
        usage = None
        if um is not None and (um.prompt_token_count or um.candidates_token_count):
            out = int(um.candidates_token_count or 0) + int(getattr(um, "thoughts_token_count", 0) or 0)
            usage = Usage(input_tokens=int(um.prompt_token_count or 0), output_tokens=out)
        if not cands:
            raise VLMError(f"{self.provider}: the reply had no candidates ({resp.prompt_feedback})", provider=self.provider)
        return ProviderReply(
            text=text, usage=usage, raw=resp.model_dump(mode="json", exclude_none=True),
            model=getattr(resp, "model_version", None) or self.model,
        )

    def _translate_error(self, exc: Exception) -> VLMError | None:
        _, _, genai_errors = _genai()
        if isinstance(exc, genai_errors.APIError):
            headers = getattr(getattr(exc, "response", None), "headers", None)
            return http_error(self.provider, int(exc.code or 0), exc.message or exc.status, key_hint=self.api_key_env,
                              retry_after=parse_retry_after(headers), body=str(exc.details)[:2000])
        names = exception_chain_names(exc)
        if names & _TIMEOUT_NAMES:
            return timeout_error(self.provider, self.settings.timeout_s)
        if names & _CONNECT_NAMES:
            return connection_error(self.provider, exc)
        return None

"""``anthropic:MODEL`` through the official ``anthropic`` SDK (Messages API).

The key comes from ``ANTHROPIC_API_KEY`` (or the variable named by
``api_key_env=``); ``base_url=`` points the SDK elsewhere (a proxy, a gateway,
a test server). System messages become the ``system`` parameter; consecutive
turns of one role are merged, since the API wants them alternating.

Native structured output is forced tool use: the schema is the input schema of
one tool that the model must call, and the tool call's input, as JSON, is the
reply text. Temperature goes as the ``temperature`` argument where the SDK has
one and in the request body otherwise (recent SDKs dropped the argument; the
API of the models the paper compared takes it); ``temperature=None`` in the
settings leaves it out. Image tokens are estimated with Anthropic's published rule
(width × height / 750) since the API reports only the total.
"""

from __future__ import annotations

import inspect
import json
from collections.abc import Sequence
from typing import Any

from zsip.extras import require
from zsip.vlm.base import ImagePart, JsonSchema, Message, ProviderReply, split_system
from zsip.vlm.hosted import HostedVLM
from zsip.vlm.usage import Usage, anthropic_image_tokens


def to_anthropic(messages: Sequence[Message]) -> tuple[str | None, list[dict[str, Any]]]:
    """(system text, alternating user/assistant messages of content blocks)."""
    system, turns = split_system(messages)
    out: list[dict[str, Any]] = []
    for m in turns:
        blocks = m.map_parts(
            text=lambda p: {"type": "text", "text": p.text} if p.text else None,
            image=lambda p: {"type": "image", "source": {"type": "base64", "media_type": p.mime, "data": p.data_b64}},
        ) or [{"type": "text", "text": "(empty)"}]
        if out and out[-1]["role"] == m.role:
            out[-1]["content"].extend(blocks)
        else:
            out.append({"role": m.role, "content": blocks})
    if out and out[0]["role"] != "user":
        out.insert(0, {"role": "user", "content": [{"type": "text", "text": "(start)"}]})
    return system, out


class AnthropicVLM(HostedVLM):
    """Claude models through the ``anthropic`` SDK."""

    provider = "anthropic"
    sdk_module = "anthropic"
    key_env = "ANTHROPIC_API_KEY"
    spec_needs = "a model name: anthropic:MODEL, e.g. anthropic:claude-3-5-sonnet-20241022"

    def _make_sdk(self) -> Any:
        anthropic = require("anthropic")
        return anthropic.Anthropic(api_key=self._key(), base_url=self.base_url, timeout=self.settings.timeout_s, max_retries=0)

    def _sdk_takes_temperature(self) -> bool:
        if self._takes_temperature is None:
            try:
                params = inspect.signature(self.sdk.messages.create).parameters
                self._takes_temperature = "temperature" in params
            except (TypeError, ValueError):
                self._takes_temperature = False
        return self._takes_temperature

    _takes_temperature: bool | None = None

    def image_tokens(self, part: ImagePart) -> int:
        return anthropic_image_tokens(part.width, part.height, part.detail)

    def _send(
        self, messages: Sequence[Message], *, json_schema: JsonSchema | None, temperature: float | None, max_tokens: int,
        question: Any = None,
    ) -> ProviderReply:
        system, msgs = to_anthropic(messages)
        kwargs: dict[str, Any] = {"model": self.model, "messages": msgs, "max_tokens": max_tokens}
        if system:
            kwargs["system"] = system
        if temperature is not None:
            if self._sdk_takes_temperature():
                kwargs["temperature"] = temperature
            else:  # newer SDKs dropped the parameter; the Messages API of Claude 3.x/4 models still takes it
                kwargs["extra_body"] = {"temperature": temperature}
        tool_name = None
        if json_schema is not None:
            tool_name = json_schema.safe_name
            kwargs["tools"] = [
                {
                    "name": tool_name,
                    "description": json_schema.description or f"Give the reply as a {json_schema.name}.",
                    "input_schema": json_schema.schema,
                }
            ]
            kwargs["tool_choice"] = {"type": "tool", "name": tool_name}
        msg = self._request(self.sdk.messages.create, **kwargs)
        text = ""
        blocks = list(msg.content or [])
        if tool_name is not None:
            for b in blocks:
                if getattr(b, "type", None) == "tool_use":
                    text = json.dumps(b.input, ensure_ascii=False)
                    break
        if not text:
            text = "".join(getattr(b, "text", "") for b in blocks if getattr(b, "type", None) == "text")
        u = msg.usage
        usage = None
        if u is not None:
            inp = int(u.input_tokens or 0) + int(getattr(u, "cache_creation_input_tokens", 0) or 0)
            inp += int(getattr(u, "cache_read_input_tokens", 0) or 0)
            usage = Usage(input_tokens=inp, output_tokens=int(u.output_tokens or 0))
        return ProviderReply(text=text, usage=usage, raw=msg.model_dump(mode="json"), model=msg.model or self.model)

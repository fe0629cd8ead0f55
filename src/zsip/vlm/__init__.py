"""The VLM layer: one protocol, a client per provider, structured replies, retries, usage and cost.

Quick use::

    from zsip.vlm import make_vlm, Message, call_structured
    vlm = make_vlm("openai:gpt-4o")                      # temperature 0 by default
    img = vlm.encode_image(rgb)                          # once per step; reuse the part
    reply = vlm.complete([Message.system(SYSTEM), Message.user(prompt, img)])
    reply.text, reply.usage, reply.latency_s
    value = call_structured(vlm, msgs, MyReply, valid_options={"action": ["P1→D1", "P2→D2"]})
    vlm.usage.totals().cost_usd

Nothing here imports a provider SDK, torch or transformers until a client
that needs it is made; a missing one raises
:class:`~zsip.errors.MissingDependencyError` naming the extra
(``pip install 'zsip[vlm]'``, ``'zsip[hf]'``).
"""

from zsip.vlm.base import (
    VLM,
    BaseVLM,
    ImagePart,
    JsonSchema,
    Message,
    Part,
    ProviderReply,
    TextPart,
    VLMReply,
    VLMSettings,
    encode_image,
)
from zsip.vlm.cache import CachedVLM, ResponseCache
from zsip.vlm.errors import (
    MissingAPIKey,
    ReplayMiss,
    VLMConnectionError,
    VLMError,
    VLMHTTPError,
    VLMParseError,
    VLMSpecError,
    VLMTimeout,
)
from zsip.vlm.factory import PROVIDERS, accepted_forms, make_vlm, parse_spec, register_provider
from zsip.vlm.ratelimit import PUBLISHED_LIMITS, RateLimit
from zsip.vlm.replay import RecordingVLM, ReplayVLM
from zsip.vlm.retry import RetryPolicy
from zsip.vlm.structured import (
    StructuredResult,
    call_structured,
    call_structured_result,
    parse_field_lines,
    parse_reply,
    strip_thinking,
)
from zsip.vlm.usage import DEFAULT_PRICES, Price, PriceTable, Usage, UsageTotals, UsageTracker

__all__ = [
    "DEFAULT_PRICES",
    "PROVIDERS",
    "PUBLISHED_LIMITS",
    "VLM",
    "BaseVLM",
    "CachedVLM",
    "ImagePart",
    "JsonSchema",
    "Message",
    "MissingAPIKey",
    "Part",
    "Price",
    "PriceTable",
    "ProviderReply",
    "RateLimit",
    "RecordingVLM",
    "ReplayMiss",
    "ReplayVLM",
    "ResponseCache",
    "RetryPolicy",
    "StructuredResult",
    "TextPart",
    "Usage",
    "UsageTotals",
    "UsageTracker",
    "VLMConnectionError",
    "VLMError",
    "VLMHTTPError",
    "VLMParseError",
    "VLMReply",
    "VLMSettings",
    "VLMSpecError",
    "VLMTimeout",
    "accepted_forms",
    "call_structured",
    "call_structured_result",
    "encode_image",
    "make_vlm",
    "parse_field_lines",
    "parse_reply",
    "parse_spec",
    "register_provider",
    "strip_thinking",
]

"""What the clients of hosted providers share (OpenAI and compatible servers, Anthropic, Gemini).

:class:`HostedVLM` reads the key from an environment variable (failing at
construction, naming the variable), refuses credentials in a base URL
(:func:`~zsip.vlm.base.check_base_url`), builds the SDK client once with its
own retries off, runs each request through :meth:`HostedVLM._request` so that
SDK errors come out as :mod:`zsip.vlm.errors`, and closes the SDK client.
A subclass names ``sdk_module`` (what :func:`~zsip.extras.require` loads) and
``key_env``, and writes ``_make_sdk`` and ``_send``.

:func:`translate_sdk_error` maps the ``openai`` and ``anthropic`` SDKs'
exceptions (both SDKs share the class names); :func:`timeout_error`,
:func:`connection_error` and :func:`http_error` word the errors the same way
for every provider.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, ClassVar, TypeVar

from zsip.extras import require
from zsip.vlm.base import BaseVLM, VLMSettings, api_key_from_env, check_base_url
from zsip.vlm.errors import VLMConnectionError, VLMError, VLMHTTPError, VLMTimeout
from zsip.vlm.retry import parse_retry_after

T = TypeVar("T")


def timeout_error(provider: str, timeout_s: float) -> VLMTimeout:
    return VLMTimeout(f"{provider}: no reply within {timeout_s:g} s", provider=provider)


def connection_error(provider: str, exc: BaseException) -> VLMConnectionError:
    return VLMConnectionError(f"{provider}: cannot reach the server ({type(exc).__name__}: {exc})", provider=provider)


def http_error(
    provider: str, status: int, detail: Any, *, key_hint: str = "", retry_after: float | None = None, body: str | None = None
) -> VLMHTTPError:
    """An error status from the server; 401 and 403 name the key's variable (``key_hint``)."""
    hint = f" (check {key_hint})" if status in (401, 403) and key_hint else ""
    return VLMHTTPError(
        f"{provider}: HTTP {status} from the server: {detail}{hint}",
        status=status, retry_after=retry_after, body=body, provider=provider,
    )


def translate_sdk_error(exc: BaseException, sdk: Any, *, provider: str, timeout_s: float, key_hint: str = "") -> VLMError | None:
    """An ``openai``/``anthropic`` SDK exception as our typed error (both SDKs share the class names)."""
    if isinstance(exc, sdk.APITimeoutError):
        return timeout_error(provider, timeout_s)
    if isinstance(exc, sdk.APIConnectionError):
        return connection_error(provider, exc)
    if isinstance(exc, sdk.APIStatusError):
        status = int(exc.status_code)
        try:
            body = exc.response.text[:2000]
        except (AttributeError, RuntimeError, UnicodeDecodeError):  # a streamed or closed body
            body = None
        return http_error(provider, status, getattr(exc, "message", exc), key_hint=key_hint,
                          retry_after=parse_retry_after(exc.response.headers), body=body)
    return None


class HostedVLM(BaseVLM):
    """A provider reached through its official SDK; ``structured`` switches native structured output."""

    supports_json_schema = True
    hosted = True  # the provider's published rate limits apply on its own endpoint (zsip.vlm.ratelimit)
    #: the SDK's module, loaded with :func:`~zsip.extras.require` (a missing one names the extra)
    sdk_module: ClassVar[str] = ""
    #: the default variable of the key, and the ones also tried while ``api_key_env`` is that default
    key_env: ClassVar[str] = ""
    key_alternatives: ClassVar[tuple[str, ...]] = ()

    def __init__(
        self, model: str, settings: VLMSettings | None = None, *, base_url: str | None = None,
        api_key_env: str | None = None, structured: Any = True, spec: str | None = None, **kwargs: Any,
    ):
        super().__init__(model, settings, spec=spec, **kwargs)
        self._set_structured(structured)
        self.api_key_env = api_key_env or self.key_env
        check_base_url(base_url, key_env=self.api_key_env, provider=self.provider)
        self.base_url = base_url
        require(self.sdk_module)
        self._key()  # fail now, naming the variable, rather than at the first call
        self._sdk = self._make_sdk()

    def _set_structured(self, structured: Any) -> None:
        self.supports_json_schema = bool(structured)

    def _key(self) -> str:
        alts = self.key_alternatives if self.api_key_env == self.key_env else ()
        return api_key_from_env(self.api_key_env, *alts, provider=self.provider)

    def _request(self, create: Callable[..., T], /, **kwargs: Any) -> T:
        """``create(**kwargs)`` (an SDK call), its errors translated by :meth:`_translate_error`."""
        try:
            return create(**kwargs)
        except Exception as exc:
            err = self._translate_error(exc)
            if err is None:
                raise
            raise err from exc

    def _translate_error(self, exc: Exception) -> VLMError | None:
        """Our typed error for an SDK exception, or ``None`` to let it through."""
        return translate_sdk_error(
            exc, require(self.sdk_module), provider=self.provider, timeout_s=self.settings.timeout_s,
            key_hint=self.api_key_env,
        )

    def close(self) -> None:
        if self._sdk is not None:
            close = getattr(self._sdk, "close", None)
            if close is not None:
                close()
            self._sdk = None

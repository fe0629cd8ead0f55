"""``hf:PATH_OR_ID`` — a local image-text-to-text model through ``transformers``.

Loads with ``AutoProcessor`` and ``AutoModelForImageTextToText``
(Qwen2-VL / Qwen2.5-VL, SmolVLM, Idefics3, LLaVA-style models, …) from a
local folder or a hub id (``HF_HUB_OFFLINE=1`` allows only local folders and
the local cache). The prompt is built with the processor's chat template
(``chat_template=`` overrides it); images go to the processor as PIL images in
message order.

Generation is greedy at temperature 0 (``do_sample=False``), sampled
otherwise; ``timeout_s`` becomes ``generate(max_time=…)``, which stops a slow
generation with what it has. Usage is exact: prompt tokens, new tokens, and
the image placeholder tokens counted in the prompt. The model runs on
``device=`` (default: CUDA if available, else CPU) with ``dtype=`` (default
``"auto"``). There is no native structured output; the tolerant parser reads
the reply. Local models cost nothing.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Sequence
from typing import Any

from zsip.extras import require
from zsip.vlm.base import BaseVLM, ImagePart, JsonSchema, Message, ProviderReply, VLMSettings
from zsip.vlm.errors import VLMError
from zsip.vlm.usage import Usage

log = logging.getLogger(__name__)


class HFVLM(BaseVLM):
    """A ``transformers`` vision-language model run in this process."""

    provider = "hf"
    supports_json_schema = False
    free = True
    spec_needs = "a local folder or a hub id: hf:PATH_OR_ID, e.g. hf:HuggingFaceTB/SmolVLM-256M-Instruct"

    def __init__(
        self,
        path_or_id: str,
        settings: VLMSettings | None = None,
        *,
        device: str | None = None,
        dtype: str = "auto",
        trust_remote_code: bool = False,
        chat_template: str | None = None,
        spec: str | None = None,
        **kwargs: Any,
    ):
        super().__init__(path_or_id, settings, spec=spec, **kwargs)
        torch = require("torch")
        transformers = require("transformers")
        self.device = device or ("cuda" if torch.cuda.is_available() else "cpu")
        self.chat_template = chat_template
        self._lock = threading.Lock()
        load = {"trust_remote_code": trust_remote_code}
        try:
            self.processor = transformers.AutoProcessor.from_pretrained(path_or_id, **load)
            try:
                self.net = transformers.AutoModelForImageTextToText.from_pretrained(path_or_id, dtype=dtype, **load)
            except TypeError:  # transformers < 4.56 spells it torch_dtype
                self.net = transformers.AutoModelForImageTextToText.from_pretrained(path_or_id, torch_dtype=dtype, **load)
        except (OSError, ValueError) as exc:
            raise VLMError(
                f"hf: cannot load an image-text-to-text model from {path_or_id!r}: {exc} "
                "(a local folder with config.json and a processor, or a hub id already in the cache "
                "when HF_HUB_OFFLINE=1)",
                provider=self.provider,
            ) from exc
        self.net.to(self.device)
        self.net.eval()
        self._image_token_id = self._find_image_token_id()

    def _find_image_token_id(self) -> int | None:
        for src in (self.net.config, self.processor):
            for attr in ("image_token_id", "image_token_index"):
                v = getattr(src, attr, None)
                if isinstance(v, int):
                    return v
        return None

    @property
    def tokenizer(self) -> Any:
        return getattr(self.processor, "tokenizer", self.processor)

    def _prompt(self, messages: Sequence[Message]) -> tuple[str, list[Any]]:
        def content(m: Message) -> list[dict[str, Any]]:
            return m.map_parts(text=lambda p: {"type": "text", "text": p.text}, image=lambda p: {"type": "image"})

        chat = [{"role": m.role, "content": content(m)} for m in messages]
        images = [p.to_pil() for m in messages for p in m.images]  # in message order, one per {"type": "image"}
        kwargs: dict[str, Any] = {"add_generation_prompt": True, "tokenize": False}
        if self.chat_template is not None:
            kwargs["chat_template"] = self.chat_template
        try:
            prompt = self.processor.apply_chat_template(chat, **kwargs)
        except ValueError as exc:  # no chat template
            raise VLMError(
                f"hf: the processor of {self.model!r} has no chat template ({exc}); pass chat_template=",
                provider=self.provider,
            ) from exc
        return prompt, images

    def _send(
        self, messages: Sequence[Message], *, json_schema: JsonSchema | None, temperature: float | None, max_tokens: int,
        question: Any = None,
    ) -> ProviderReply:
        torch = require("torch")
        prompt, images = self._prompt(messages)
        proc_kwargs: dict[str, Any] = {"text": [prompt], "return_tensors": "pt"}
        if images:
            proc_kwargs["images"] = [images]
        inputs = self.processor(**proc_kwargs)
        inputs = {k: (v.to(self.device) if hasattr(v, "to") else v) for k, v in inputs.items()}
        gen: dict[str, Any] = {"max_new_tokens": max_tokens, "max_time": float(self.settings.timeout_s)}
        if temperature is None or temperature <= 0:
            gen["do_sample"] = False
        else:
            gen.update(do_sample=True, temperature=float(temperature))
            if self.settings.seed is not None:
                torch.manual_seed(self.settings.seed)
        tok = self.tokenizer
        pad = getattr(tok, "pad_token_id", None)
        if pad is None:
            pad = getattr(tok, "eos_token_id", None)
        if pad is not None:
            gen["pad_token_id"] = pad
        with self._lock, torch.inference_mode():
            out = self.net.generate(**inputs, **gen)
        ids = inputs["input_ids"]
        n_in = int(ids.shape[1])
        new = out[0, n_in:]
        eos = getattr(tok, "eos_token_id", None)
        n_out = int(new.shape[0])
        if eos is not None:
            hits = (new == eos).nonzero()
            if len(hits):
                n_out = int(hits[0][0]) + 1
        text = tok.decode(new[:n_out], skip_special_tokens=True)
        n_img = int((ids == self._image_token_id).sum()) if self._image_token_id is not None else 0
        usage = Usage(input_tokens=n_in, output_tokens=n_out, image_tokens=n_img)
        raw = {"prompt_tokens": n_in, "completion_tokens": n_out, "image_tokens": n_img, "device": self.device}
        return ProviderReply(text=text, usage=usage, raw=raw, model=self.model)

    def image_tokens(self, part: ImagePart) -> int:
        return 0  # counted exactly from the prompt in _send

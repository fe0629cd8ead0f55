"""Structured replies: a validated pydantic model from a VLM, natively where the provider can, tolerantly otherwise.

:func:`call_structured` asks ``vlm`` for an instance of a pydantic model:

1. If the client has native structured output (``vlm.supports_json_schema``:
   OpenAI JSON schema, vLLM / SGLang / Ollama / LM Studio / llama.cpp
   ``response_format``, vLLM ``guided_json``, Anthropic forced tool use, Gemini
   response schema) the model's JSON schema goes with the request; fields named
   in ``valid_options`` get an ``enum`` of the offered values.
2. The reply is read by :func:`parse_reply`, which accepts JSON (bare, inside
   code fences, or embedded in prose), Python-literal dicts, and the paper's
   ``- Field: value`` lines, after dropping ``<think>…</think>`` blocks.
3. The result is validated by pydantic, then every field named in
   ``valid_options`` is checked against the offered values (matched without
   regard to case, spacing or arrow style, and canonicalised to the offered
   spelling).
4. A reply that fails 2 or 3 is answered with a re-ask — the reply goes back
   as the assistant's turn and a user turn lists what was wrong — at most
   ``max_reasks`` times; then :class:`~zsip.vlm.errors.VLMParseError`
   carries the last raw reply and every error.

Field names are matched loosely: ``Target Object``, ``target_object``,
``targetObject`` and ``**Target object**`` all name the field
``target_object`` (its aliases and title count too).
"""

from __future__ import annotations

import ast
import copy
import json
import logging
import re
import types
import typing
from collections.abc import Callable, Collection, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Generic, TypeVar

from pydantic import AliasChoices, AliasPath, BaseModel, ValidationError

from zsip.vlm.base import VLM, JsonSchema, Message, Request, VLMReply, as_messages
from zsip.vlm.errors import VLMParseError

log = logging.getLogger(__name__)
M = TypeVar("M", bound=BaseModel)
#: field name -> the values offered for it (push lines ``"P3→D3"``, keypoints ``"P2"``, grid cells)
ValidOptions = Mapping[str, Collection[str]]

_THINK_BLOCK = re.compile(r"<(think|thinking|reasoning)>.*?</\1>", re.DOTALL | re.IGNORECASE)
_THINK_CLOSE = re.compile(r"</(think|thinking|reasoning)>", re.IGNORECASE)
_THINK_OPEN = re.compile(r"^\s*<(think|thinking|reasoning)>", re.IGNORECASE)
_FENCE = re.compile(r"```[ \t]*([A-Za-z0-9_+-]*)[ \t]*\n?(.*?)```", re.DOTALL)
_LINE = re.compile(r"^\s*(?P<bullet>[-*•>]+\s*|\d+[.)]\s+|#+\s*)?(?P<key>[^:\n]{1,80}?)\s*:\s*(?P<value>.*)$")
_NUMBER = re.compile(r"[-+]?(?:\d+\.\d*|\.\d+|\d+)(?:[eE][-+]?\d+)?")


def _norm(s: str) -> str:
    return re.sub(r"[^a-z0-9]+", "", s.lower())


# ------------------------------------------------------------------ text clean-up
def strip_thinking(text: str) -> str:
    """Remove ``<think>…</think>`` (also ``thinking``/``reasoning``) blocks; an unclosed one leaves nothing."""
    t = _THINK_BLOCK.sub("", text)
    closes = list(_THINK_CLOSE.finditer(t))
    if closes:  # a template that puts the opening tag in the prompt
        t = t[closes[-1].end():]
    elif _THINK_OPEN.match(t):
        return ""
    return t.strip()


def _json_candidates(text: str) -> list[Any]:
    """Every JSON-ish object found: fenced blocks first, then the whole text, then embedded objects."""
    out: list[Any] = []
    chunks = [body for _, body in _FENCE.findall(text)] + [text]
    dec = json.JSONDecoder()
    for chunk in chunks:
        c = chunk.strip()
        for loader in (json.loads, _loads_lenient):
            try:
                out.append(loader(c))
                break
            except (ValueError, SyntaxError, TypeError, MemoryError, RecursionError):
                continue
        else:
            for i, ch in enumerate(c):
                if ch != "{":
                    continue
                try:
                    obj, _ = dec.raw_decode(c, i)
                except ValueError:
                    obj = _balanced_lenient(c, i)
                if isinstance(obj, dict):
                    out.append(obj)
                    break
    flat: list[Any] = []
    for o in out:
        if isinstance(o, list) and len(o) == 1 and isinstance(o[0], dict):
            o = o[0]
        if isinstance(o, dict):
            flat.append(o)
    return flat


def _loads_lenient(s: str) -> Any:
    """JSON with trailing commas, or a Python literal (single quotes, True/None)."""
    s2 = re.sub(r",\s*([}\]])", r"\1", s)
    try:
        return json.loads(s2)
    except ValueError:
        pass
    if not s2.lstrip().startswith(("{", "[")):
        raise ValueError("not an object")
    return ast.literal_eval(s2)


def _balanced_lenient(s: str, start: int) -> Any:
    """The bracketed span starting at ``start`` (quotes respected), parsed leniently; ``None`` if none."""
    open_ch = s[start]
    close_ch = "}" if open_ch == "{" else "]"
    depth, quote, esc = 0, "", False
    for j in range(start, min(len(s), start + 200_000)):
        ch = s[j]
        if quote:
            if esc:
                esc = False
            elif ch == "\\":
                esc = True
            elif ch == quote:
                quote = ""
            continue
        if ch in "\"'":
            quote = ch
        elif ch == open_ch:
            depth += 1
        elif ch == close_ch:
            depth -= 1
            if depth == 0:
                try:
                    return _loads_lenient(s[start:j + 1])
                except (ValueError, SyntaxError, TypeError, MemoryError, RecursionError):
                    return None
    return None


# ------------------------------------------------------------------ field matching
def _field_keys(model: type[BaseModel]) -> dict[str, str]:
    """Normalised spelling -> field name, from names, aliases and titles."""
    keys: dict[str, str] = {}
    for name, info in model.model_fields.items():
        spellings = [name, info.alias, info.title, info.serialization_alias]
        va = info.validation_alias
        if isinstance(va, str):
            spellings.append(va)
        elif isinstance(va, AliasChoices):
            spellings += [c for c in va.choices if isinstance(c, str)]
        elif isinstance(va, AliasPath) and va.path and isinstance(va.path[0], str):
            spellings.append(va.path[0])
        for s in spellings:
            if s:
                keys.setdefault(_norm(s), name)
    return keys


def _unwrap_optional(tp: Any) -> Any:
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if len(args) == 1:
            return _unwrap_optional(args[0])
    if origin is typing.Annotated:
        return _unwrap_optional(typing.get_args(tp)[0])
    return tp


def _kind(tp: Any) -> str:
    tp = _unwrap_optional(tp)
    origin = typing.get_origin(tp) or tp
    if origin in (list, tuple, set, frozenset) or origin in (Sequence, Collection, typing.Sequence):
        return "list"
    if tp is bool:
        return "bool"
    if tp in (int, float):
        return "number"
    if origin in (dict, Mapping) or (isinstance(tp, type) and issubclass(tp, BaseModel)):
        return "object"
    return "str"


def split_outside_brackets(text: str, sep: str) -> list[str]:
    """``text`` split at ``sep`` except inside (), [] or {}: "book (closed, brown), cup" is two items."""
    out, depth, cur = [], 0, []
    for ch in text:
        if ch in "([{":
            depth += 1
        elif ch in ")]}":
            depth = max(0, depth - 1)
        if ch == sep and depth == 0:
            out.append("".join(cur))
            cur = []
        else:
            cur.append(ch)
    return [*out, "".join(cur)]


def _clean_value(value: str, kind: str) -> Any:
    v = value.strip().strip("`").strip()
    if len(v) >= 2 and v[0] == v[-1] and v[0] in "\"'":
        v = v[1:-1].strip()
    if kind == "list":
        if v.lower() in ("", "none", "n/a", "[]", "-"):
            return []
        if v.startswith("[") and v.endswith("]"):
            try:
                got = _loads_lenient(v)
                if isinstance(got, list):
                    return got
            except (ValueError, SyntaxError, TypeError):
                pass
            v = v[1:-1]
        sep = "," if "," in v else (";" if ";" in v else "\n")
        return [x.strip().strip("\"'`").strip() for x in split_outside_brackets(v, sep) if x.strip()]
    if kind == "bool":
        w = re.sub(r"[^a-z]", "", v.lower().split()[0]) if v.split() else ""
        if w in ("yes", "true", "y", "1"):
            return True
        if w in ("no", "false", "n", "0"):
            return False
        return v
    if kind == "number":
        m = _NUMBER.search(v)
        return m.group(0) if m else v
    if kind == "object":
        try:
            return _loads_lenient(v)
        except (ValueError, SyntaxError, TypeError):
            return v
    return v


def _starts_other_field(m: re.Match[str]) -> bool:
    key = m.group("key").strip()
    return bool(m.group("bullet")) or (len(key.split()) <= 4 and key[:1].isupper())


def parse_field_lines(text: str, model: type[BaseModel]) -> dict[str, Any]:
    """The paper's ``- Field: value`` lines (bullets, numbering and ``**bold**`` allowed; values may run
    on over following lines); only keys that name a field of ``model`` start a field."""
    keys = _field_keys(model)
    raw: dict[str, list[str]] = {}
    current: str | None = None
    for line in text.splitlines():
        plain = line.replace("**", "").replace("__", "")
        if plain.strip().startswith("```"):
            continue
        m = _LINE.match(plain)
        name = keys.get(_norm(m.group("key"))) if m else None
        if name is not None and m is not None:
            current = name
            raw[name] = [m.group("value")]
        elif m is not None and _starts_other_field(m):
            current = None  # "- Confidence: high": a field we do not ask for ends the previous one
        elif current is not None and plain.strip():
            raw[current].append(plain.strip())
            # a blank line keeps the field open: long thoughts come in paragraphs
    out: dict[str, Any] = {}
    for name, chunks in raw.items():
        kind = _kind(model.model_fields[name].annotation)
        joined = "\n".join(c for c in chunks if c.strip()) if kind == "list" else " ".join(c.strip() for c in chunks if c.strip())
        out[name] = _clean_value(joined, kind)
    return out


def _map_keys(data: Mapping[str, Any], model: type[BaseModel]) -> dict[str, Any]:
    keys = _field_keys(model)
    out: dict[str, Any] = {}
    for k, v in data.items():
        name = keys.get(_norm(str(k)))
        if name is not None and name not in out:
            kind = _kind(model.model_fields[name].annotation)
            out[name] = _clean_value(v, kind) if isinstance(v, str) and kind != "str" else v
    return out


def _format_validation(exc: ValidationError) -> list[str]:
    msgs = []
    for e in exc.errors():
        loc = ".".join(str(x) for x in e.get("loc", ())) or "reply"
        msgs.append(f"{loc}: {e.get('msg', 'invalid')}")
    return msgs


@dataclass
class ParseOutcome(Generic[M]):
    value: M | None
    errors: list[str] = field(default_factory=list)


def try_parse(text: str, model: type[M]) -> ParseOutcome[M]:
    """:func:`parse_reply` without raising: the value or the list of problems."""
    body = strip_thinking(text or "")
    if not body:
        return ParseOutcome(None, ["the reply was empty (or held only a <think> block)"])
    candidates: list[dict[str, Any]] = []
    for obj in _json_candidates(body):
        mapped = _map_keys(obj, model)
        if not mapped and len(obj) == 1 and isinstance(next(iter(obj.values())), dict):
            mapped = _map_keys(next(iter(obj.values())), model)  # {"Answer": {...}} wrappers
        if mapped:
            candidates.append(mapped)
    lines = parse_field_lines(body, model)
    if lines:
        candidates.append(lines)
    if not candidates:
        names = ", ".join(model.model_fields)
        return ParseOutcome(None, [f"found neither a JSON object nor '- Field: value' lines naming the fields ({names})"])
    best_errors: list[str] | None = None
    best_score = -1
    for cand in candidates:
        try:
            return ParseOutcome(model.model_validate(cand))
        except ValidationError as exc:
            errs = _format_validation(exc)
            score = len(cand) - len(errs)
            if score > best_score:
                best_score, best_errors = score, errs
    return ParseOutcome(None, best_errors or ["the reply did not match the required fields"])


def parse_reply(text: str, model: type[M]) -> M:
    """Read a reply tolerantly into ``model``; :class:`VLMParseError` (with ``raw``) if it cannot."""
    got = try_parse(text, model)
    if got.value is None:
        raise VLMParseError(
            f"could not read a {model.__name__} from the reply: {'; '.join(got.errors)}; reply was: {_snippet(text)}",
            raw=text, errors=got.errors, replies=[text],
        )
    return got.value


def _snippet(text: str, n: int = 300) -> str:
    t = (text or "").strip()
    return repr(t if len(t) <= n else t[:n] + "…")


# ------------------------------------------------------------------ offered options
def _match_option(value: str, options: Sequence[str]) -> str | None:
    v = " ".join(str(value).split()).lower()
    for o in options:
        if " ".join(o.split()).lower() == v:
            return o
    nv = _norm(v)
    hits = [o for o in options if _norm(o) == nv and nv]
    if len(set(hits)) == 1:
        return hits[0]
    inside = {
        o for o in options
        if o.strip() and re.search(r"(?<![A-Za-z0-9])" + re.escape(o.strip()) + r"(?![A-Za-z0-9])", str(value), re.IGNORECASE)
    }
    # a longer offered option that contains a shorter hit ("P1" in "P1→D1") wins
    inside = {o for o in inside if not any(o != p and o.lower() in p.lower() for p in inside)}
    if len(inside) == 1:
        return inside.pop()
    return None


def check_options(value: M, valid_options: ValidOptions | None) -> tuple[M, list[str]]:
    """Canonicalise fields named in ``valid_options`` to the offered spelling; errors for values not offered."""
    if not valid_options:
        return value, []
    errors: list[str] = []
    update: dict[str, Any] = {}
    for name, offered in valid_options.items():
        if name not in type(value).model_fields:
            raise VLMParseError(
                f"valid_options names {name!r}, which is not a field of {type(value).__name__} "
                f"(fields: {', '.join(type(value).model_fields)})",
                raw=None,
            )
        opts = [str(o) for o in offered]
        cur = getattr(value, name)
        if cur is None:
            continue
        items = list(cur) if isinstance(cur, (list, tuple)) else [cur]
        fixed = []
        for it in items:
            hit = _match_option(str(it), opts)
            if hit is None:
                errors.append(f"{name}: {str(it)!r} was not offered; choose exactly one of: {', '.join(opts)}")
            fixed.append(hit if hit is not None else it)
        if isinstance(cur, (list, tuple)):
            update[name] = type(cur)(fixed)
        elif fixed[0] != cur:
            update[name] = fixed[0]
    if errors:
        return value, errors
    return (value.model_copy(update=update) if update else value), []


def schema_for(model: type[BaseModel], valid_options: ValidOptions | None = None) -> JsonSchema:
    """The model's JSON schema, with the offered values as an ``enum`` on plain string fields."""
    schema = copy.deepcopy(model.model_json_schema())
    for name, offered in (valid_options or {}).items():
        info = model.model_fields.get(name)
        prop = schema.get("properties", {}).get(info.alias or name if info else name)
        if not isinstance(prop, dict):
            continue
        opts = [str(o) for o in offered]
        if prop.get("type") == "string":
            prop["enum"] = opts
        elif prop.get("type") == "array" and isinstance(prop.get("items"), dict) and prop["items"].get("type") == "string":
            prop["items"]["enum"] = opts
        elif "anyOf" in prop:
            for alt in prop["anyOf"]:
                if isinstance(alt, dict) and alt.get("type") == "string":
                    alt["enum"] = opts
    return JsonSchema(name=model.__name__, schema=schema, description=(model.__doc__ or "").strip()[:500])


# ------------------------------------------------------------------ the call
@dataclass
class StructuredResult(Generic[M]):
    """A validated value with the replies it took: ``reply`` is the one that parsed."""

    value: M
    reply: VLMReply
    replies: list[VLMReply]
    reasks: int
    native: bool


def _reask_text(model: type[BaseModel], errors: Sequence[str], native: bool) -> str:
    fields_ = ", ".join(
        f"{(info.title or name.replace('_', ' ').capitalize())}" for name, info in model.model_fields.items()
    )
    how = (
        "as a JSON object that matches the schema"
        if native
        else f"in the format asked for: one '- Field: value' line per field (or a JSON object) with the fields {fields_}"
    )
    bullet = "\n".join(f"- {e}" for e in errors)
    return f"Your previous reply could not be used:\n{bullet}\nReply again, {how}, and nothing else."


def call_structured_result(
    vlm: VLM, messages: Request, model: type[M], *, valid_options: ValidOptions | None = None, max_reasks: int = 2,
    native: bool = True, temperature: float | None = None, max_tokens: int | None = None, question: Any = None,
    check: Callable[[M], list[str]] | None = None,
) -> StructuredResult[M]:
    """Like :func:`call_structured`, returning the value together with the replies (``question`` goes to the VLM)."""
    msgs = as_messages(messages)
    use_native = bool(native and getattr(vlm, "supports_json_schema", False))
    schema = schema_for(model, valid_options) if use_native else None
    replies: list[VLMReply] = []
    errors: list[str] = []
    for attempt in range(max_reasks + 1):
        reply = vlm.complete(msgs, json_schema=schema, temperature=temperature, max_tokens=max_tokens, question=question)
        replies.append(reply)
        got = try_parse(reply.text, model)
        if got.value is not None:
            value, errors = check_options(got.value, valid_options)
            if not errors and check is not None:
                errors = list(check(value))
            if not errors:
                return StructuredResult(value, reply, replies, attempt, use_native)
        else:
            errors = got.errors
        log.info(
            "%s: reply %d did not give a usable %s (%s)%s",
            getattr(vlm, "spec", vlm), attempt + 1, model.__name__, "; ".join(errors),
            "; re-asking" if attempt < max_reasks else "",
        )
        msgs = [*msgs, Message.assistant(reply.text or "(empty reply)"), Message.user(_reask_text(model, errors, use_native))]
    last = replies[-1].text
    raise VLMParseError(
        f"{getattr(vlm, 'spec', 'the VLM')} gave no usable {model.__name__} in {len(replies)} repl"
        f"{'y' if len(replies) == 1 else 'ies'}: {'; '.join(errors)}; last reply was: {_snippet(last)}",
        raw=last, errors=errors, attempts=len(replies), replies=[r.text for r in replies],
        provider=getattr(vlm, "provider", ""),
    )


def call_structured(
    vlm: VLM, messages: Request, model: type[M], *, valid_options: ValidOptions | None = None, max_reasks: int = 2,
    native: bool = True, temperature: float | None = None, max_tokens: int | None = None,
) -> M:
    """Ask ``vlm`` for an instance of ``model``; see the module docstring for how.

    ``valid_options`` maps a field name to the values that were offered (push
    lines ``"P3→D3"``, keypoints ``"P2"``, grid cells); a reply that names
    another one is re-asked like a reply that does not parse.
    """
    return call_structured_result(
        vlm, messages, model, valid_options=valid_options, max_reasks=max_reasks, native=native,
        temperature=temperature, max_tokens=max_tokens,
    ).value

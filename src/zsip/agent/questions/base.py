"""The contract between a method and the model: one typed question per decision.

A :class:`Question` carries everything a reader needs and nothing a reader
must guess: the system prompt, the user content in order (text and
captioned pictures), the options with their ids and what each one means in
the world (a 3-D push, a grasp point, a camera pose), the free fields a reply
fills (a grid place, the analyser's answer) and the reply type. One function,
:func:`ask`, puts it to any model: the question renders itself to messages,
the reply is parsed into ``reply_model``, an id that was not offered or a
value out of range is re-asked, and :meth:`Question.resolve` turns the
validated reply into the question's typed answer.

Providers see a question only as an opaque object with ``kind`` and
``describe()`` (:class:`zsip.vlm.base.Describable`); privileged answerers (the
oracle) dispatch on its type and read the options' world meanings. ``frame``
is the observation the question was drawn on: for records and privileged
answerers, never rendered to a model.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any, ClassVar, Generic, TypeVar

import numpy as np
from pydantic import BaseModel

from zsip.types import Frame
from zsip.vlm.base import Message
from zsip.vlm.structured import StructuredResult, call_structured_result, schema_for

A = TypeVar("A")

JSON_NOTE = ("\n\nGive your reply as one JSON object that fits the schema sent with this request: its fields are "
             "those of the output format above.")


@dataclass(frozen=True)
class Picture:
    """An image in a question's content, with the caption that introduces it."""

    caption: str
    rgb: np.ndarray = None  # type: ignore[assignment]


@dataclass(frozen=True)
class Option:
    """One offered choice: the ``id`` a reply names, what it means in the world, and where it is drawn.

    ``image`` indexes the question's pictures (in content order) and
    ``mark_px`` is the mark's pixel there (a reader may click it).
    """

    id: str
    meaning: Any = None
    note: str = ""
    image: int | None = None
    mark_px: tuple[float, float] | None = None

    def describe(self) -> dict[str, Any]:
        return {"id": self.id, "note": self.note, "meaning": jsonable(self.meaning), "image": self.image,
                "mark_px": None if self.mark_px is None else [round(float(v), 1) for v in self.mark_px]}


@dataclass(frozen=True)
class FreeField:
    """A reply field that is not a choice among ids: a number in a range, or text."""

    type: str  # "number" | "integer" | "string"
    note: str = ""
    min: float | None = None
    max: float | None = None

    def errors(self, name: str, value: Any) -> list[str]:
        if self.type == "string" or value is None:
            return []
        lo, hi = self.min, self.max
        if (lo is not None and value < lo) or (hi is not None and value > hi):
            return [f"{name} = {value} is outside the range {lo} to {hi}"]
        return []


def jsonable(value: Any) -> Any:
    """A world meaning as JSON: dataclasses by their fields, arrays and tuples as lists of rounded floats."""
    if value is None or isinstance(value, (str, bool, int)):
        return value
    if isinstance(value, (float, np.floating)):
        return round(float(value), 4)
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    to_dict = getattr(value, "to_dict", None)
    if callable(to_dict):
        return jsonable(to_dict())
    fields = getattr(value, "__dataclass_fields__", None)
    if fields:
        return {"type": type(value).__name__, **{k: jsonable(getattr(value, k)) for k in fields}}
    return str(value)


@dataclass(frozen=True)
class Question(ABC, Generic[A]):
    """One decision put to a model: the system prompt, the user content in order, the frame it was drawn on.

    Subclasses are frozen dataclasses that add their options and set ``kind``
    and ``reply_model``.
    """

    kind: ClassVar[str]
    reply_model: ClassVar[type[BaseModel]]
    system: str
    content: tuple[str | Picture, ...]
    frame: Frame | None

    def options(self) -> dict[str, tuple[Option, ...]]:
        """The reply fields that choose among ids, with what was offered for each."""
        return {}

    def free_fields(self) -> dict[str, FreeField]:
        """The reply fields that take a value (number in a range, text)."""
        return {}

    @abstractmethod
    def resolve(self, reply: BaseModel) -> A:
        """The typed answer of a validated reply (its ids are among the options)."""

    # -------------------------------------------------------------- shared machinery
    def pictures(self) -> list[Picture]:
        return [p for p in self.content if isinstance(p, Picture)]

    def valid_options(self) -> dict[str, list[str]]:
        return {name: [o.id for o in opts] for name, opts in self.options().items()}

    def option(self, name: str, ident: str) -> Option:
        return next(o for o in self.options()[name] if o.id == ident)

    def check(self, reply: BaseModel) -> list[str]:
        """What is wrong with a parsed reply beyond its ids (values out of range); empty when usable."""
        return [e for name, f in self.free_fields().items() for e in f.errors(name, getattr(reply, name, None))]

    def messages(self, vlm) -> list[Message]:
        """The question as messages: the system prompt, then the content in order (images encoded by ``vlm``).

        A provider that is sent the reply's JSON schema is told so, so that the
        prompt's text format and the schema say the same thing.
        """
        system = self.system
        if getattr(vlm, "supports_json_schema", False):
            system += getattr(vlm, "schema_note", None) or JSON_NOTE
        parts: list[Any] = []
        for p in self.content:
            if isinstance(p, Picture):
                parts += [p.caption, vlm.encode_image(p.rgb)]
            else:
                parts.append(p)
        return [Message.system(system), Message.user(*parts)]

    def describe(self) -> dict[str, Any]:
        """``question.json`` for readers: kind, options with meanings, free fields, the reply's schema, captions."""
        return {
            "kind": self.kind,
            "options": {name: [o.describe() for o in opts] for name, opts in self.options().items()},
            "fields": {name: {"type": f.type, "note": f.note, "min": f.min, "max": f.max}
                       for name, f in self.free_fields().items()},
            "schema": schema_for(self.reply_model, self.valid_options()).schema,
            "images": [p.caption for p in self.pictures()],
        }


@dataclass
class Asked(Generic[A]):
    """A question's typed answer with the model's replies (re-asks included)."""

    answer: A
    value: BaseModel
    replies: list[str]
    reasks: int
    images_sent: int = 0  # images in every request made for it (re-asks resend them)


def ask(vlm, question: Question[A], max_reasks: int = 2) -> Asked[A]:
    """Put ``question`` to ``vlm``; an id not offered or a value out of range is re-asked (then VLMParseError)."""
    res: StructuredResult = call_structured_result(
        vlm, question.messages(vlm), question.reply_model, valid_options=question.valid_options(),
        check=question.check, max_reasks=max_reasks, question=question)
    return Asked(question.resolve(res.value), res.value, [r.text for r in res.replies], res.reasks,
                 len(question.pictures()) * len(res.replies))


def dash_lines(reply: BaseModel) -> str:
    """A reply in the paper's ``- Field: value`` lines (titles as field names), as a model writes it."""
    out = []
    for name, info in type(reply).model_fields.items():
        value = getattr(reply, name)
        if value is None:
            continue
        if isinstance(value, tuple):  # a coordinate, as the prompts write one: [3.5; 1.0]
            value = f"[{'; '.join(str(v) for v in value)}]"
        elif isinstance(value, list):
            value = ", ".join(str(v) for v in value)
        out.append(f"- {info.title or name}: {value}")
    return "\n".join(out)

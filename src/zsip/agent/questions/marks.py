"""The baselines' questions: MOKA-style lettered tiles, PIVOT-style numbered candidates, RAIG's example pick.

They live beside ZS-IP's so that every answerer (a model, a reader, the
oracle) meets one contract; the baselines build them (:mod:`zsip.baselines`).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import ClassVar

from pydantic import BaseModel, Field, field_validator

from zsip.agent.questions.base import Option, Question
from zsip.agent.questions.zsip import Decision, LiftQuestion
from zsip.types import PickPlace, Push


def _tile(v):
    m = re.search(r"\b([A-Za-z])\s*-?\s*(\d+)\b", str(v))
    return f"{m.group(1).upper()}{int(m.group(2))}" if m else v


def _kp(v):
    m = re.search(r"\bP\s*(\d+)", str(v), re.IGNORECASE) or re.fullmatch(r"\s*(\d+)\s*", str(v))
    return f"P{int(m.group(1))}" if m else v


class MokaPushChoice(BaseModel):
    thought: str = Field("", title="Thought")
    pre_contact_tile: str = Field(title="Pre-contact tile")
    post_contact_tile: str = Field(title="Post-contact tile")

    _t = field_validator("pre_contact_tile", "post_contact_tile", mode="before")(classmethod(lambda cls, v: _tile(v)))


class MokaLiftChoice(BaseModel):
    thought: str = Field("", title="Thought")
    keypoint: str = Field(title="Keypoint")

    _k = field_validator("keypoint", mode="before")(classmethod(lambda cls, v: _kp(v)))


class MokaGraspChoice(MokaLiftChoice):
    place_tile: str = Field(title="Place tile")

    _t = field_validator("place_tile", mode="before")(classmethod(lambda cls, v: _tile(v)))


@dataclass(frozen=True)
class MokaPushQuestion(Question[Decision]):
    """A pre-contact and a post-contact tile; each tile means its centre on the plane at the push height."""

    kind: ClassVar[str] = "moka-push"
    reply_model: ClassVar = MokaPushChoice
    target: str | None
    tiles: tuple[Option, ...]

    def options(self):
        return {"pre_contact_tile": self.tiles, "post_contact_tile": self.tiles}

    def check(self, reply: MokaPushChoice) -> list[str]:
        if reply.pre_contact_tile == reply.post_contact_tile:
            return [f"the pre- and post-contact tiles are the same ({reply.pre_contact_tile}): that is no push; "
                    "name two different tiles"]
        return []

    def resolve(self, reply: MokaPushChoice) -> Decision:
        a, b = self.option("pre_contact_tile", reply.pre_contact_tile), self.option("post_contact_tile",
                                                                                    reply.post_contact_tile)
        return Decision(Push(a.meaning, b.meaning, self.target), f"push {a.id} -> {b.id}", reply.model_dump())


@dataclass(frozen=True)
class MokaLiftQuestion(LiftQuestion):
    """A keypoint on the target (a :class:`~zsip.agent.questions.zsip.GraspAt`) to lift it at, in MOKA's reply."""

    kind: ClassVar[str] = "moka-lift"
    reply_model: ClassVar = MokaLiftChoice


@dataclass(frozen=True)
class MokaGraspQuestion(LiftQuestion):
    """A keypoint and a place tile (its centre on the surface seen there)."""

    kind: ClassVar[str] = "moka-grasp"
    reply_model: ClassVar = MokaGraspChoice
    tiles: tuple[Option, ...] = ()

    def options(self):
        return {"keypoint": self.keypoints, "place_tile": self.tiles}

    def resolve(self, reply) -> Decision:
        kp, tile = self.option("keypoint", reply.keypoint), self.option("place_tile", reply.place_tile)
        action = PickPlace(kp.meaning.point, kp.meaning.yaw, tile.meaning, self.target)
        return Decision(action, f"grasp {kp.id}, place {tile.id}", reply.model_dump())


# ------------------------------------------------------------------ PIVOT
class PivotChoice(BaseModel):
    """PIVOT's reply: the best candidates, best first, by their drawn numbers."""

    thought: str = Field("", title="Thought")
    best: list[str] = Field(title="Best")

    @field_validator("best", mode="before")
    @classmethod
    def _numbers(cls, v):
        if isinstance(v, (int, float)):
            return [str(int(v))]
        if isinstance(v, str):
            return re.findall(r"\d+", v) or [v]
        return [str(int(x)) if isinstance(x, (int, float)) else str(x) for x in v]


@dataclass(frozen=True)
class PivotQuestion(Question[list[int]]):
    """One PIVOT round: numbered candidates; the answer is the chosen ones' indices (0-based), best first.

    ``stage`` says what a candidate means: ``push`` a :class:`~zsip.types.Push`,
    ``grasp``/``lift`` a grasp point, ``place`` a place point, ``observe`` a
    camera position (None where a candidate does not meet the table).
    """

    kind: ClassVar[str] = "pivot"
    reply_model: ClassVar = PivotChoice
    target: str | None
    stage: str
    candidates: tuple[Option, ...]
    keep: int = 3

    def options(self):
        return {"best": self.candidates}

    def resolve(self, reply: PivotChoice) -> list[int]:
        ids = [c.id for c in self.candidates]
        return list(dict.fromkeys(ids.index(b) for b in reply.best))[:self.keep]


# ------------------------------------------------------------------ RAIG: which retrieved example
class ExampleChoice(BaseModel):
    """The pick among the retrieved examples."""

    thought: str = Field("", title="Thought")
    example: str = Field(title="Example")


@dataclass(frozen=True)
class ExampleQuestion(Question[int]):
    """Which retrieved worked example fits the query; each option means ``{"task", "kind"}`` of the example."""

    kind: ClassVar[str] = "example"
    reply_model: ClassVar = ExampleChoice
    examples: tuple[Option, ...]

    def options(self):
        return {"example": self.examples}

    def resolve(self, reply: ExampleChoice) -> int:
        return [o.id for o in self.examples].index(reply.example)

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
from zsip.agent.questions.zsip import Decision
from zsip.types import Lift, PickPlace, Push


def _tile(v):
    """A tile name as MOKA writes it: a lower-case column letter and a row number ("c3")."""
    if v is None or str(v).strip().lower() in ("", "none", "n/a", "-", "''", '""'):
        return None
    m = re.search(r"\b([A-Za-z])\s*-?\s*(\d+)\b", str(v))
    return f"{m.group(1).lower()}{int(m.group(2))}" if m else v


def _kp(prefix: str):
    """A validator for keypoint ids with ``prefix`` ("P2", "p 2", "2"); empty values are None (MOKA's '')."""
    def read(cls, v):
        if v is None or str(v).strip().lower() in ("", "none", "n/a", "-", "''", '""'):
            return None
        m = re.search(rf"\b{prefix}\s*\[?(\d+)", str(v), re.IGNORECASE) or re.fullmatch(r"\s*(\d+)\s*", str(v))
        return f"{prefix}{int(m.group(1))}" if m else v
    return classmethod(read)


@dataclass(frozen=True)
class ContactPush(Push):
    """MOKA's push: closed fingers from ``start`` (the pre-contact waypoint) through ``contact`` (the target
    keypoint) to ``end`` (the post-contact waypoint), at one height; ``end`` may equal ``start``."""

    contact: tuple[float, float, float] | None = None

    def run(self, robot):
        if self.contact is None:
            return robot.push(self.start, self.end)
        return robot.push(self.start, self.end, via=(self.contact,))


class MokaPushChoice(BaseModel):
    """MOKA's motion for a push (nothing grasped; the target is 'object_unattached'), in its JSON fields."""

    reasoning: str = Field("", title="Reasoning")
    target_keypoint: str = Field(title="Target keypoint")
    target_tile: str | None = Field(None, title="Target tile")
    pre_contact_tile: str = Field(title="Pre-contact tile")
    post_contact_tile: str = Field(title="Post-contact tile")

    _k = field_validator("target_keypoint", mode="before")(_kp("Q"))
    _t = field_validator("target_tile", "pre_contact_tile", "post_contact_tile", mode="before")(
        classmethod(lambda cls, v: _tile(v)))


class MokaLiftChoice(BaseModel):
    """MOKA's motion for a lift: the grasp keypoint on the target ('object_grasped'); the lift itself is fixed."""

    reasoning: str = Field("", title="Reasoning")
    grasp_keypoint: str = Field(title="Grasp keypoint")

    _k = field_validator("grasp_keypoint", mode="before")(_kp("P"))


class MokaGraspChoice(MokaLiftChoice):
    """MOKA's pick-and-place: the grasp keypoint, and where it goes: the target keypoint on the receptacle
    ('object_unattached') when one is named, else the pre-contact tile (the waypoint it is moved to)."""

    target_keypoint: str | None = Field(None, title="Target keypoint")
    target_tile: str | None = Field(None, title="Target tile")
    pre_contact_tile: str | None = Field(None, title="Pre-contact tile")

    _q = field_validator("target_keypoint", mode="before")(_kp("Q"))
    _t = field_validator("target_tile", "pre_contact_tile", mode="before")(classmethod(lambda cls, v: _tile(v)))


def tile_of(tiles: tuple[Option, ...], px) -> Option | None:
    """The tile (among ``tiles``, each marked at its centre) that contains pixel ``px``: on a uniform grid, the
    one whose centre's column and row are each the nearest."""
    if not tiles or px is None:
        return None
    xs = sorted({o.mark_px[0] for o in tiles})
    ys = sorted({o.mark_px[1] for o in tiles})
    cx = min(xs, key=lambda x: abs(x - px[0]))
    cy = min(ys, key=lambda y: abs(y - px[1]))
    return next((o for o in tiles if o.mark_px == (cx, cy)), None)


@dataclass(frozen=True)
class MokaPushQuestion(Question[Decision]):
    """A contact keypoint Q on the target and pre- and post-contact tiles (the same tile is allowed).

    ``contacts`` mean their 3-D point on the plane at the push height; ``tiles`` (the free ones) their centre
    on that plane; ``every_tile`` are all 25, for the descriptive ``target_tile`` (the tile the contact
    keypoint is in). The push goes pre -> contact -> post (:class:`ContactPush`).
    """

    kind: ClassVar[str] = "moka-push"
    reply_model: ClassVar = MokaPushChoice
    target: str | None
    contacts: tuple[Option, ...]
    tiles: tuple[Option, ...]
    every_tile: tuple[Option, ...] = ()

    def options(self):
        return {"target_keypoint": self.contacts, "target_tile": self.every_tile or self.tiles,
                "pre_contact_tile": self.tiles, "post_contact_tile": self.tiles}

    def tile_of(self, px) -> Option | None:
        return tile_of(self.every_tile or self.tiles, px)

    def resolve(self, reply: MokaPushChoice) -> Decision:
        q = self.option("target_keypoint", reply.target_keypoint)
        a, b = self.option("pre_contact_tile", reply.pre_contact_tile), self.option("post_contact_tile",
                                                                                    reply.post_contact_tile)
        return Decision(ContactPush(a.meaning, b.meaning, self.target, contact=q.meaning),
                        f"push {a.id} -> {q.id} -> {b.id}", reply.model_dump())


@dataclass(frozen=True)
class MokaLiftQuestion(Question[Decision]):
    """A grasp keypoint P on the target (a :class:`~zsip.agent.questions.zsip.GraspAt`), to hold it up to cam2."""

    kind: ClassVar[str] = "moka-lift"
    reply_model: ClassVar = MokaLiftChoice
    target: str | None
    keypoints: tuple[Option, ...]

    def options(self):
        return {"grasp_keypoint": self.keypoints}

    def resolve(self, reply) -> Decision:
        kp = self.option("grasp_keypoint", reply.grasp_keypoint)
        return Decision(Lift(kp.meaning.point, kp.meaning.yaw, self.target), f"lift at {kp.id}", reply.model_dump())


@dataclass(frozen=True)
class MokaGraspQuestion(MokaLiftQuestion):
    """A grasp keypoint P, and the place: a keypoint Q on the ``receptacle`` (its surface point; offered where
    the task names one) or a free tile (its centre on the surface seen there)."""

    kind: ClassVar[str] = "moka-grasp"
    reply_model: ClassVar = MokaGraspChoice
    tiles: tuple[Option, ...] = ()
    receptacle: str | None = None
    contacts: tuple[Option, ...] = ()
    every_tile: tuple[Option, ...] = ()

    def options(self):
        out = {"grasp_keypoint": self.keypoints, "pre_contact_tile": self.tiles}
        if self.contacts:
            out.update(target_keypoint=self.contacts, target_tile=self.every_tile or self.tiles)
        return out

    def tile_of(self, px) -> Option | None:
        return tile_of(self.every_tile or self.tiles, px)

    def check(self, reply: MokaGraspChoice) -> list[str]:
        if reply.target_keypoint is not None and not self.contacts:
            return [(f"no object to put the {self.target or 'object'} on or in was named, so there are no Q "
                     "keypoints: leave target_keypoint empty ('') and give pre_contact_tile")]
        if reply.target_keypoint is None and reply.pre_contact_tile is None:
            qs = f"target_keypoint (one of {', '.join(o.id for o in self.contacts)}) or " if self.contacts else ""
            return [f"say where the object goes: {qs}pre_contact_tile (one of {', '.join(o.id for o in self.tiles)})"]
        return []

    def resolve(self, reply) -> Decision:
        kp = self.option("grasp_keypoint", reply.grasp_keypoint)
        if reply.target_keypoint is not None:
            to = self.option("target_keypoint", reply.target_keypoint)
        else:
            to = self.option("pre_contact_tile", reply.pre_contact_tile)
        action = PickPlace(kp.meaning.point, kp.meaning.yaw, to.meaning, self.target)
        return Decision(action, f"grasp {kp.id}, place {to.id}", reply.model_dump())


# ------------------------------------------------------------------ PIVOT
class PivotChoice(BaseModel):
    """PIVOT's reply: a one-sentence analysis and the chosen circles' numbers (the demo's ``{"points": []}``)."""

    analysis: str = Field("", title="Analysis")
    points: list[str] = Field(title="Points")

    @field_validator("points", mode="before")
    @classmethod
    def _numbers(cls, v):
        if isinstance(v, (int, float)):
            return [str(int(v))]
        if isinstance(v, str):
            return re.findall(r"\d+", v) or [v]
        return [str(int(x)) if isinstance(x, (int, float)) else str(x) for x in v]


@dataclass(frozen=True)
class PivotQuestion(Question[list[int]]):
    """One PIVOT round: numbered candidates; the answer is the chosen ones' indices, in the order named.

    ``stage`` says what a candidate means: ``push`` a :class:`~zsip.types.Push`,
    ``grasp``/``lift`` a grasp point, ``place`` a place point, ``observe`` a
    camera position (None where a candidate does not meet the table). ``keep``
    is how many the prompt asks for (the demo uses every number named).
    """

    kind: ClassVar[str] = "pivot"
    reply_model: ClassVar = PivotChoice
    target: str | None
    stage: str
    candidates: tuple[Option, ...]
    keep: int = 3

    def options(self):
        return {"points": self.candidates}

    def check(self, reply: PivotChoice) -> list[str]:
        return [] if reply.points else ["no circle was named: give the chosen circles' numbers in \"points\""]

    def resolve(self, reply: PivotChoice) -> list[int]:
        ids = [c.id for c in self.candidates]
        return list(dict.fromkeys(ids.index(b) for b in reply.points))


@dataclass(frozen=True)
class PivotPickQuestion(PivotQuestion):
    """PIVOT's final question: the last round's chosen candidates alone (their numbers kept); the one best.

    The answer is the index (among these candidates) of the first number named.
    """

    kind: ClassVar[str] = "pivot-pick"
    keep: int = 1

    def resolve(self, reply: PivotChoice) -> list[int]:
        return super().resolve(reply)[:1]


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

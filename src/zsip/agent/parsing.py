"""The replies the agent asks for, as pydantic models; the tolerant reading is :mod:`zsip.vlm.structured`'s.

Field names follow the paper's output format ("- Target Object: ...",
"- Analysis of action: ...", "- Output: go"), so a reply in the paper's dash
lines, in JSON, in fences or wrapped in prose all validate the same way.
Validators accept the ways models actually write the values: "Action: push
the eraser to the right" is a push, "Output: Stop." is a stop, "[3.5; 1.0]"
and "3.5, 1.0" are the same place.
"""

from __future__ import annotations

import re
from typing import Literal

from pydantic import BaseModel, Field, field_validator, model_validator

ACTIONS = ("push", "grasp", "lift", "observe")
_ACTION_WORDS = [
    ("lift", ("lift", "raise", "bring it to the camera", "secondary camera", "cam2", "underside")),
    ("grasp", ("grasp", "pick", "place", "grab", "relocate", "move it", "remove")),
    ("push", ("push", "slide", "nudge", "shove")),
    ("observe", ("observe", "camera", "look", "view", "viewpoint", "move the camera")),
]


def action_word(text: str | None) -> str | None:
    """The interaction mode a free-text action names, or None ("push the eraser" -> "push")."""
    if not text:
        return None
    t = text.lower()
    for a in ACTIONS:
        if re.match(rf"\W*{a}\b", t):
            return a
    hits = []
    for action, words in _ACTION_WORDS:
        for w in words:
            m = re.search(rf"\b{re.escape(w)}", t)
            if m:
                hits.append((m.start(), action))
    return min(hits)[1] if hits else None


class AnalyserReply(BaseModel):
    """The Perception Analyser's reply z_t (the paper's output format)."""

    objects: list[str] = Field(default_factory=list, title="Objects")
    thought: str = Field("", title="Thought")
    target_object: str | None = Field(None, title="Target Object")
    analysis_of_action: str = Field("", title="Analysis of action")
    action: str | None = Field(None, title="Action")
    output: Literal["go", "stop"] = Field(title="Output")
    answer: str | None = Field(None, title="Answer")

    @field_validator("output", mode="before")
    @classmethod
    def _output(cls, v):
        words = re.sub(r"[^a-z]", " ", str(v).lower()).split()
        for w in words:  # the first decisive word: "go. Let me know when it is done" is a go
            if w in ("stop", "yes", "done", "completed"):
                return "stop"
            if w in ("go", "continue", "no"):
                return "go"
        return v

    @field_validator("action", mode="before")
    @classmethod
    def _action(cls, v):
        if v is None or str(v).strip().lower() in ("", "none", "n/a", "-"):
            return None
        word = action_word(str(v))
        if word is None:
            raise ValueError(f"{v!r} names none of the actions {', '.join(ACTIONS)}")
        return word

    @model_validator(mode="after")
    def _consistent(self):
        if self.output == "stop" and not (self.answer and self.answer.strip()):
            raise ValueError("Output is stop but no Answer was given")
        if self.output == "go" and self.action is None:
            raise ValueError(f"Output is go but no Action was given (one of {', '.join(ACTIONS)})")
        if self.output == "go" and self.action != "observe" and not (self.target_object or "").strip():
            raise ValueError("Output is go but no Target Object was given")
        return self


class PushChoice(BaseModel):
    """The push policy's reply: one of the offered push lines."""

    thought: str = Field("", title="Thought")
    push_line: str = Field(title="Push line")

    @field_validator("push_line", mode="before")
    @classmethod
    def _line(cls, v):
        m = re.search(r"\b[PD]\s*(\d+)", str(v), re.IGNORECASE) or re.fullmatch(r"\s*(\d+)\s*", str(v))
        return f"P{int(m.group(1))}" if m else v


def _keypoint(v):
    m = re.search(r"\bP\s*(\d+)", str(v), re.IGNORECASE) or re.fullmatch(r"\s*(\d+)\s*", str(v))
    return f"P{int(m.group(1))}" if m else v


def _xy(v) -> tuple[float, float]:
    if isinstance(v, (list, tuple)) and len(v) == 2:
        return float(v[0]), float(v[1])
    if isinstance(v, dict):
        keys = {k.lower().replace("vertex_", ""): val for k, val in v.items()}
        return float(keys["x"]), float(keys["y"])
    nums = re.findall(r"[-+]?\d+(?:\.\d+)?", str(v))
    if len(nums) != 2:
        raise ValueError(f"{v!r} is not a grid location [x; y]")
    return float(nums[0]), float(nums[1])


class GraspChoice(BaseModel):
    """The grasp policy's reply: a keypoint on the target and a place location on the 5x5 grid."""

    thought: str = Field("", title="Thought")
    keypoint: str = Field(title="Keypoint")
    place: tuple[float, float] = Field(title="Place")

    _kp = field_validator("keypoint", mode="before")(classmethod(lambda cls, v: _keypoint(v)))

    @field_validator("place", mode="before")
    @classmethod
    def _place(cls, v):
        return _xy(v)


class LiftChoice(BaseModel):
    """The lift policy's reply: the keypoint to grasp the target at."""

    thought: str = Field("", title="Thought")
    keypoint: str = Field(title="Keypoint")

    _kp = field_validator("keypoint", mode="before")(classmethod(lambda cls, v: _keypoint(v)))


class ObserveChoice(BaseModel):
    """The observe policy's reply: a vertex of the 3-D cube and an orientation."""

    thought: str = Field("", title="Thought")
    vertex_x: float = Field(title="vertex_x")
    vertex_y: float = Field(title="vertex_y")
    vertex_z: int = Field(title="vertex_z")
    orient_x: int = Field(title="orient_x")

    @field_validator("vertex_z", "orient_x", mode="before")
    @classmethod
    def _int(cls, v):
        m = re.search(r"-?\d+", str(v))
        return int(m.group(0)) if m else v

    @model_validator(mode="after")
    def _ranges(self):
        if self.vertex_z not in (0, 1, 2):
            raise ValueError(f"vertex_z must be 0, 1 or 2, got {self.vertex_z}")
        if self.orient_x not in (0, 1, 2):
            raise ValueError(f"orient_x must be 0, 1 or 2, got {self.orient_x}")
        return self

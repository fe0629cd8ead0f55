"""Segmentation by text: the VLM names a target ("the black eraser"), a segmenter returns its mask.

Two implementations of :class:`Segmenter`:

* :class:`SimSegmenter` — for the simulator: the rendered segmentation gives
  exact masks; the free-text descriptor is grounded to one object by
  sentence embeddings (the packaged all-MiniLM-L6-v2) between the descriptor
  and each visible object's name and descriptions, plus colour words. It
  returns only what that image shows of the object.
* ``GroundedSAMSegmenter`` (``zsip.perception.grounded_sam``) — for real
  images: GroundingDINO boxes, SAM masks, through ``transformers``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from zsip.embedding import embed
from zsip.errors import ZsipError
from zsip.types import Frame


@dataclass
class Segment:
    """One object found for a descriptor: its visible mask, a score in [0, 1], and what it was taken to be."""

    mask: np.ndarray  # HxW bool
    score: float
    label: str
    box: tuple[float, float, float, float] | None = None  # x0, y0, x1, y1 in pixels

    @property
    def area(self) -> int:
        return int(self.mask.sum())


class UnknownObjectError(ZsipError):
    """A descriptor that matches nothing in the image; the message lists what is visible."""

    def __init__(self, descriptor: str, visible: list[str], detail: str = ""):
        self.descriptor, self.visible = descriptor, visible
        names = ", ".join(visible) if visible else "nothing segmentable"
        super().__init__(f"no visible object matches {descriptor!r}{detail}; visible objects: {names}")


@runtime_checkable
class Segmenter(Protocol):
    """Text descriptor + image -> masks, best first (an empty list is never returned: it raises instead)."""

    def segment(self, frame: Frame | np.ndarray, descriptor: str) -> list[Segment]: ...


# ------------------------------------------------------------------ colours
#: colour words a VLM uses, as RGB; an object's colour is its largest solid part's
COLOURS = {
    "black": (25, 25, 28), "white": (240, 240, 236), "grey": (140, 140, 145), "gray": (140, 140, 145),
    "silver": (190, 192, 198), "red": (200, 30, 30), "green": (40, 160, 60), "blue": (30, 70, 200),
    "yellow": (235, 200, 30), "orange": (235, 130, 30), "brown": (110, 70, 40), "beige": (200, 170, 120),
    "pink": (230, 130, 170), "purple": (120, 50, 160),
}
_ALIASES = {"gray": "grey", "silver": "grey", "beige": "brown"}


def colour_name(rgb) -> str:
    """The nearest colour word to ``rgb`` (0-255)."""
    rgb = np.asarray(rgb, float)
    name = min(COLOURS, key=lambda k: float(np.sum((np.asarray(COLOURS[k], float) - rgb) ** 2)))
    return _ALIASES.get(name, name)


def colour_words(text: str) -> set[str]:
    words = set(re.findall(r"[a-z]+", text.lower()))
    return {_ALIASES.get(w, w) for w in words if w in COLOURS}


@dataclass(frozen=True)
class ObjectInfo:
    """What the segmenter knows of a scene object: its label, the phrases that describe it, its colour."""

    label: str
    phrases: tuple[str, ...]
    colour: str | None = None

    @classmethod
    def from_spec(cls, spec) -> ObjectInfo:
        phrases = (spec.name.replace("_", " "), *[p.strip() for p in spec.description.split(",") if p.strip()])
        solid = [p for p in spec.parts if p.collide and p.image is None] or list(spec.parts)
        biggest = max(solid, key=lambda p: float(np.prod(p.size)))
        return cls(spec.name, phrases, colour_name(np.asarray(biggest.rgba[:3]) * 255))


_STOP = re.compile(r"\b(the|a|an|this|that|object|thing|item)\b")


class SimSegmenter:
    """Grounds a descriptor to a rendered object and returns the object's visible mask.

    Score of an object = best cosine similarity between the descriptor (colour
    words removed, and in full) and the object's phrases, plus ``colour_bonus``
    when a colour word of the descriptor is the object's colour and minus
    ``colour_penalty`` when the descriptor names only other colours. Objects
    with fewer than ``min_pixels`` visible pixels are not candidates. The best
    object must score at least ``threshold`` (0.45: paraphrases of the task
    objects score 0.5-0.9, unrelated words 0.0-0.35).
    """

    def __init__(self, objects: dict[str, ObjectInfo], threshold: float = 0.45, colour_bonus: float = 0.15,
                 colour_penalty: float = 0.25, min_pixels: int = 20):
        self.objects = objects
        self.threshold = threshold
        self.colour_bonus = colour_bonus
        self.colour_penalty = colour_penalty
        self.min_pixels = min_pixels

    @classmethod
    def for_world(cls, world, **kw) -> SimSegmenter:
        return cls({n: ObjectInfo.from_spec(s) for n, s in world.objects.items()}, **kw)

    def scores(self, descriptor: str, candidates: list[str]) -> dict[str, float]:
        colours = colour_words(descriptor)
        core = _STOP.sub(" ", " ".join(w for w in re.findall(r"[a-z0-9]+", descriptor.lower())
                                      if _ALIASES.get(w, w) not in colours))
        queries = [q for q in {descriptor.strip().lower(), " ".join(core.split())} if q]
        out = {}
        for name in candidates:
            info = self.objects[name]
            sims = [float(embed(q) @ embed(p)) for q in queries for p in info.phrases]
            score = max(sims)
            if colours and info.colour:
                score += self.colour_bonus if info.colour in colours else -self.colour_penalty
            out[name] = score
        return out

    def segment(self, frame: Frame | np.ndarray, descriptor: str) -> list[Segment]:
        if not isinstance(frame, Frame):
            raise ZsipError("SimSegmenter needs a rendered Frame (with its segmentation); "
                            "for a plain image use GroundedSAMSegmenter")
        if not descriptor or not descriptor.strip():
            raise UnknownObjectError(descriptor, self.visible(frame), " (the descriptor is empty)")
        visible = self.visible(frame)
        if not visible:
            raise UnknownObjectError(descriptor, [])
        scores = self.scores(descriptor, visible)
        ranked = sorted(scores, key=scores.get, reverse=True)
        best = ranked[0]
        if scores[best] < self.threshold:
            raise UnknownObjectError(descriptor, visible, f" (closest: {best}, score {scores[best]:.2f})")
        out = []
        for name in ranked:
            if scores[name] < self.threshold:
                break
            mask = self._visible_mask(frame, name)
            ys, xs = np.nonzero(mask)
            out.append(Segment(mask, float(np.clip(scores[name], 0, 1)), name,
                               (float(xs.min()), float(ys.min()), float(xs.max()), float(ys.max()))))
        return out

    def visible(self, frame: Frame) -> list[str]:
        """Objects with at least ``min_pixels`` visible in ``frame``."""
        counts = np.bincount(frame.seg.ravel(), minlength=len(frame.labels))
        out = []
        for name in self.objects:
            if self._visible_mask(frame, name, counts=counts) >= self.min_pixels:
                out.append(name)
        return out

    def _visible_mask(self, frame: Frame, name: str, counts=None):
        """The object's pixels, its labelled faces (e.g. its text) included; with ``counts``, just how many."""
        ids = [i for i, lab in enumerate(frame.labels) if lab == name or lab.startswith(name + "/")]
        if counts is not None:
            return int(sum(counts[i] for i in ids if i < len(counts)))
        return np.isin(frame.seg, ids)

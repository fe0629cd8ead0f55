"""MOKA-style baseline: mark-based visual prompting on a fixed, lettered image grid.

MOKA (Liu et al., "MOKA: Open-World Robotic Manipulation through Mark-Based
Visual Prompting", 2024) marks the image and lets the VLM answer by naming
marks. This baseline follows it as far as the ZS-IP benchmark's actions go:

* the current cam1 image is covered by an IMAGE-ANCHORED 5x5 grid of tiles —
  columns A-E left to right, rows 1-5 top to bottom, tiles named like "C3";
  the grid is fixed to the image frame, not to the table (unlike ZS-IP's
  marker-anchored table grid);
* candidate keypoints P1..P5 on the segmented target: farthest point samples
  of its boundary and its centroid (:func:`zsip.perception.keypoints.grasp_keypoints`);
* push — the VLM names a pre-contact tile and a post-contact tile; both tile
  centres are cast onto the horizontal plane at the push height
  (:func:`zsip.agent.policy.push_height` of the target's top);
* grasp — a keypoint (grasped as ZS-IP grasps one, :func:`zsip.agent.policy.grasp_to_3d`)
  and a place tile, whose centre is cast onto the surface seen there (the
  table, or a box's floor, read from depth);
* lift — a keypoint;
* no camera moves (``observe`` raises :class:`~zsip.agent.policy.PolicyError`)
  and no memory: every step is asked afresh (``AgentConfig(use_memory=False)``).

Free table (issue 18): a tile whose centre lies within
:data:`~zsip.perception.obstacles.FREE_RADIUS_M` (1 cm)
of another object is not offered, neither to start or end a push nor to put
the object down (the prompt's list of tiles names only the offered ones; the
image still shows all 25). Other objects are
:func:`zsip.perception.obstacles.obstacle_mask` from depth above the table,
the target left out (``PlanStep.obstacles(..., listed=False)``: depth only,
so that an open box's floor stays a place to put things) — what every method
gets, never the simulator's segmentation.

A tile or keypoint that was not offered is re-asked with the valid options.
Each decision is a typed question (:mod:`zsip.agent.questions.marks`): a tile
means its centre in 3-D (on the push plane, or on the surface seen there for
a place), a keypoint its grasp point and yaw.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from zsip.agent.policy import PlanStep, Policy, PolicyError, QuestionHandler
from zsip.agent.questions import MokaGraspQuestion, MokaLiftQuestion, MokaPushQuestion, Option, Picture
from zsip.agent.questions.zsip import keypoint_options
from zsip.baselines.methods import Method, register_method
from zsip.perception.geometry import point_on_plane
from zsip.perception.keypoints import Keypoint, grasp_keypoints
from zsip.perception.obstacles import free_at, free_radius_px
from zsip.perception.overlay import GRID_COLOUR, Canvas, keypoints_onto
from zsip.perception.to3d import grasp_to_3d, object_top, push_height, surface_point

COLUMNS = "ABCDE"
ROWS = 5
TILE_COLOUR = (255, 230, 80)

# ------------------------------------------------------------------ the tile grid
@dataclass(frozen=True)
class TileGrid:
    """The image-anchored grid: ``len(COLUMNS)`` x ``ROWS`` tiles over a ``width`` x ``height`` image.

    Pixels follow :mod:`zsip.types`: the top-left pixel's centre is (0, 0),
    so the image spans [-0.5, width - 0.5] x [-0.5, height - 0.5].
    """

    width: int
    height: int
    columns: str = COLUMNS
    rows: int = ROWS

    @property
    def tile_w(self) -> float:
        return self.width / len(self.columns)

    @property
    def tile_h(self) -> float:
        return self.height / self.rows

    def names(self) -> list[str]:
        """All tiles, row by row: A1, B1, ..., E1, A2, ..., E5."""
        return [f"{c}{r}" for r in range(1, self.rows + 1) for c in self.columns]

    def index(self, name: str) -> tuple[int, int]:
        """(column, row), 0-based, of a tile name such as ``"C3"``."""
        m = re.fullmatch(r"\s*([A-Za-z])\s*(\d+)\s*", str(name))
        if not m:
            raise ValueError(f"{name!r} is not a tile name like C3")
        col, row = self.columns.find(m.group(1).upper()), int(m.group(2)) - 1
        if col < 0 or not 0 <= row < self.rows:
            raise ValueError(f"{name!r} is not one of the tiles {self.columns[0]}1..{self.columns[-1]}{self.rows}")
        return col, row

    def box(self, name: str) -> tuple[float, float, float, float]:
        """Pixel bounds (x0, y0, x1, y1) of a tile."""
        col, row = self.index(name)
        return (col * self.tile_w - 0.5, row * self.tile_h - 0.5,
                (col + 1) * self.tile_w - 0.5, (row + 1) * self.tile_h - 0.5)

    def centre(self, name: str) -> tuple[float, float]:
        x0, y0, x1, y1 = self.box(name)
        return ((x0 + x1) / 2, (y0 + y1) / 2)

    def tile_at(self, xy) -> str:
        """The tile containing pixel ``xy``; a pixel off the image gives the nearest tile (also its centre's)."""
        x, y = float(xy[0]), float(xy[1])
        col = int(np.clip(np.floor((x + 0.5) / self.tile_w), 0, len(self.columns) - 1))
        row = int(np.clip(np.floor((y + 0.5) / self.tile_h), 0, self.rows - 1))
        return f"{self.columns[col]}{row + 1}"

    def distances(self, xy) -> list[float]:
        """Pixel distance from ``xy`` to every tile centre, in :meth:`names` order."""
        p = np.asarray(xy, float)
        return [float(np.linalg.norm(np.asarray(self.centre(n)) - p)) for n in self.names()]


def tiles_onto(cv: Canvas, tiles: TileGrid, priority: int = 0) -> None:
    """The tile grid's lines on ``cv`` and each tile's name inside its tile, top-left where it is free."""
    h, w = cv.h, cv.w
    for i in range(1, len(tiles.columns)):
        x = i * tiles.tile_w - 0.5
        cv.line((x, 0), (x, h - 1), GRID_COLOUR, 1, casing=False)
    for j in range(1, tiles.rows):
        y = j * tiles.tile_h - 0.5
        cv.line((0, y), (w - 1, y), GRID_COLOUR, 1, casing=False)
    for name in tiles.names():
        x0, y0, x1, y1 = tiles.box(name)
        cv.label(name, tiles.centre(name), "tile", "tile", region=(max(x0, 0.0) + 1, max(y0, 0.0) + 1, x1 - 1, y1 - 1),
                 priority=priority)


def draw_tiles(rgb: np.ndarray, tiles: TileGrid) -> np.ndarray:
    """``rgb`` with the tile grid's lines and each tile's name in its top-left corner (or where it is free)."""
    cv = Canvas(rgb)
    tiles_onto(cv, tiles)
    return cv.finish()


@dataclass
class MokaMarks:
    """What one MOKA prompt shows: the marked image, its tiles, the keypoints on the target and its mask."""

    image: np.ndarray
    tiles: TileGrid
    keypoints: list[Keypoint]
    mask: np.ndarray

    def keypoint_options(self) -> list[str]:
        return [f"P{kp.index}" for kp in self.keypoints]

    def tile_options(self) -> list[str]:
        return self.tiles.names()

    def keypoint(self, name: str) -> Keypoint:
        return self.keypoints[self.keypoint_options().index(name)]


def mark(rgb: np.ndarray, mask: np.ndarray) -> MokaMarks:
    """The MOKA marks on ``rgb``: the 5x5 tile grid, the target's outline and its keypoints P1..P5."""
    tiles = TileGrid(rgb.shape[1], rgb.shape[0])
    try:
        kps = grasp_keypoints(mask)
    except ValueError as exc:
        raise PolicyError(f"no keypoints on the target: {exc}") from exc
    cv = Canvas(rgb, mask)  # one placement for the tile names and the keypoint labels together
    tiles_onto(cv, tiles)  # tile names first: each must stay in its tile; keypoint labels can move, with leaders
    keypoints_onto(cv, kps, mask, priority=1)
    return MokaMarks(cv.finish(), tiles, kps, np.asarray(mask, bool))


# ------------------------------------------------------------------ prompts
_COMMON = (
    "You are the motion planner of a robot arm with a parallel gripper, using mark-based visual prompting. "
    "The image from the robot's wrist camera is marked: a grid of 5 x 5 lettered tiles is drawn over the whole "
    "image (columns A to E from left to right, rows 1 to 5 from top to bottom; a tile is named by its column "
    "and row, for example C3), the target object is outlined in green, and candidate keypoints P1 to P5 are "
    "drawn on it (boundary points and its centre). Answer only by naming the marks.\n"
)
PROMPTS = {
    "push": _COMMON + (
        "The robot will push the target object in a straight line at the object's height, to move it out of "
        "the way so that what the question asks about becomes visible. Choose the pre-contact tile (where the "
        "fingertip starts, just beside the object, on the side it is pushed from) and the post-contact tile "
        "(where the push ends). The push runs from the centre of one tile to the centre of the other.\n"
        "Tiles: {tiles}\n"
        "Reply in exactly this format:\n- Thought: <one sentence>\n- Pre-contact tile: <tile>\n"
        "- Post-contact tile: <tile>"),
    "grasp": _COMMON + (
        "The robot will grasp the target object from above at one keypoint and put it down elsewhere, so that "
        "what the question asks about becomes visible. Choose the keypoint to grasp and the tile to put the "
        "object down on (its centre).\n"
        "Keypoints: {keypoints}\nTiles: {tiles}\n"
        "Reply in exactly this format:\n- Thought: <one sentence>\n- Keypoint: <keypoint>\n- Place tile: <tile>"),
    "lift": _COMMON + (
        "The robot will grasp the target object from above at one keypoint and hold its underside up to a "
        "second, fixed camera. Choose the keypoint to grasp.\n"
        "Keypoints: {keypoints}\n"
        "Reply in exactly this format:\n- Thought: <one sentence>\n- Keypoint: <keypoint>"),
}


def moka_prompt(kind: str, marks: MokaMarks, tiles: tuple[Option, ...] | None = None) -> str:
    """The prompt of ``kind``, listing the offered ``tiles`` (all of them when None) and the keypoints."""
    names = marks.tile_options() if tiles is None else [o.id for o in tiles]
    return (PROMPTS[kind].replace("{tiles}", ", ".join(names))
            .replace("{keypoints}", ", ".join(marks.keypoint_options())))


# ------------------------------------------------------------------ the handlers
def _content(step: PlanStep, marks: MokaMarks) -> tuple:
    """MOKA's user turn: the query and the analyser's reason, then the one marked image (no memory)."""
    a = step.analysis
    text = [f"Task / question: {step.query}", f"Current time step: {step.t}",
            f"Target Object: {a.target_object or '-'}",
            f"Why this action: {a.analysis_of_action or a.thought or '-'}"]
    return ("\n".join(text), Picture("Marked image:", marks.image))


def free_tiles(step: PlanStep, marks: MokaMarks, label: str | None = None) -> list[str]:
    """The tiles whose centre is free table: no other object within 1 cm (all, if none is)."""
    obstacles = step.obstacles(marks.mask, label, listed=False)
    centres = [marks.tiles.centre(n) for n in marks.tiles.names()]
    ok = free_at(obstacles, centres, free_radius_px(step.frame, marks.mask))
    names = [n for n, f in zip(marks.tiles.names(), ok) if f]
    return names or marks.tiles.names()


def _tiles(marks: MokaMarks, point_of, offered: list[str] | None = None) -> tuple[Option, ...]:
    """The ``offered`` tiles (all by default) as options meaning ``point_of(tile centre pixel)`` (None off any plane)."""
    out = []
    for name in marks.tiles.names() if offered is None else offered:
        c = marks.tiles.centre(name)
        try:
            p = tuple(float(v) for v in point_of(c))
        except ValueError:
            p = None
        out.append(Option(name, p, f"tile {name}", 0, c))
    return tuple(out)


class MokaLiftHandler(QuestionHandler):
    kind = "lift"

    def marks(self, step: PlanStep):
        mask, label = step.target()
        marks = mark(step.frame.rgb, mask)
        grasps = [grasp_to_3d(kp.xy, kp.kind, step.frame, mask, step.config.inward_m) for kp in marks.keypoints]
        return marks, label, keypoint_options(marks.keypoints, grasps, 0)

    def question(self, step: PlanStep):
        marks, label, kps = self.marks(step)
        q = MokaLiftQuestion(moka_prompt(self.kind, marks), _content(step, marks), step.frame, label, kps)
        return q, {"moka": marks.image}, label


class MokaGraspHandler(MokaLiftHandler):
    kind = "grasp"

    def question(self, step: PlanStep):
        marks, label, kps = self.marks(step)
        tiles = _tiles(marks, lambda px: surface_point(step.frame, px), free_tiles(step, marks, label))
        q = MokaGraspQuestion(moka_prompt(self.kind, marks, tiles), _content(step, marks), step.frame, label, kps,
                              tiles)
        return q, {"moka": marks.image}, label


class MokaPushHandler(QuestionHandler):
    kind = "push"

    def question(self, step: PlanStep):
        mask, label = step.target()
        marks = mark(step.frame.rgb, mask)
        z = push_height(object_top(step.frame, mask))
        tiles = _tiles(marks, lambda px: (*point_on_plane(px, step.frame.camera, z)[:2], z),
                       free_tiles(step, marks, label))
        q = MokaPushQuestion(moka_prompt(self.kind, marks, tiles), _content(step, marks), step.frame, label, tiles)
        return q, {"moka": marks.image}, label


class MokaPolicy(Policy):
    """MOKA's mark-based prompting as a policy of the loop: push, grasp and lift; no camera moves."""

    name = "MOKA"
    handlers = (MokaPushHandler, MokaGraspHandler, MokaLiftHandler)


register_method(Method("moka", "MOKA-style mark-based visual prompting: 5x5 image-anchored lettered tiles and "
                       "keypoints P1..P5, no memory, no camera moves", actions=("push", "grasp", "lift"),
                       use_memory=False, policy=MokaPolicy))

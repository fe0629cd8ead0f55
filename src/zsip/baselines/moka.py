"""MOKA-style baseline: mark-based visual prompting with keypoints and a fixed, lettered image grid.

MOKA (Liu, Fang et al., "MOKA: Open-World Robotic Manipulation through
Mark-Based Visual Prompting", 2024; code ``moka-manipulation/moka``) marks
the image and lets the VLM describe a motion by naming marks
(``prompts/visual_prompt_planner/select_motion.txt``,
``moka/planners/visual_prompt_utils.py``). This baseline follows it as far
as the benchmark's actions go:

* the current cam1 image carries an IMAGE-ANCHORED 5x5 grid of tiles —
  columns a-e left to right, rows 1-5 bottom to top, tiles named like "c3" —
  fixed to the image frame, not to the table (unlike ZS-IP's marker grid);
* candidate keypoints, six per object (the centre first, then five
  farthest-point samples of the boundary, top to bottom): red P1..P6 on
  'object_grasped', blue Q1..Q6 on 'object_unattached';
* push — nothing is grasped and the target is 'object_unattached': the VLM
  names a target (contact) keypoint Q on it and pre- and post-contact tiles;
  the fingers go pre-tile centre -> Q -> post-tile centre at the push height
  (:class:`~zsip.agent.questions.ContactPush`); the two tiles may be the same;
* grasp — a grasp keypoint P on the target, and its place: a keypoint Q on
  the receptacle the task names ("... inside the cardboard box"), cast onto
  the surface seen there, or a free tile whose centre is cast onto the
  surface seen there (table, or a box's floor, from depth);
* lift — a grasp keypoint P;
* no camera moves (``observe`` raises :class:`~zsip.agent.policy.PolicyError`)
  and no memory: every step is asked afresh (``AgentConfig(use_memory=False)``);
* in-context examples (method ``moka``; ``moka-zero-shot`` has none): before
  the image, one worked example of the same action — the image marked the
  same way for the expert's first step of another task on a held-out seed,
  and the JSON response a demonstrator gives (the option nearest the expert's
  action, chosen as the oracle chooses), as MOKA's ``request_gpt_incontext``
  sends example images and responses.

Free table (issue 18): a tile whose centre lies within 1 cm of another
object (depth above the table, the target left out) is not offered as a
waypoint or a place; the prompt lists only the offered tiles.

A mark that was not offered is re-asked with the valid options. Where this
differs from the original and from the paper's adaptation, and which way
each difference leans: ``src/zsip/baselines/DEVIATIONS.md``.
"""

from __future__ import annotations

import functools
import json
import re
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from zsip.agent.memory import prompt
from zsip.agent.policy import PlanStep, Policy, PolicyError, QuestionHandler, find_target, picture_index
from zsip.agent.questions import MokaGraspQuestion, MokaLiftQuestion, MokaPushQuestion, Option, Picture
from zsip.agent.questions.zsip import keypoint_options
from zsip.baselines.methods import Method, register_method
from zsip.perception.geometry import point_on_plane
from zsip.perception.keypoints import Keypoint, grasp_keypoints
from zsip.perception.obstacles import free_at, free_radius_px
from zsip.perception.overlay import GRID_COLOUR, Canvas, PlateStyle, keypoints_onto
from zsip.perception.to3d import grasp_to_3d, object_top, push_height, surface_point

COLUMNS = "abcde"
ROWS = 5
N_KEYPOINTS = 6  # the original's num_candidate_keypoints: the centre and five boundary points
TILE_COLOUR = (255, 230, 80)
P_COLOUR, Q_COLOUR = (235, 45, 45), (45, 110, 255)  # the original's red P (grasped) and blue Q (acted on)
P_PLATE = PlateStyle((255, 225, 225), (0, 0, 0), P_COLOUR)
Q_PLATE = PlateStyle((220, 232, 255), (0, 0, 0), Q_COLOUR)
EXAMPLE_SEED = 1000  # held out: the benchmark uses seeds 0-9
#: where an example of each action comes from: the first of these tasks that is not the one being run
EXAMPLE_TASKS = {"push": ("task1", "task2"), "grasp": ("task4", "task5"), "lift": ("task6",)}


# ------------------------------------------------------------------ the tile grid
@dataclass(frozen=True)
class TileGrid:
    """The image-anchored grid: ``len(COLUMNS)`` x ``ROWS`` tiles over a ``width`` x ``height`` image.

    Columns a.. left to right, rows 1.. from the BOTTOM (the original's
    convention). Pixels follow :mod:`zsip.types`: the top-left pixel's centre
    is (0, 0), so the image spans [-0.5, width - 0.5] x [-0.5, height - 0.5].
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
        """All tiles in reading order, top row first: a5, b5, ..., e5, a4, ..., e1."""
        return [f"{c}{r}" for r in range(self.rows, 0, -1) for c in self.columns]

    def index(self, name: str) -> tuple[int, int]:
        """(column, row from the top), 0-based, of a tile name such as ``"c3"``."""
        m = re.fullmatch(r"\s*([A-Za-z])\s*(\d+)\s*", str(name))
        if not m:
            raise ValueError(f"{name!r} is not a tile name like c3")
        col, row = self.columns.find(m.group(1).lower()), int(m.group(2))
        if col < 0 or not 1 <= row <= self.rows:
            raise ValueError(f"{name!r} is not one of the tiles {self.columns[0]}1..{self.columns[-1]}{self.rows}")
        return col, self.rows - row

    def box(self, name: str) -> tuple[float, float, float, float]:
        """Pixel bounds (x0, y0, x1, y1) of a tile."""
        col, row = self.index(name)
        return (col * self.tile_w - 0.5, row * self.tile_h - 0.5,
                (col + 1) * self.tile_w - 0.5, (row + 1) * self.tile_h - 0.5)

    def centre(self, name: str) -> tuple[float, float]:
        x0, y0, x1, y1 = self.box(name)
        return ((x0 + x1) / 2, (y0 + y1) / 2)

    def tile_at(self, xy) -> str:
        """The tile containing pixel ``xy``; a pixel off the image gives the nearest tile."""
        x, y = float(xy[0]), float(xy[1])
        col = int(np.clip(np.floor((x + 0.5) / self.tile_w), 0, len(self.columns) - 1))
        row = int(np.clip(np.floor((y + 0.5) / self.tile_h), 0, self.rows - 1))
        return f"{self.columns[col]}{self.rows - row}"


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


def moka_keypoints(mask: np.ndarray) -> list[Keypoint]:
    """The original's candidates: the centre first (1), then five farthest boundary points, top to bottom."""
    try:
        kps = grasp_keypoints(mask, n_boundary=N_KEYPOINTS - 1)
    except ValueError as exc:
        raise PolicyError(f"no keypoints on the object: {exc}") from exc
    centre, boundary = kps[-1], sorted(kps[:-1], key=lambda k: k.xy[1])
    return [Keypoint(1, centre.xy, centre.kind), *(Keypoint(i + 2, k.xy, k.kind) for i, k in enumerate(boundary))]


@dataclass
class MokaMarks:
    """What one MOKA prompt shows: the marked image, its tiles, P keypoints (grasped), Q keypoints (acted on)."""

    image: np.ndarray
    tiles: TileGrid
    p: list[Keypoint]
    q: list[Keypoint]
    mask: np.ndarray


def mark(rgb: np.ndarray, mask: np.ndarray, grasped: bool, unattached: np.ndarray | None = None) -> MokaMarks:
    """The MOKA marks on ``rgb``: the 5x5 tiles, the target's outline, and its keypoints — P1..P6 when it is
    grasped, else Q1..Q6 — with Q1..Q6 on ``unattached`` (a receptacle's mask) when it is grasped."""
    tiles = TileGrid(rgb.shape[1], rgb.shape[0])
    own = moka_keypoints(mask)
    other = moka_keypoints(unattached) if grasped and unattached is not None else []
    cv = Canvas(rgb, mask)  # one placement for the tile names and the keypoint labels together
    tiles_onto(cv, tiles)  # tile names first: each must stay in its tile; keypoint labels can move, with leaders
    if grasped:
        keypoints_onto(cv, own, mask, priority=1, prefix="P", colour=P_COLOUR, plate_style=P_PLATE)
        if other:
            keypoints_onto(cv, other, unattached, priority=1, prefix="Q", colour=Q_COLOUR, plate_style=Q_PLATE)
    else:
        keypoints_onto(cv, own, mask, priority=1, prefix="Q", colour=Q_COLOUR, plate_style=Q_PLATE)
    return MokaMarks(cv.finish(), tiles, own if grasped else [], other if grasped else own, np.asarray(mask, bool))


# ------------------------------------------------------------------ the receptacle the task names
_TO = {"into", "inside", "onto", "in", "on"}
_STOP = {"and", "or", "but", "keeping", "keep", "behind", "under", "beneath", "below", "with", "so", "to", "of",
         "at", "from", "next", "near", "beside", "while", "that", "which", "where", "then", *_TO}
_ARTICLES = {"the", "a", "an", "this", "that", "its", "their"}


def receptacle_phrase(query: str) -> str | None:
    """The object a task puts things in or on, as the instruction names it ("... inside the cardboard box" ->
    "cardboard box"): the words after the last into/inside/onto/in/on, up to a stop word; None when there is none.

    MOKA's planner names this 'object_unattached' from the instruction; the loop's analyser names only the
    object to act on, so it is read from the instruction here.
    """
    words = re.findall(r"[A-Za-z][A-Za-z-]*|[,.;:!?]", query.lower())
    found = None
    for i, w in enumerate(words):
        if w not in _TO:
            continue
        phrase = []
        for v in words[i + 1:]:
            if v in _ARTICLES and not phrase:
                continue
            if not v[0].isalpha() or v in _STOP or len(phrase) == 3:
                break
            phrase.append(v)
        if phrase:
            found = " ".join(phrase)
    return found


def find_receptacle(step: PlanStep, label: str) -> tuple[str, np.ndarray, str] | None:
    """(phrase, mask, label) of the receptacle the query names, when the segmenter finds it and it is not the
    target; else None."""
    phrase = receptacle_phrase(step.query)
    if phrase is None:
        return None
    try:
        mask, found = find_target(step.segmenter, step.frame, phrase)
    except PolicyError:
        return None
    return None if found == label else (phrase, mask, found)


# ------------------------------------------------------------------ the prompt
_FIELDS = {
    "push": ("    - 'reasoning': your step-by-step reasoning.\n"
             "    - 'target_keypoint': the point on 'object_unattached' the fingers touch: one of {contacts}.\n"
             "    - 'target_tile': the tile 'target_keypoint' is in: one of the 25 tiles a1 to e5.\n"
             "    - 'pre_contact_tile': the tile 'pre_contact_waypoint' should be in: one of {tiles}.\n"
             "    - 'post_contact_tile': the tile 'post_contact_waypoint' should be in: one of {tiles}."),
    "grasp": ("    - 'reasoning': your step-by-step reasoning.\n"
              "    - 'grasp_keypoint': one of {keypoints}.\n"
              "    - 'target_keypoint': where 'object_grasped' is put down, on 'object_unattached': one of "
              "{contacts}; '' when 'object_unattached' is ''.\n"
              "    - 'target_tile': the tile 'target_keypoint' is in; '' when 'target_keypoint' is ''.\n"
              "    - 'pre_contact_tile': the tile 'pre_contact_waypoint' should be in, where 'object_grasped' is "
              "put down when 'target_keypoint' is '': one of {tiles}."),
    "lift": ("    - 'reasoning': your step-by-step reasoning.\n"
             "    - 'grasp_keypoint': one of {keypoints}."),
}
_KEYPOINTS = {"push": "'target_keypoint'", "grasp": "'grasp_keypoint' and 'target_keypoint'",
              "lift": "'grasp_keypoint'"}
_NEXT = {
    "push": ("Next, say which tile 'target_keypoint' is in ('target_tile'). Then choose 'pre_contact_tile' and "
             "'post_contact_tile' so that the motion 'pre_contact_waypoint' -> 'target_keypoint' -> "
             "'post_contact_waypoint' follows 'motion_direction' and makes the right contact. "),
    "grasp": ("Next, say which tile 'target_keypoint' is in ('target_tile'), or, when 'object_unattached' is '', "
              "choose 'pre_contact_tile', the free tile to put the object down in. "),
    "lift": "",
}


def moka_prompt(kind: str, contacts=(), tiles=(), keypoints=(), examples: bool = False) -> str:
    """The system prompt for ``kind`` (push, grasp, lift), listing the offered marks."""
    fields = (_FIELDS[kind].replace("{contacts}", ", ".join(o.id for o in contacts) or "none")
              .replace("{tiles}", ", ".join(o.id for o in tiles)).replace("{keypoints}", ", ".join(o.id for o in keypoints)))
    ex = ("    - Worked examples before the image: each an image marked the same way and the response given for it.\n"
          if examples else "")
    return (prompt("moka").replace("{fields}", fields).replace("{keypoints}", _KEYPOINTS[kind])
            .replace("{next}", _NEXT[kind]).replace("{examples}", ex))


def task_info(step: PlanStep, kind: str, target: str, receptacle: str | None) -> str:
    """MOKA's task dictionary, from the analyser's choice (it plays MOKA's planner)."""
    a = step.analysis
    info = {"instruction": f"{kind} the {target}, so that this can be answered or done: {step.query}",
            "object_grasped": target if kind in ("grasp", "lift") else "",
            "object_unattached": target if kind == "push" else (receptacle or "") if kind == "grasp" else "",
            "motion_direction": a.analysis_of_action or ""}
    return f"Task: {json.dumps(info)}"


# ------------------------------------------------------------------ the handlers
def free_tiles(step: PlanStep, marks: MokaMarks, label: str | None = None) -> list[str]:
    """The tiles whose centre is free table: no other object within 1 cm (all, if none is)."""
    obstacles = step.obstacles(marks.mask, label, listed=False)
    centres = [marks.tiles.centre(n) for n in marks.tiles.names()]
    ok = free_at(obstacles, centres, free_radius_px(step.frame, marks.mask))
    names = [n for n, f in zip(marks.tiles.names(), ok) if f]
    return names or marks.tiles.names()


def _meaning(point_of, px):
    try:
        return tuple(float(v) for v in point_of(px))
    except ValueError:  # off every plane
        return None


def _tiles(marks: MokaMarks, point_of, image: int, offered: list[str] | None = None) -> tuple[Option, ...]:
    """The ``offered`` tiles (all by default) as options meaning ``point_of(tile centre pixel)`` (None off any plane)."""
    return tuple(Option(n, _meaning(point_of, marks.tiles.centre(n)), f"tile {n}", image, marks.tiles.centre(n))
                 for n in (marks.tiles.names() if offered is None else offered))


def _contacts(keypoints: list[Keypoint], point_of, image: int, on: str) -> tuple[Option, ...]:
    return tuple(Option(f"Q{kp.index}", _meaning(point_of, kp.xy), f"keypoint Q{kp.index} ({kp.kind}) on {on}", image,
                        tuple(kp.xy)) for kp in keypoints)


class MokaHandler(QuestionHandler):
    """What MOKA's three questions share: the task dictionary, the in-context examples, the marked image."""

    #: ``examples(kind) -> [(image, response)]``, set by the policy (None: zero-shot)
    examples: Callable[[str], list] | None = None

    def content(self, step: PlanStep, target: str, marks: MokaMarks, receptacle: str | None = None) -> tuple:
        parts: list = [task_info(step, self.kind, target, receptacle)]
        for n, (image, response) in enumerate(self.examples(self.kind) if self.examples else [], start=1):
            parts += [Picture(f"Example {n} image:", image), f"Example {n} response:\n{response}"]
        return (*parts, Picture("Image:" if len(parts) == 1 else "Now the current image:", marks.image))


class MokaLiftHandler(MokaHandler):
    kind = "lift"

    def grasps(self, step: PlanStep, marks: MokaMarks, mask: np.ndarray, image: int):
        gs = [grasp_to_3d(kp.xy, kp.kind, step.frame, mask, step.config.inward_m) for kp in marks.p]
        return keypoint_options(marks.p, gs, image)

    def question(self, step: PlanStep):
        mask, label = step.target()
        target = step.analysis.target_object
        marks = mark(step.frame.rgb, mask, grasped=True)
        content = self.content(step, target, marks)
        kps = self.grasps(step, marks, mask, picture_index(content, marks.image))
        system = moka_prompt(self.kind, keypoints=kps, examples=bool(self.examples))
        return MokaLiftQuestion(system, content, step.frame, label, kps), {"moka": marks.image}, label


class MokaGraspHandler(MokaLiftHandler):
    kind = "grasp"

    def question(self, step: PlanStep):
        mask, label = step.target()
        target = step.analysis.target_object
        found = find_receptacle(step, label)
        phrase, box_mask = (found[0], found[1]) if found else (None, None)
        marks = mark(step.frame.rgb, mask, grasped=True, unattached=box_mask)
        content = self.content(step, target, marks, phrase)
        image = picture_index(content, marks.image)
        kps = self.grasps(step, marks, mask, image)

        def on_surface(px):  # a place: the surface seen at the pixel (the table, or a box's floor)
            return surface_point(step.frame, px)

        tiles = _tiles(marks, on_surface, image, free_tiles(step, marks, label))
        contacts = _contacts(marks.q, on_surface, image, phrase) if found else ()
        system = moka_prompt(self.kind, contacts, tiles, kps, examples=bool(self.examples))
        q = MokaGraspQuestion(system, content, step.frame, label, kps, tiles, phrase, contacts,
                              _tiles(marks, on_surface, image) if found else ())
        return q, {"moka": marks.image}, label


class MokaPushHandler(MokaHandler):
    kind = "push"

    def question(self, step: PlanStep):
        mask, label = step.target()
        target = step.analysis.target_object
        marks = mark(step.frame.rgb, mask, grasped=False)
        z = push_height(object_top(step.frame, mask))

        def on_plane(px):  # a waypoint or contact: the point on the plane at the push height
            return (*point_on_plane(px, step.frame.camera, z)[:2], z)

        content = self.content(step, target, marks)
        image = picture_index(content, marks.image)
        tiles = _tiles(marks, on_plane, image, free_tiles(step, marks, label))
        contacts = _contacts(marks.q, on_plane, image, target)
        system = moka_prompt(self.kind, contacts, tiles, examples=bool(self.examples))
        q = MokaPushQuestion(system, content, step.frame, label, contacts, tiles, _tiles(marks, on_plane, image))
        return q, {"moka": marks.image}, label


class MokaPolicy(Policy):
    """MOKA's mark-based prompting as a policy of the loop: push, grasp and lift; no camera moves."""

    name = "MOKA"
    handlers = (MokaPushHandler, MokaGraspHandler, MokaLiftHandler)

    def __init__(self, vlm, segmenter, config=None, examples: Callable[[str], list] | None = None):
        super().__init__(vlm, segmenter, config)
        for h in self._handlers.values():
            h.examples = examples


# ------------------------------------------------------------------ in-context examples
def _way(a, b) -> str:
    """Words for the image direction from pixel ``a`` to ``b``."""
    d = np.subtract(b, a)
    if abs(d[0]) >= abs(d[1]):
        return "to the right in the image" if d[0] > 0 else "to the left in the image"
    return "towards the bottom of the image" if d[1] > 0 else "towards the top of the image"


def _reasoning(q, value, target: str) -> str:
    """A demonstrator's step-by-step reasoning for its choice (what the examples show a model how to write)."""
    if isinstance(q, MokaPushQuestion):
        c, a, b = (q.option(n, getattr(value, n)) for n in ("target_keypoint", "pre_contact_tile", "post_contact_tile"))
        return (f"The {target} covers what the task needs to see, so it is pushed aside. {c.id} is the point of the "
                f"{target} the fingers should touch; it is in tile {value.target_tile}. Starting in tile {a.id}, on "
                f"the side of {c.id} away from where the {target} should go, and ending in tile {b.id}, the motion "
                f"{a.id} -> {c.id} -> {b.id} pushes the {target} {_way(c.mark_px, b.mark_px)}, clear of the other "
                "objects.")
    kp = q.option("grasp_keypoint", value.grasp_keypoint)
    if isinstance(q, MokaGraspQuestion):
        to = (q.option("target_keypoint", value.target_keypoint) if value.target_keypoint
              else q.option("pre_contact_tile", value.pre_contact_tile))
        where = f"at {to.id} on the {q.receptacle}" if value.target_keypoint else f"in tile {to.id}, free table"
        return (f"The {target} has to be moved: it is grasped at {kp.id}, a part the fingers can close on, and put "
                f"down {where}, where nothing else stands.")
    return (f"The {target} has to be seen from below: it is grasped at {kp.id}, a part the fingers can close on, "
            "and its underside is held up to the second camera.")


@functools.lru_cache(maxsize=16)
def make_example(task: str, seed: int, kind: str) -> tuple[np.ndarray, str] | None:
    """The MOKA-marked image of ``task``/``seed``'s first expert step (when it is a ``kind``) and the JSON
    response a demonstrator gives: the options nearest the expert's action, chosen as the oracle chooses."""
    from zsip.agent.parsing import AnalyserReply
    from zsip.agent.policy import PolicyConfig
    from zsip.agent.questions import ask
    from zsip.oracle import OracleVLM
    from zsip.perception.segment import SimSegmenter
    from zsip.tasks import build_scene
    from zsip.types import Observation

    scene = build_scene(task, seed)
    try:
        step = scene.annotation.steps[0]
        if step.kind != kind:
            return None
        oracle = OracleVLM(scene=scene)
        phrase = oracle.phrase(step.object)
        analysis = AnalyserReply(target_object=phrase, action=kind, output="go")
        handler = {"push": MokaPushHandler, "grasp": MokaGraspHandler, "lift": MokaLiftHandler}[kind]()
        plan_step = PlanStep(oracle, SimSegmenter.for_world(scene.world), PolicyConfig(), analysis,
                             Observation(scene.world.render("cam1")), None, scene.task.query, 0)
        q, images, _ = handler.question(plan_step)
        value = ask(oracle, q).value
        reply = {"reasoning": _reasoning(q, value, phrase),
                 **{k: (v if v is not None else "") for k, v in value.model_dump(exclude={"reasoning"}).items()}}
        return images["moka"], json.dumps(reply, indent=1)
    finally:
        scene.world.close()


def examples_for(task: str) -> dict[str, list]:
    """``{kind: [(image, response)]}`` for a run of ``task``: one example of each action from another task (the
    first of :data:`EXAMPLE_TASKS`), or from ``task`` itself on the held-out seed where no other has one.

    Made before the episode starts (each builds and renders a scene of its own), once per process."""
    out = {}
    for kind, tasks in EXAMPLE_TASKS.items():
        source = next((t for t in tasks if t != task), task)
        made = make_example(source, EXAMPLE_SEED, kind)
        out[kind] = [made] if made is not None else []
    return out


def moka_examples(scene) -> Callable[[str], list]:
    return examples_for(scene.task.id).get


register_method(Method("moka", "MOKA-style mark-based visual prompting: 5x5 image-anchored tiles a1-e5, keypoints "
                       "P/Q, pre -> contact -> post pushes, one in-context example per question, no memory, no camera "
                       "moves", actions=("push", "grasp", "lift"), use_memory=False, policy=MokaPolicy,
                       policy_examples=moka_examples))
register_method(Method("moka-zero-shot", "MOKA-style without the in-context examples", actions=("push", "grasp", "lift"),
                       use_memory=False, policy=MokaPolicy))

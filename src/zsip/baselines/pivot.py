"""PIVOT: iterative visual prompting (Nasiriany et al. 2024) as a baseline policy of the ZS-IP loop.

It follows the authors' demo (``vip.py``, ``vip_runner.py``): for the action
kind the analyser chose, candidates are drawn from a Gaussian in the image,
each shown as a numbered white circle, and the VLM names the best three
(``{"points": [...]}``); a normal is fitted to them axis by axis and the
round repeats, three rounds in all, then one more question shows only the
last three and asks for the single best, which is executed.

* **Schedule**: 25 candidates in the first round, 10 in each later one.
* **Sampling**: a candidate whose circle lies within 3 radii of the image's
  edge, or within 2.25 radii of a circle already taken, is drawn again, its
  spread growing 10 % a try; after :attr:`PivotConfig.max_tries` it is kept,
  moved inside the image. The circles' radius is 5 % of the image's shorter
  side (24 px at 640 x 480), the label its number from 0.
* **Refit**: per axis, the chosen candidates' mean and standard deviation
  (maximum likelihood), the deviation at least :data:`MIN_STD_PX` (the
  original's ``min_scale`` of 30 action units at 1.25 px a unit); one chosen
  candidate: that one with the least spread; none (a reply that could not be
  read after the re-asks): back to the first distribution (a restart).
* **Final pick**: the last round's chosen candidates alone, their numbers
  kept, and the question for the one best; that candidate is the action.

Per action kind (all pixels of cam1):

* push — arrows (tail pixel -> head pixel, 4-D): first all round the target's
  mask centroid, in random directions and lengths; both ends are cast onto
  the plane at :func:`~zsip.perception.to3d.push_height`; the circle sits at
  the head.
* grasp — points around the target (a Gaussian on its centroid, its spread
  the mask's); each means the grasp at the nearest point of the mask; then a
  second PIVOT run for the place: points on the table.
* lift — points around the target, as for the grasp.
* observe (``pivot-active``) — points on the table: the camera goes
  :data:`CAMERA_HEIGHT_M` above the chosen one and looks at the target's
  3-D centre (:func:`~zsip.sim.poses.look_at_pose`).

Free table (issue 18): an arrow whose tail lies on another object is moved,
whole, so that its tail lies on the nearest free table; a place candidate on
another object is moved to the nearest free table (1 cm from any obstacle,
:func:`zsip.perception.obstacles.nearest_free`, from depth above the table).

Where this differs from the original and from the paper's adaptation, and
which way each difference leans: ``src/zsip/baselines/DEVIATIONS.md``.
Each round is a typed :class:`~zsip.agent.questions.PivotQuestion` (the
final pick a :class:`~zsip.agent.questions.PivotPickQuestion`) whose
candidates carry their world meaning. Candidates are drawn with the
policy's generator, seeded by the episode's seed.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from zsip.agent.policy import ActionHandler, PlannedAction, PlanStep, Policy, PolicyError
from zsip.agent.questions import Option, Picture, PivotPickQuestion, PivotQuestion
from zsip.agent.questions.zsip import GraspAt
from zsip.baselines.methods import Method, register_method
from zsip.perception.geometry import mask_depth, metres_to_pixels, point_on_object, point_on_plane
from zsip.perception.obstacles import free_radius_px, nearest_free
from zsip.perception.overlay import draw_numbered_circles
from zsip.perception.to3d import grasp_to_3d, object_top, push_height, surface_point
from zsip.sim.poses import look_at_pose
from zsip.types import Lift, MoveCamera, PickPlace, Push
from zsip.vlm.errors import VLMParseError

MARKER = "numbered circles"  # a phrase of every PIVOT prompt (tests and readers find the prompts by it)
CAMERA_HEIGHT_M = 0.35
PX_PER_UNIT = 250 / (2 * 100)  # the demo's action_to_coord over twice its action scale: 1.25 px a unit
MIN_STD_PX = 30 * PX_PER_UNIT  # the demo's min_scale, 30 units: 37.5 px
PRIOR_STD_PX = 100 * PX_PER_UNIT  # the demo's first scale, 100 units: 125 px (the place and camera stages)
PIVOT_COLOURS = ((255, 220, 0), (0, 200, 255), (255, 90, 200), (120, 240, 60), (255, 140, 0), (175, 125, 255),
                 (0, 225, 170), (255, 70, 70), (90, 150, 255), (255, 255, 255))

SYSTEM = """INSTRUCTIONS:
You are tasked to locate {what} in the given annotated image according to a description.
The image is annotated with {marks}.
Choose the top {k} circles that best match what the description describes: the ones that overlap it most \
or are closest to it in the image. You are a five-time world champion in this game.
Give a one sentence analysis of why you chose those circles.
Provide your answer at the end in a valid JSON of this format:

{{"points": []}}

Use only the numbers drawn on the circles ({options})."""

_WHAT = {"push": "the best straight push of an object", "grasp": "a point to grasp an object at",
         "lift": "a point to grasp an object at", "place": "a point on the table",
         "observe": "a point on the table"}
_MARKS = {"push": "numbered circles, each at the head of an arrow that starts at a small ring",
          "grasp": "numbered circles", "lift": "numbered circles", "place": "numbered circles",
          "observe": "numbered circles"}


def description(stage: str, target: str | None, query: str) -> str:
    """The DESCRIPTION of the demo's prompt for ``stage``: what the best candidate is, in the task's words."""
    thing = f"the {target}" if target else "the object"
    why = f'so that the question "{query}" can be answered'
    return {
        "push": (f"the arrow along which the robot should push {thing}: its closed fingers come down at the "
                 f"arrow's tail (the small ring) and slide straight to the circle at its head, just below the top "
                 f"of {thing}, moving {thing} out of the way {why}"),
        "grasp": f"the point on {thing} where the robot should grasp it from above, to pick it up and put it "
                 f"down elsewhere {why}",
        "lift": f"the point on {thing} where the robot should grasp it from above, to lift it and hold its "
                f"underside up to a second camera {why}",
        "place": f"the point on the table where the robot should put {thing} down, out of the way, {why}",
        "observe": f"the point on the table above which the robot's wrist camera should move "
                   f"({CAMERA_HEIGHT_M:.2f} m up), looking at {thing}, {why}",
    }[stage]


@dataclass
class PivotConfig:
    first: int = 25  # candidates in the first round (the demo's n_samples_init)
    later: int = 10  # in every later round (n_samples_opt)
    iterations: int = 3  # rounds before the final pick (n_iters)
    keep: int = 3  # the best asked for in a round (top_n)
    min_std_px: float = MIN_STD_PX
    radius_fraction: float = 0.05  # circle radius over the image's shorter side (radius_per_pixel)
    max_tries: int = 1000  # redraws of a candidate that overlaps another or leaves the image (the demo's max_itrs)


@dataclass
class PivotRun:
    """One PIVOT run: the executed candidate and what led to it (rounds, replies, restarts)."""

    answer: np.ndarray | None = None
    images: list[np.ndarray] = field(default_factory=list)
    replies: list[str] = field(default_factory=list)
    reasks: int = 0
    chosen: list[list[int]] = field(default_factory=list)  # per round, the indices chosen ([] after a restart)
    picked: int | None = None  # the final pick's index among the last round's candidates
    questions: list = field(default_factory=list)
    images_sent: int = 0
    restarts: int = 0
    fallback: bool = False  # the final pick could not be read: the first of the last round's choice was taken


# ------------------------------------------------------------------ distributions
@dataclass
class Gaussian:
    """Independent normals, one per axis (the demo's ``loc`` and ``scale``), in pixels."""

    mean: np.ndarray
    std: np.ndarray

    def draw(self, rng: np.random.Generator, grow: float = 1.0) -> np.ndarray:
        return rng.normal(self.mean, self.std * grow)

    def max_grow(self, shape) -> float:
        """How far redraws may widen it: to half the image's larger side (the demo clips its actions to a box
        about that size, so wider draws only land off the image)."""
        return max(1.0, max(shape[:2]) / 2 / max(float(np.min(self.std)), 1e-6))


@dataclass
class AroundTarget:
    """Push arrows all round the target: a random direction, the tail ``reach`` (x 0.8-1.3) before the centroid,
    ``length`` (x 0.7-1.4, the upper end growing with ``grow``) long."""

    centroid: np.ndarray
    reach: float
    length: float

    def draw(self, rng: np.random.Generator, grow: float = 1.0) -> np.ndarray:
        a = rng.uniform(0, 2 * np.pi)
        u = np.array([np.cos(a), np.sin(a)])
        tail = self.centroid - self.reach * rng.uniform(0.8, 1.3) * u
        return np.concatenate([tail, tail + self.length * rng.uniform(0.7, 1.4 * grow) * u])

    def max_grow(self, shape) -> float:
        return 2.0


def fit(chosen: np.ndarray, first, min_std: float):
    """The demo's refit: per axis mean and deviation (floored); one chosen: it, at the floor; none: ``first``."""
    x = np.atleast_2d(np.asarray(chosen, float))
    if x.size == 0:
        return first
    if len(x) == 1:
        return Gaussian(x[0].copy(), np.full(x.shape[1], float(min_std)))
    return Gaussian(x.mean(axis=0), np.maximum(x.std(axis=0), min_std))


def circle_of(c: np.ndarray) -> np.ndarray:
    """Where a candidate's numbered circle is drawn: a point's own pixel, an arrow's head."""
    return np.asarray(c[-2:], float)


def sample(rng: np.random.Generator, dist, n: int, shape, radius: float, max_tries: int = 1000,
           postprocess: Callable[[np.ndarray], np.ndarray] | None = None) -> np.ndarray:
    """``n`` candidates from ``dist``, redrawn while their circles overlap or leave the image (the demo's rule).

    A circle is valid 3 radii inside the image's edge and 2.25 radii from every circle taken before it; an
    arrow's tail must lie in the image too. A rejected candidate is drawn again with its spread 10 % wider (up
    to ``dist.max_grow``), up to ``max_tries`` times; then it is kept, moved 2 radii inside the edge.
    ``postprocess`` (N x D -> N x D) moves candidates first (onto free table): the circle is checked where it
    will be drawn, and a kept one is moved again after it was moved inside.
    """
    h, w = shape[:2]
    lo, hi = 3 * radius, np.array([w - 1 - 3 * radius, h - 1 - 3 * radius])
    taken: list[np.ndarray] = []
    out: list[np.ndarray | None] = [None] * n
    grow = np.ones(n)
    todo = list(range(n))
    for _ in range(max_tries + 1):
        if not todo:
            break
        batch = np.array([dist.draw(rng, g) for g in grow[todo]])
        if postprocess is not None:
            batch = postprocess(batch)
        left = []
        for i, c in zip(todo, batch):
            p = circle_of(c)
            inside = bool((p >= lo).all() and (p <= hi).all())
            if len(c) == 4:
                inside &= bool(0 <= c[0] <= w - 1 and 0 <= c[1] <= h - 1)
            apart = all(np.hypot(*(p - q)) >= 2.25 * radius for q in taken)
            if inside and apart:
                out[i] = c
                taken.append(p)
            else:
                out[i] = c  # the last draw, kept if no later one fits
                left.append(i)
        grow[left] = np.minimum(grow[left] * 1.1, dist.max_grow(shape))
        todo = left
    for i in todo:  # none fitted: the last draw, moved inside the image (the demo projects it to the edge)
        c = np.array(out[i], float)
        c[0::2] = np.clip(c[0::2], 2 * radius, w - 1 - 2 * radius)
        c[1::2] = np.clip(c[1::2], 2 * radius, h - 1 - 2 * radius)
        out[i] = c if postprocess is None else postprocess(c[None])[0]
    return np.array(out, float)


# ------------------------------------------------------------------ one run
def _meaning(to_3d, c):
    try:
        return to_3d(c)
    except ValueError:  # a candidate that meets no surface means nothing in the world
        return None


def draw_candidates(rgb: np.ndarray, cands, labels=None, radius: float | None = None) -> np.ndarray:
    """PIVOT's image: each candidate a numbered white circle (0.. by default), an arrow (N x 4) with its own
    colour from its tail to the circle at its head; ``radius`` defaults to 5 % of the image's shorter side."""
    cands = np.asarray(cands, float)
    if cands.ndim != 2 or cands.shape[1] not in (2, 4):
        raise ValueError(f"candidates must be N x 4 (arrows) or N x 2 (points), got shape {cands.shape}")
    labels = [str(i) for i in range(len(cands))] if labels is None else [str(t) for t in labels]
    radius = PivotConfig.radius_fraction * min(rgb.shape[:2]) if radius is None else radius
    tails = [c[:2] for c in cands] if cands.shape[1] == 4 else None
    colours = [PIVOT_COLOURS[int(t) % len(PIVOT_COLOURS)] for t in labels] if tails is not None else None
    return draw_numbered_circles(rgb, [circle_of(c) for c in cands], labels, radius, tails=tails, colours=colours)


def _question(cls, step: PlanStep, stage: str, label, cands, labels, image, to_3d, k: int):
    content = (f"DESCRIPTION: {description(stage, step.analysis.target_object, step.query)}",
               Picture("IMAGE:", image))
    options = tuple(Option(t, _meaning(to_3d, c), f"candidate {t}", 0, tuple(float(v) for v in circle_of(c)))
                    for t, c in zip(labels, cands))
    system = SYSTEM.format(what=_WHAT[stage], marks=_MARKS[stage], k=k, options=", ".join(labels))
    return cls(system, content, step.frame, label, stage, options, k)


def _asked(run: PivotRun, step: PlanStep, q):
    """Ask ``q``; None when no reply could be read after the re-asks (the replies are kept)."""
    run.questions.append(q)
    try:
        asked = step.ask(q)
    except VLMParseError as exc:
        said = list(getattr(exc, "replies", None) or [])
        run.replies += said
        run.reasks += max(0, len(said) - 1)
        run.images_sent += len(q.pictures()) * len(said)
        return None
    run.replies += asked.replies
    run.reasks += asked.reasks
    run.images_sent += asked.images_sent
    return asked.answer


def run_pivot(step: PlanStep, stage: str, first, to_3d, *, label=None, postprocess=None,
              config: PivotConfig | None = None) -> PivotRun:
    """Rounds of sample -> draw -> ask for the best ``keep`` -> refit, then the final pick of one."""
    config = config or PivotConfig()
    rgb = step.frame.rgb
    radius = config.radius_fraction * min(rgb.shape[:2])
    run = PivotRun()
    dist = first
    cands, chosen = None, []
    for r in range(config.iterations):
        n = config.first if r == 0 else config.later
        cands = sample(step.rng, dist, n, rgb.shape, radius, config.max_tries, postprocess)
        labels = [str(i) for i in range(n)]  # the demo numbers its circles from 0
        image = draw_candidates(rgb, cands, labels, radius)
        run.images.append(image)
        idx = _asked(run, step, _question(PivotQuestion, step, stage, label, cands, labels, image, to_3d,
                                          config.keep))
        chosen = idx or []
        run.chosen.append(chosen)
        if not chosen:
            run.restarts += 1
        dist = fit(cands[chosen], first, config.min_std_px)
    if not chosen:
        raise PolicyError(f"PIVOT's last round ({stage}) got no reply that could be read: nothing to pick from")
    last = cands[chosen]
    labels = [str(i) for i in chosen]
    image = draw_candidates(rgb, last, labels, radius)
    run.images.append(image)
    got = _asked(run, step, _question(PivotPickQuestion, step, stage, label, last, labels, image, to_3d, 1))
    run.fallback = not got
    run.picked = chosen[got[0] if got else 0]  # unreadable: the first of the last round's choice (named best first)
    run.answer = cands[run.picked]
    return run


# ------------------------------------------------------------------ the handlers
def _target_geometry(step: PlanStep):
    mask, label = step.target()
    ys, xs = np.nonzero(mask)
    centroid = np.array([xs.mean(), ys.mean()])
    d = mask_depth(centroid, step.frame.depth, mask)
    px_per_m = metres_to_pixels(1.0, d, step.frame.camera)
    spread = np.sqrt(max(np.linalg.eigvalsh(np.cov(np.column_stack([xs, ys]), rowvar=False)).max(), 1.0))
    return mask, label, centroid, px_per_m, spread


def _planned(kind: str, action, detail: str, choice, images: dict, *runs: PivotRun, label=None) -> PlannedAction:
    return PlannedAction(kind, action, detail, choice, images, runs[0].questions[0].system,
                         [r for x in runs for r in x.replies], sum(x.reasks for x in runs), label,
                         [q for x in runs for q in x.questions], sum(x.images_sent for x in runs))


def _images(run: PivotRun, name: str = "pivot") -> dict:
    return {f"{name}{i}": im for i, im in enumerate(run.images)}


class PivotPushHandler(ActionHandler):
    """Arrows around the target, first in random directions and lengths; both ends at the push height."""

    kind = "push"

    def plan(self, step: PlanStep) -> PlannedAction:
        cfg, frame = step.config, step.frame
        mask, label, centroid, px_per_m, spread = _target_geometry(step)
        z = push_height(object_top(frame, mask))
        reach = 2 * spread + cfg.clearance_m * px_per_m
        first = AroundTarget(centroid, reach, cfg.push_m * px_per_m + reach)
        obstacles, free_px = step.obstacles(mask, label, listed=False), free_radius_px(frame, mask)

        def off_obstacles(c):  # an arrow whose tail is on another object moves, whole, onto free table
            tails = nearest_free(obstacles, c[:, :2], free_px)
            return np.hstack([tails, c[:, 2:] + (tails - c[:, :2])])

        def to_3d(c):
            a, b = point_on_plane(c[:2], frame.camera, z), point_on_plane(c[2:], frame.camera, z)
            return Push(tuple(float(v) for v in a), tuple(float(v) for v in b), label)

        run = run_pivot(step, "push", first, to_3d, label=label, postprocess=off_obstacles)
        return _planned("push", to_3d(run.answer), f"push along arrow {run.picked}", _choice(run), _images(run), run,
                        label=label)


class PivotLiftHandler(ActionHandler):
    """Points around the target; each means the grasp at the nearest point of its mask."""

    kind = "lift"

    def grasp(self, step: PlanStep):
        frame = step.frame
        mask, label, centroid, _, spread = _target_geometry(step)
        ys, xs = np.nonzero(mask)
        mask_pts = np.column_stack([xs, ys]).astype(float)

        def onto_mask(p):
            if mask[int(np.clip(round(float(p[1])), 0, mask.shape[0] - 1)),
                    int(np.clip(round(float(p[0])), 0, mask.shape[1] - 1))]:
                return np.asarray(p, float)
            return mask_pts[np.argmin(((mask_pts - p) ** 2).sum(1))]

        def to_3d(c):
            return GraspAt(*grasp_to_3d(onto_mask(c), "centroid", frame, mask, step.config.inward_m))

        first = Gaussian(centroid, np.full(2, max(spread, MIN_STD_PX)))  # on the target, its own spread
        run = run_pivot(step, self.kind, first, to_3d, label=label)
        return run, to_3d(run.answer), label

    def plan(self, step: PlanStep) -> PlannedAction:
        run, at, label = self.grasp(step)
        return _planned("lift", Lift(at.point, at.yaw, label), f"lift at point {run.picked}", _choice(run),
                        _images(run), run, label=label)


class PivotGraspHandler(PivotLiftHandler):
    """The grasp as for a lift, then a second PIVOT run for the place: points on the table."""

    kind = "grasp"

    def plan(self, step: PlanStep) -> PlannedAction:
        run, at, label = self.grasp(step)
        frame = step.frame
        h, w = frame.rgb.shape[:2]
        mask = step.target()[0]
        obstacles, free_px = step.obstacles(mask, label, listed=False), free_radius_px(frame, mask)
        place_run = run_pivot(step, "place", Gaussian(np.array([w / 2, h / 2]), np.full(2, PRIOR_STD_PX)),
                              lambda c: surface_point(frame, c), label=label,
                              postprocess=lambda c: nearest_free(obstacles, c, free_px))
        try:
            place = surface_point(frame, place_run.answer)
        except ValueError as exc:
            raise PolicyError(f"the place point is not on the table: {exc}") from exc
        return _planned("grasp", PickPlace(at.point, at.yaw, place, label),
                        f"grasp at point {run.picked}, place at point {place_run.picked}",
                        {"grasp": _choice(run), "place": _choice(place_run)},
                        {**_images(run), **_images(place_run, "place")}, run, place_run, label=label)


class PivotObserveHandler(ActionHandler):
    """Points on the table: the camera goes :data:`CAMERA_HEIGHT_M` above the chosen one, looking at the target."""

    kind = "observe"

    def plan(self, step: PlanStep) -> PlannedAction:
        frame = step.frame
        h, w = frame.rgb.shape[:2]
        label, look = None, None
        try:
            mask, label = step.target()
            ys, xs = np.nonzero(mask)
            k = max(1, len(xs) // 200)
            look = np.array([point_on_object((x, y), frame.depth, mask, frame.camera)
                             for x, y in zip(xs[::k], ys[::k])]).mean(axis=0)
        except PolicyError:
            look = np.asarray(surface_point(frame, (w / 2, h / 2)))  # no target seen: the table at the centre

        def camera_at(c):
            return np.asarray(surface_point(frame, c)) + np.array([0.0, 0.0, CAMERA_HEIGHT_M])

        run = run_pivot(step, "observe", Gaussian(np.array([w / 2, h / 2]), np.full(2, PRIOR_STD_PX)), camera_at,
                        label=label)
        try:
            pos = camera_at(run.answer)
        except ValueError as exc:
            raise PolicyError(f"the chosen camera point is not on the table: {exc}") from exc
        if np.linalg.norm((look - pos)[:2]) < 1e-3:
            look = look + np.array([1e-3, 0.0, 0.0])
        action = MoveCamera(look_at_pose(pos, look), tuple(float(v) for v in look))
        return _planned("observe", action, f"observe from above point {run.picked}", _choice(run), _images(run), run,
                        label=label)


class PivotPolicy(Policy):
    """PIVOT over the ZS-IP loop: push, grasp and lift (``pivot``), camera moves (``pivot-active``)."""

    name = "PIVOT"
    handlers = (PivotPushHandler, PivotGraspHandler, PivotLiftHandler, PivotObserveHandler)


#: a PIVOT step asks its rounds and then the final pick
_CALLS_PER_STEP = PivotConfig.iterations + 1
register_method(Method("pivot", "PIVOT-style iterative visual prompting with interaction (the paper's 'PIVOT w "
                       "interact perception'): push, grasp, lift; 25 then 10 numbered circles, 3 rounds, final pick",
                       actions=("push", "grasp", "lift"), policy=PivotPolicy, calls_per_step=_CALLS_PER_STEP))
register_method(Method("pivot-active", "PIVOT-style with camera moves only (the paper's 'PIVOT w active "
                       "perception')", actions=("observe",), policy=PivotPolicy, calls_per_step=_CALLS_PER_STEP))
register_method(Method("pivot-all", "PIVOT-style with push, grasp, lift and camera moves (not in the paper)",
                       policy=PivotPolicy, calls_per_step=_CALLS_PER_STEP))


def _choice(run: PivotRun) -> dict:
    return {"chosen": [list(c) for c in run.chosen], "picked": run.picked, "restarts": run.restarts,
            "fallback": run.fallback, "answer": [float(v) for v in run.answer]}

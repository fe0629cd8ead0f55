"""PIVOT: iterative visual prompting (Nasiriany et al. 2024) as a baseline policy of the ZS-IP loop.

For the action kind the analyser chose, ``N`` candidates are sampled from a
Gaussian in the image, drawn numbered (1..N) on it, and the VLM picks the best
three ("- Best: 3, 7, 1"); the Gaussian is refitted to the chosen three (their
mean and covariance, with a floor on the spread) and the round repeats, three
times in all. The answer is the mean of the last chosen three.

* push — arrows (start pixel -> end pixel, a 4-D Gaussian) around the
  target's mask centroid, first in random directions and lengths; both ends
  are cast onto the plane at :func:`~zsip.agent.policy.push_height`.
* grasp — points on the target (snapped onto its mask), then a second PIVOT
  run for the place: points on the table.
* lift — points on the target.
* observe (``pivot-active``) — points on the table image the camera should
  look from: the camera goes 0.35 m above the chosen table point and looks at
  the target's 3-D centre (:func:`~zsip.sim.poses.look_at_pose`).

Free table (issue 18): an arrow whose tail (where the fingers come down) lies
on another object is moved, whole, so that its tail lies on the nearest free
table; a place candidate on another object is moved to the nearest free table
(:func:`zsip.perception.obstacles.nearest_free`, 1 cm from any obstacle).
Other objects are :func:`zsip.perception.obstacles.obstacle_mask` from depth
above the table, the target left out (``PlanStep.obstacles(..., listed=False)``:
depth only, so that an open box's floor stays a place to put things) — what
every method gets, never the simulator's segmentation. Sampling and prompts
are otherwise PIVOT's.

Only the numbers offered are accepted (a number not offered is re-asked).
Each round is a typed :class:`~zsip.agent.questions.PivotQuestion` whose
candidates carry their world meaning (a 3-D push, grasp, place or camera
point). The candidates are drawn with a generator seeded by
``PolicyConfig.seed`` (the episode's seed), so an episode is reproducible.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from zsip.agent.policy import ActionHandler, PlannedAction, PlanStep, Policy, PolicyError, picture_index
from zsip.agent.questions import Option, Picture, PivotQuestion
from zsip.agent.questions.zsip import GraspAt
from zsip.baselines.methods import Method, register_method
from zsip.perception.geometry import mask_depth, metres_to_pixels, point_on_object, point_on_plane
from zsip.perception.obstacles import free_radius_px, nearest_free
from zsip.perception.overlay import Canvas, PlateStyle
from zsip.perception.to3d import grasp_to_3d, object_top, push_height, surface_point
from zsip.sim.poses import look_at_pose
from zsip.types import Lift, MoveCamera, PickPlace, Push

MARKER = "iterative visual prompting"
CAMERA_HEIGHT_M = 0.35

_GOALS = {
    "push": ("Each numbered arrow is a straight push of the target object: the robot's closed fingers start "
             "at the arrow's tail (a small ring) and move to its head, just below the object's top. Each arrow has "
             "its own colour, and its number is written beyond its head on a plate edged in that colour."),
    "grasp": "Each numbered circle is a point where the robot could grasp the target object from above.",
    "lift": ("Each numbered circle is a point where the robot could grasp the target object from above, to lift it "
             "and show its underside to a second camera."),
    "place": "Each numbered circle is a point on the table where the grasped target object could be put down.",
    "observe": (f"Each numbered circle is a point on the table; the robot's wrist camera would move "
                f"{CAMERA_HEIGHT_M:.2f} m above it and look at the target object from there."),
}

SYSTEM = """You are the action module of a robot that answers questions about a table scene by interacting with it.
We use iterative visual prompting: candidate actions are drawn on the image, numbered 1 to {n}, and you choose the \
best of them; the candidates are then refined around your choice and shown again.
{goal}
Choose the {k} candidates that best help reveal what the question asks, best first, using only the numbers drawn \
({options}).
Reply in exactly this format:
- Thought: <one sentence>
- Best: <number>, <number>, <number>"""


@dataclass
class PivotConfig:
    samples: int = 8
    iterations: int = 3
    keep: int = 3
    floor_px: float = 6.0  # the least standard deviation (pixels) of a refitted Gaussian, on every axis


@dataclass
class PivotRun:
    """The result of one PIVOT run over iterations: the answer and the Gaussians fitted along the way."""

    answer: np.ndarray
    means: list[np.ndarray] = field(default_factory=list)
    covs: list[np.ndarray] = field(default_factory=list)
    images: list[np.ndarray] = field(default_factory=list)
    replies: list[str] = field(default_factory=list)
    reasks: int = 0
    chosen: list[list[int]] = field(default_factory=list)
    questions: list = field(default_factory=list)
    images_sent: int = 0


# ------------------------------------------------------------------ the Gaussian
def refit(chosen: np.ndarray, floor: float) -> tuple[np.ndarray, np.ndarray]:
    """Mean and covariance of the chosen candidates, each axis's variance at least ``floor``**2."""
    x = np.atleast_2d(np.asarray(chosen, float))
    mean = x.mean(axis=0)
    cov = np.cov(x, rowvar=False, bias=True) if len(x) > 1 else np.zeros((x.shape[1], x.shape[1]))
    cov = np.atleast_2d(cov) + np.eye(x.shape[1]) * floor ** 2
    return mean, cov


def sample(rng: np.random.Generator, mean: np.ndarray, cov: np.ndarray, n: int) -> np.ndarray:
    return rng.multivariate_normal(mean, cov, size=n, method="eigh")


# ------------------------------------------------------------------ drawing
PIVOT_COLOURS = ((255, 220, 0), (0, 200, 255), (255, 90, 200), (120, 240, 60), (255, 140, 0), (175, 125, 255),
                 (0, 225, 170), (255, 70, 70), (90, 150, 255), (255, 255, 255))


def draw_candidates(rgb: np.ndarray, pixels: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
    """Numbered arrows (N x 4) or circles (N x 2) on the image.

    Each arrow has its own colour (tail ring, shaft, head, and its number's
    plate border), its number beyond its head; circles are magenta dots with
    the number beside. Labels are placed by :class:`~zsip.perception.overlay.Canvas`.
    """
    cv = Canvas(rgb, mask)
    pixels = np.asarray(pixels, float)
    if pixels.ndim != 2 or pixels.shape[1] not in (2, 4):
        raise ValueError(f"candidates must be N x 4 (arrows) or N x 2 (points), got shape {pixels.shape}")
    if pixels.shape[1] == 4:
        colours = [PIVOT_COLOURS[i % len(PIVOT_COLOURS)] for i in range(len(pixels))]
        heads = [cv.arrow(p[:2], p[2:], c, c) for p, c in zip(pixels, colours)]
        for p, c in zip(pixels, colours):
            cv.ring(p[:2], cv.px(3.5), c, max(1, round(2 * cv.unit)))
        for i, (p, c, head) in enumerate(zip(pixels, colours, heads)):
            u = p[2:] - p[:2]
            cv.label(str(i + 1), p[2:], PlateStyle((255, 255, 255), (0, 0, 0), c, 3), "pivot_arrow",
                     mark_r=cv.px(4.0), mark_box=head, prefer=u if np.hypot(*u) > 1e-6 else None)
    else:
        boxes = [cv.dot(p, cv.px(5.0), (255, 40, 200)) for p in pixels]
        for i, (p, box) in enumerate(zip(pixels, boxes)):
            cv.label(str(i + 1), p, "pivot", "pivot_point", mark_r=(box[2] - box[0]) / 2, mark_box=box)
    return cv.finish()


# ------------------------------------------------------------------ the handlers
def _meaning(to_3d, c):
    try:
        return to_3d(c)
    except ValueError:  # a candidate that meets no surface means nothing in the world
        return None


def run_pivot(step: PlanStep, stage: str, mean, cov, to_3d, *, mask=None, label=None, postprocess=None,
              config: PivotConfig = PivotConfig()) -> PivotRun:
    """Iterate sample -> draw -> ask -> refit; ``to_3d(candidate)`` is each candidate's world meaning."""
    rng = step.rng
    mean, cov = np.asarray(mean, float), np.asarray(cov, float)
    run = PivotRun(answer=mean, means=[mean], covs=[cov])
    h, w = step.frame.rgb.shape[:2]
    for _ in range(config.iterations):
        cands = sample(rng, mean, cov, config.samples)
        cands[:, 0::2] = np.clip(cands[:, 0::2], 2, w - 3)
        cands[:, 1::2] = np.clip(cands[:, 1::2], 2, h - 3)
        if postprocess is not None:
            cands = postprocess(cands)
        image = draw_candidates(step.frame.rgb, cands, mask)
        content = step.content(Picture("RGB image:", step.frame.rgb), Picture("Candidates image:", image))
        options = tuple(Option(str(i + 1), _meaning(to_3d, c), f"candidate {i + 1}", picture_index(content, image),
                               tuple(c[2:] if len(c) == 4 else c)) for i, c in enumerate(cands))
        system = SYSTEM.format(n=len(cands), goal=_GOALS[stage], k=config.keep,
                               options=", ".join(o.id for o in options))
        q = PivotQuestion(system, content, step.frame, label, stage, options, config.keep)
        asked = step.ask(q)
        idx = asked.answer
        run.replies += asked.replies
        run.reasks += asked.reasks
        run.images_sent += asked.images_sent
        run.images.append(image)
        run.chosen.append(idx)
        run.questions.append(q)
        mean, cov = refit(cands[idx], config.floor_px)
        run.means.append(mean)
        run.covs.append(cov)
        run.answer = mean
    return run


def _target_geometry(step: PlanStep):
    mask, label = step.target()
    ys, xs = np.nonzero(mask)
    centroid = np.array([xs.mean(), ys.mean()])
    d = mask_depth(centroid, step.frame.depth, mask)
    px_per_m = metres_to_pixels(1.0, d, step.frame.camera)
    spread = np.sqrt(max(np.linalg.eigvalsh(np.cov(np.column_stack([xs, ys]), rowvar=False)).max(), 1.0))
    return mask, label, centroid, px_per_m, spread


def _planned(kind: str, action, detail: str, choice, images: dict, run: PivotRun, *more: PivotRun,
             label=None) -> PlannedAction:
    runs = (run, *more)
    return PlannedAction(kind, action, detail, choice, images, run.questions[-1].system,
                         [r for x in runs for r in x.replies], sum(x.reasks for x in runs), label,
                         [q for x in runs for q in x.questions], sum(x.images_sent for x in runs))


class PivotPushHandler(ActionHandler):
    """Arrows around the target, first in random directions and lengths; both ends at the push height."""

    kind = "push"

    def plan(self, step: PlanStep) -> PlannedAction:
        cfg = step.config
        frame = step.frame
        mask, label, centroid, px_per_m, spread = _target_geometry(step)
        z = push_height(object_top(frame, mask))
        rng = step.rng
        theta = rng.uniform(0, 2 * np.pi)
        dirs = np.array([np.cos(theta), np.sin(theta)])
        r = 2 * spread + cfg.clearance_m * px_per_m
        length = cfg.push_m * px_per_m + r
        mean = np.concatenate([centroid - r * dirs, centroid - r * dirs + length * dirs])
        cov = np.diag([r ** 2, r ** 2, length ** 2, length ** 2])
        obstacles, free_px = step.obstacles(mask, label, listed=False), free_radius_px(frame, mask)
        done = []

        def first(c):  # the first round: arrows all round the target
            if done:
                return off_obstacles(c)
            done.append(True)
            n = len(c)
            ang = rng.uniform(0, 2 * np.pi) + np.arange(n) * 2 * np.pi / n
            u = np.column_stack([np.cos(ang), np.sin(ang)])
            s = centroid - r * rng.uniform(0.8, 1.3, n)[:, None] * u
            return off_obstacles(np.hstack([s, s + length * rng.uniform(0.7, 1.4, n)[:, None] * u]))

        def off_obstacles(c):  # an arrow whose tail is on another object moves, whole, onto free table
            tails = nearest_free(obstacles, c[:, :2], free_px)
            return np.hstack([tails, c[:, 2:] + (tails - c[:, :2])])

        def to_3d(c):
            a, b = point_on_plane(c[:2], frame.camera, z), point_on_plane(c[2:], frame.camera, z)
            return Push(tuple(float(v) for v in a), tuple(float(v) for v in b), label)

        run = run_pivot(step, "push", mean, cov, to_3d, mask=mask, label=label, postprocess=first)
        return _planned("push", to_3d(run.answer), f"push along the mean of arrows {_ids(run)}", _choice(run),
                        {f"pivot{i}": im for i, im in enumerate(run.images)}, run, label=label)


class PivotLiftHandler(ActionHandler):
    """Points on the target (snapped onto its mask); the grasp at the mean of the last three."""

    kind = "lift"

    def grasp(self, step: PlanStep):
        frame = step.frame
        mask, label, centroid, _, spread = _target_geometry(step)
        ys, xs = np.nonzero(mask)
        mask_pts = np.column_stack([xs, ys]).astype(float)

        def onto_mask(c):
            out = c.copy()
            for i, p in enumerate(c):
                if not mask[round(float(p[1])), round(float(p[0]))]:
                    out[i] = mask_pts[np.argmin(((mask_pts - p) ** 2).sum(1))]
            return out

        def to_3d(c):
            return GraspAt(*grasp_to_3d(c, "centroid", frame, mask))

        run = run_pivot(step, self.kind, centroid, np.eye(2) * spread ** 2, to_3d, mask=mask, label=label,
                        postprocess=onto_mask)
        return run, to_3d(onto_mask(run.answer[None])[0]), label

    def plan(self, step: PlanStep) -> PlannedAction:
        run, at, label = self.grasp(step)
        return _planned("lift", Lift(at.point, at.yaw, label), f"lift at the mean of points {_ids(run)}",
                        _choice(run), {f"pivot{i}": im for i, im in enumerate(run.images)}, run, label=label)


class PivotGraspHandler(PivotLiftHandler):
    """The grasp as for a lift, then a second PIVOT run for the place: points on the table."""

    kind = "grasp"

    def plan(self, step: PlanStep) -> PlannedAction:
        run, at, label = self.grasp(step)
        frame = step.frame
        h, w = frame.rgb.shape[:2]
        mask = step.target()[0]
        obstacles, free_px = step.obstacles(mask, label, listed=False), free_radius_px(frame, mask)
        place_run = run_pivot(step, "place", np.array([w / 2, h / 2]), np.diag([(w / 4) ** 2, (h / 4) ** 2]),
                              lambda c: surface_point(frame, c), label=label,
                              postprocess=lambda c: nearest_free(obstacles, c, free_px))
        try:
            place = surface_point(frame, place_run.answer)
        except ValueError as exc:
            raise PolicyError(f"the place point is not on the table: {exc}") from exc
        images = {f"pivot{i}": im for i, im in enumerate(run.images)}
        images.update({f"place{i}": im for i, im in enumerate(place_run.images)})
        return _planned("grasp", PickPlace(at.point, at.yaw, place, label),
                        f"grasp at the mean of points {_ids(run)}, place at the mean of {_ids(place_run)}",
                        {"grasp": _choice(run), "place": _choice(place_run)}, images, run, place_run, label=label)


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

        run = run_pivot(step, "observe", np.array([w / 2, h / 2]), np.diag([(w / 4) ** 2, (h / 4) ** 2]),
                        camera_at, label=label)
        try:
            pos = camera_at(run.answer)
        except ValueError as exc:
            raise PolicyError(f"the chosen camera point is not on the table: {exc}") from exc
        if np.linalg.norm((look - pos)[:2]) < 1e-3:
            look = look + np.array([1e-3, 0.0, 0.0])
        action = MoveCamera(look_at_pose(pos, look), tuple(float(v) for v in look))
        return _planned("observe", action, f"observe from above the mean of points {_ids(run)}", _choice(run),
                        {f"pivot{i}": im for i, im in enumerate(run.images)}, run, label=label)


class PivotPolicy(Policy):
    """PIVOT over the ZS-IP loop (push, grasp, lift; observe for ``pivot-active``, as the method allows)."""

    name = "PIVOT"
    handlers = (PivotPushHandler, PivotGraspHandler, PivotLiftHandler, PivotObserveHandler)


register_method(Method("pivot", "PIVOT-style iterative visual prompting (sampled, numbered candidates, refitted 3 "
                       "times); push, grasp, lift", actions=("push", "grasp", "lift"), policy=PivotPolicy))
register_method(Method("pivot-active", "PIVOT-style with camera moves: push, grasp, lift and observe",
                       policy=PivotPolicy))


def _ids(run: PivotRun) -> str:
    return ", ".join(str(i + 1) for i in run.chosen[-1]) if run.chosen else "-"


def _choice(run: PivotRun) -> dict:
    return {"chosen": [[i + 1 for i in c] for c in run.chosen], "answer": [float(v) for v in run.answer]}

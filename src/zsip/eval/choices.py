"""The choice-space sweep: every option an Enhanced Observation offers, executed from the same start state.

The expert takes the one action a task was designed around; a model takes
any of the others. This sweep takes them all. For a task and seed it builds
the scene, takes the wrist image at home and, for every object in the scene,
asks ZS-IP's handlers for the questions a model would be shown (push lines,
grasp keypoints with the place grid, lift keypoints; the observe cube once),
exactly as :func:`zsip.baselines.incontext.make_example` builds a question
without a model. Then it executes **every option** (``action.run(robot)``,
the one executor) each from a fresh copy of the initial state, and records:

* whether the option was offered (an object that cannot be grasped is not
  offered, with the handler's reason), executed (``MotionResult.ok``) and
  succeeded at what it is for — a push ran; a grasp lifted the object and
  put the grasped point down within :data:`PLACE_TOLERANCE_M` of the chosen
  place; a lift held the object up at cam2's hold point and cam2 saw it; a
  camera move put the optical axis within :data:`AXIS_TOLERANCE_M` of the
  chosen point;
* a failure's typed cause (``Failure``) and what was touched;
* what moved: the target's displacement and every other object's;
* whether the task's goal became visible (the shared visibility test, on
  cam1 from home after the action, on the cam2 image a lift took, on cam1
  where a camera move left it; Task V: whether its state is reached).

The options, from the initial image at home:

* push — every push line, both directions (``PolicyConfig.both_directions``);
* grasp — every keypoint, each with ``place_cells`` free cells of the place
  grid (free table from depth, :mod:`zsip.perception.obstacles`: what a
  real camera gives), spread by farthest-point sampling;
* lift — every keypoint;
* observe — every vertex of the cube (4 x 4 per layer, 3 layers) x every
  orientation (3): 144 camera moves.

The target's mask comes from the simulator's segmentation by the object's
name (:class:`NameSegmenter`): the sweep measures the options, not text
grounding. After each option the physics settles, the arm is put back at home
kinematically (the image a model would get next is the home view; the home
move itself is no option) and the scene is restored for the next option.

:func:`sweep` runs (task, seed, primitive) units in a process pool;
:func:`summarise` and :func:`table` make the table per task and primitive.
"""

from __future__ import annotations

import logging
import os
import time
from collections import Counter, defaultdict
from collections.abc import Iterable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, field
from multiprocessing import get_context
from typing import Any

import numpy as np

PRIMITIVES = ("push", "grasp", "lift", "observe")
#: a grasp succeeded when the grasped point was put down this close (xy) to the chosen place
PLACE_TOLERANCE_M = 0.02
#: a lift succeeded when the object was held this close to cam2's hold point (and cam2 saw it)
HOLD_TOLERANCE_M = 0.02
#: a camera move succeeded when its optical axis passes this close to the chosen point
AXIS_TOLERANCE_M = 0.02
#: a place cell is free for the hand when nothing taller than this stands within HAND_CLEAR_M of it
HAND_CLEAR_HEIGHT_M = 0.04
HAND_CLEAR_M = 0.11
#: an object counts as moved when it moved this far (m)
MOVED_M = 0.002
#: failures that mean "the geometry of the choice was wrong": the fingers landed on the target or a neighbour
#: (blocked), closed on air or let go (grasp_failed), or the straight line would hit the set-up (collision)
GEOMETRY_FAILURES = ("blocked", "grasp_failed", "collision")
log = logging.getLogger(__name__)


@dataclass(frozen=True)
class SweepConfig:
    """What the sweep covers. The defaults are the full sweep (8 tasks x 3 seeds); :meth:`quick` a small one."""

    tasks: tuple[str, ...] = ()  # empty: every registered task
    seeds: tuple[int, ...] = (0, 1, 2)
    primitives: tuple[str, ...] = PRIMITIVES
    place_cells: int = 3  # free place cells tried per grasp keypoint
    both_directions: bool = True  # push lines offered both ways
    observe_layers: tuple[int, ...] = (0, 1, 2)
    observe_orients: tuple[int, ...] = (0, 1, 2)
    observe_stride: int = 1  # every n-th cube vertex along x and y (1: all 4 x 4)
    settle_s: float = 0.4  # physics after an option, before what moved is measured

    @classmethod
    def quick(cls, tasks: tuple[str, ...] = ()) -> SweepConfig:
        """One seed, one place cell, one push direction, the cube's corners: a minute or two on two cores."""
        return cls(tasks=tasks, seeds=(0,), place_cells=1, both_directions=False, observe_layers=(0, 1),
                   observe_stride=3)

    def task_ids(self) -> tuple[str, ...]:
        from zsip.tasks import registry

        return tuple(self.tasks) or tuple(registry())


@dataclass
class ChoiceRecord:
    """One option of one question, executed from the initial state (or not offered, with why)."""

    task: str
    seed: int
    primitive: str
    object: str | None  # the target (None for the observe cube)
    option: str  # "P3", "P2 -> [1.5; 3.5]", "[1.7; 3.3] z0 o2"
    offered: bool = True
    task_object: bool = True  # one of the task's own objects (False: desk clutter, ``scene.info["distractors"]``)
    executed: bool = False  # the primitive reported success (MotionResult.ok)
    success: bool = False  # and it did what the primitive is for (see the module docstring)
    failure: str | None = None  # Failure value, "not_offered", or "no_effect" (executed but did not succeed)
    reason: str = ""
    touched: list[str] = field(default_factory=list)
    target_moved_m: float = 0.0
    others_moved: dict[str, float] = field(default_factory=dict)
    disturbance_sum_m: float = 0.0  # of the objects other than the target: summed and largest displacement (m)
    disturbance_max_m: float = 0.0
    goal_visible: bool = False
    error_m: float | None = None  # grasp: place error; lift: hold error; observe: axis miss
    sim_s: float = 0.0
    wall_s: float = 0.0
    action: dict[str, Any] | None = None

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


class NameSegmenter:
    """A :class:`~zsip.perception.segment.Segmenter` that takes the descriptor as the object's exact name.

    The sweep names its targets exactly; the mask is the object's visible
    pixels in the simulator's segmentation (its labelled faces included).
    """

    min_pixels = 20

    def segment(self, frame, descriptor: str):
        from zsip.perception.segment import Segment, UnknownObjectError

        ids = [i for i, lab in enumerate(frame.labels) if lab == descriptor or lab.startswith(descriptor + "/")]
        mask = np.isin(frame.seg, ids)
        if mask.sum() < self.min_pixels:
            raise UnknownObjectError(descriptor, [], f" ({int(mask.sum())} pixels of it are in view)")
        ys, xs = np.nonzero(mask)
        return [Segment(mask, 1.0, descriptor, (float(xs.min()), float(ys.min()), float(xs.max()), float(ys.max())))]


# ------------------------------------------------------------------ one scene
class ChoiceBench:
    """A scene, its robot and its initial state: builds a handler's question, runs one option from that state.

    ``question(kind, target)`` is what ZS-IP's handler would ask about
    ``target`` (an object's name); ``run(record, action)`` executes an
    option's action from a fresh copy of the start and fills the record.
    """

    def __init__(self, task: str, seed: int = 0, config: SweepConfig | None = None):
        import mujoco

        from zsip.robot.mujoco_robot import MujocoRobot
        from zsip.tasks import build_scene
        from zsip.tasks.visibility import goal_visibility

        self.task, self.seed, self.config = task, seed, config or SweepConfig()
        self.scene = build_scene(task, seed)
        self.world = self.scene.world
        self.robot = MujocoRobot(self.world)
        self.obs = self.robot.observe()
        self._mujoco = mujoco
        self.pristine = mujoco.MjData(self.world.model)
        mujoco.mj_copyData(self.pristine, self.world.model, self.world.data)
        self.start = {n: self.world.object_pose(n) for n in self.world.objects}
        goal = self.scene.task.goal
        self.goal_at_start = (goal_visibility(self.world, goal, self.obs.cam1).visible
                              if goal is not None and goal.camera == "cam1" and self.scene.task.judged_on == "answer"
                              else False)

    def reset(self) -> None:
        """The world exactly as it was built (every field of ``data``), the robot's bookkeeping with it."""
        w, r = self.world, self.robot
        self._mujoco.mj_copyData(w.data, w.model, self.pristine)
        r._path = 0.0
        r._last_tcp = w.data.site_xpos[r._tcp].copy()
        r.held = None
        r.checker.hold(None)

    def step(self, kind: str, target: str | None):
        """The PlanStep a handler builds its question from: the home image, the target by name, every object listed."""
        from zsip.agent.parsing import AnalyserReply
        from zsip.agent.policy import PlanStep, PolicyConfig

        listed = [n for n in self.world.objects if n != target]
        analysis = AnalyserReply(objects=listed, target_object=target, action=kind, output="go")
        cfg = PolicyConfig(both_directions=self.config.both_directions)
        return PlanStep(vlm=None, segmenter=NameSegmenter(), config=cfg, analysis=analysis, obs=self.obs,
                        memory=None, query=self.scene.task.query, t=0)

    def question(self, kind: str, target: str | None = None):
        """ZS-IP's question of ``kind`` about ``target`` from the home image: ``(question, label)``.

        Raises the handler's :class:`~zsip.agent.policy.PolicyError` (or a
        ``ValueError``) when it offers nothing.
        """
        from zsip.agent.policy import ZSIP_HANDLERS

        handler = next(h for h in ZSIP_HANDLERS if h.kind == kind)()
        q, _, label = handler.question(self.step(kind, target))
        return q, label

    def record(self, kind: str, target: str | None, option: str) -> ChoiceRecord:
        clutter = set(self.scene.info.get("distractors", ()))
        return ChoiceRecord(self.task, self.seed, kind, target, option, task_object=target not in clutter)

    def not_offered(self, kind: str, target: str | None, why: str) -> ChoiceRecord:
        rec = self.record(kind, target, "-")
        rec.offered, rec.failure, rec.reason = False, "not_offered", why
        return rec

    def run(self, rec: ChoiceRecord, action) -> ChoiceRecord:
        """Execute ``action`` from the initial state and fill ``rec`` with what happened."""
        from zsip.sim.world import HOME_JOINTS

        self.reset()
        w = self.world
        rec.action = action.to_dict()
        t0 = time.perf_counter()
        try:
            result = action.run(self.robot)
        except Exception as exc:  # an untyped failure: the sweep records it, the table counts it
            log.exception("option %s of %s/%s raised", rec.option, rec.task, rec.seed)
            rec.failure, rec.reason = "exception", f"{type(exc).__name__}: {exc}"
            rec.wall_s = time.perf_counter() - t0
            return rec
        rec.executed = bool(result.ok)
        if not result.ok:
            rec.failure = result.failure.value if result.failure is not None else "untyped"
            rec.reason = result.reason
        rec.touched = list(result.touched)
        rec.sim_s = round(float(result.duration_s), 2)
        held_at_end = self.robot.held
        # let things come to rest with the arm holding still, then the home view (the arm put there kinematically)
        w.data.ctrl[:7] = w.arm_joints
        w.step(self.config.settle_s)
        if held_at_end is not None:
            self.robot._release()
        camera_moved = action.kind == "observe"
        if not camera_moved:
            w.set_arm(HOME_JOINTS, 0.04)
            w.step(0.1)
        self._moved(rec)
        rec.goal_visible = self._goal(action, result, camera_moved, rec)
        rec.success = rec.executed and self._succeeded(action, result, rec)
        if rec.executed and not rec.success:
            rec.failure = "no_effect"
        rec.wall_s = round(time.perf_counter() - t0, 3)
        return rec

    def _moved(self, rec: ChoiceRecord) -> None:
        shifts = {}
        for n, p0 in self.start.items():
            p = self.world.object_pose(n).pos
            shifts[n] = round(float(np.linalg.norm(np.subtract(p[:2], p0.pos[:2]))), 4)
        rec.target_moved_m = shifts.pop(rec.object, 0.0) if rec.object else 0.0
        rec.others_moved = {n: s for n, s in shifts.items() if s >= MOVED_M}
        rec.disturbance_sum_m = round(sum(shifts.values()), 4)
        rec.disturbance_max_m = round(max(shifts.values(), default=0.0), 4)

    def _goal(self, action, result, camera_moved: bool, rec: ChoiceRecord) -> bool:
        from zsip.tasks.visibility import goal_visibility

        task, scene = self.scene.task, self.scene
        if task.judged_on == "state":
            return bool(scene.evaluate(None))
        goal = task.goal
        if goal.camera == "cam2":
            return bool(result.cam2 is not None and goal_visibility(self.world, goal, result.cam2).visible)
        still = rec.target_moved_m < MOVED_M and not rec.others_moved
        if still and not camera_moved:
            return self.goal_at_start
        from zsip.tasks.visibility import MIN_PIXELS

        seg = self.world.render_seg("cam1")  # cheap first: a goal with too few pixels in view is not visible
        if int((seg == self.world.labels.index(goal.label)).sum()) < MIN_PIXELS:
            return False
        frame = self.world.render("cam1", depth=False)
        vis = goal_visibility(self.world, goal, frame)
        if vis.visible or not getattr(vis, "there", False) or camera_moved or not rec.object:
            return bool(vis.visible)
        # there but too small: judged with the zoomed view the analyser gets after an action, as the expert is
        # (baselines.expert._verdict): the native image around where the target was and is
        from zsip.perception.zoom import region_box, union, zoom

        detail = self.world.render("cam1", scale=self.world.config.detail_scale)
        box = union(region_box(self.obs.cam1.mask(rec.object)), region_box(frame.mask(rec.object)))
        views = [zoom(detail, frame, box)] if box is not None else []
        return bool(goal_visibility(self.world, goal, frame, views=views).visible)

    def _succeeded(self, action, result, rec: ChoiceRecord) -> bool:
        from zsip.sim.world import CAM2_HOLD_POINT

        kind = action.kind
        if kind == "push":
            return True
        if kind == "grasp":
            err = self._place_error(action)
            rec.error_m = round(err, 4)
            return err <= PLACE_TOLERANCE_M
        if kind == "lift":
            if result.cam2 is None or result.end_point is None:
                return False
            rec.error_m = round(float(np.linalg.norm(np.subtract(result.end_point, CAM2_HOLD_POINT))), 4)
            seen = int(result.cam2.mask(rec.object).sum()) if rec.object else 0
            seen += sum(int(result.cam2.mask(lab).sum()) for lab in result.cam2.labels
                        if rec.object and lab.startswith(rec.object + "/"))
            return rec.error_m <= HOLD_TOLERANCE_M and seen >= 200
        miss = self._axis_miss(action)
        rec.error_m = round(miss, 4)
        return miss <= AXIS_TOLERANCE_M

    def _place_error(self, action) -> float:
        """How far (xy) from the chosen place the object's grasped point was put down."""
        p0 = self.start[action.object].matrix()
        p1 = self.world.object_pose(action.object).matrix()
        local = np.linalg.inv(p0) @ np.array([*action.grasp, 1.0])
        return float(np.linalg.norm((p1 @ local)[:2] - np.asarray(action.place[:2])))

    def _axis_miss(self, action) -> float:
        """Distance from the chosen point (``look_at``) to the optical axis of cam1 where it ended."""
        if action.look_at is None:
            return 0.0
        T = self.world.camera_info("cam1").T_base_cam
        d = np.asarray(action.look_at) - T[:3, 3]
        axis = T[:3, 2]
        if d @ axis <= 0:  # behind the camera: not looked at
            return float("inf")
        return float(np.linalg.norm(d - (d @ axis) * axis))

    def close(self) -> None:
        self.world.close()


def free_place_cells(question, frame, mask, n: int) -> list[tuple[float, float]]:
    """``n`` cell centres of the place grid where the target fits on free table, spread out (farthest points).

    Free is what a real camera tells: no obstacle (depth above the table, the
    target left out; :func:`zsip.perception.obstacles.obstacle_mask`) within the
    target's half-diagonal plus 1 cm of the cell centre, nothing taller than
    :data:`HAND_CLEAR_HEIGHT_M` within :data:`HAND_CLEAR_M` of it (the hand,
    20 cm across, comes down there), and in view.
    """
    from zsip.perception.obstacles import base_points, free_at, free_radius_px, obstacle_mask

    if n <= 0:
        return []
    grid = question.grid
    cells = grid.spec.cells
    centres = [(i + 0.5, j + 0.5) for i in range(cells) for j in range(cells)]
    obstacles = obstacle_mask(frame, mask)
    ys, xs = np.nonzero(mask)
    half_px = 0.5 * float(np.hypot(xs.max() - xs.min(), ys.max() - ys.min()))
    radius = half_px + free_radius_px(frame, mask, 0.01)
    px = np.array([grid.to_pixel(gx, gy) for gx, gy in centres])
    h, w = mask.shape
    inside = (px[:, 0] >= 0) & (px[:, 0] < w) & (px[:, 1] >= 0) & (px[:, 1] < h)
    ok = free_at(obstacles | mask, px, radius) & inside
    pts = base_points(frame)
    tall = obstacles & (np.nan_to_num(pts[..., 2]) > HAND_CLEAR_HEIGHT_M)
    if tall.any():
        txy = pts[tall][:, :2]
        for k, (gx, gy) in enumerate(centres):
            if ok[k]:
                c = grid.to_base(gx, gy)[:2]
                ok[k] = float(np.min(np.linalg.norm(txy - c, axis=1))) >= HAND_CLEAR_M
    free = [c for c, good in zip(centres, ok) if good]
    if not free:
        return []
    chosen = [free[len(free) // 2]]
    while len(chosen) < min(n, len(free)):
        d = [min(np.hypot(c[0] - q[0], c[1] - q[1]) for q in chosen) for c in free]
        chosen.append(free[int(np.argmax(d))])
    return chosen


def sweep_unit(task: str, seed: int, primitive: str, config: SweepConfig | None = None) -> list[ChoiceRecord]:
    """Every option of ``primitive`` for every object of ``task``/``seed``, each executed from the start state."""
    import zsip  # noqa: F401  (chooses the OpenGL back end before MuJoCo loads)
    from zsip.errors import ZsipError
    from zsip.types import Lift, MoveCamera, PickPlace

    config = config or SweepConfig()
    bench = ChoiceBench(task, seed, config)
    out: list[ChoiceRecord] = []
    try:
        if primitive == "observe":
            try:
                q, _ = bench.question("observe", None)
            except (ZsipError, ValueError) as exc:
                return [bench.not_offered(primitive, None, str(exc))]
            n = q.cube.grid.spec.cells
            values = np.linspace(0.0, n, q.cube.divisions + 1)[:: config.observe_stride]
            if config.observe_stride > 1 and values[-1] != n:
                values = np.append(values, n)
            for gx in values:
                for gy in values:
                    for layer in config.observe_layers:
                        for orient in config.observe_orients:
                            pose = q.pose(float(gx), float(gy), layer, orient)
                            look = tuple(float(v) for v in q.cube.grid.to_base(gx, gy, q.cube.LAYERS_M[layer]))
                            rec = bench.record(primitive, None, f"[{gx:.1f}; {gy:.1f}] z{layer} o{orient}")
                            out.append(bench.run(rec, MoveCamera(pose, look_at=look)))
            return out
        for name in bench.world.objects:
            try:
                q, label = bench.question(primitive, name)
            except (ZsipError, ValueError) as exc:
                out.append(bench.not_offered(primitive, name, str(exc)))
                continue
            if primitive == "push":
                for opt in q.lines:
                    out.append(bench.run(bench.record(primitive, label, opt.id), opt.meaning))
            elif primitive == "lift":
                for opt in q.keypoints:
                    action = Lift(opt.meaning.point, opt.meaning.yaw, label)
                    out.append(bench.run(bench.record(primitive, label, opt.id), action))
            else:
                mask = bench.step(primitive, name).target()[0]
                cells = free_place_cells(q, bench.obs.cam1, mask, config.place_cells)
                if not cells:
                    out.append(bench.not_offered(primitive, name, "no free place cell on the grid"))
                    continue
                for opt in q.keypoints:
                    for gx, gy in cells:
                        action = PickPlace(opt.meaning.point, opt.meaning.yaw, q.place_point(gx, gy), label)
                        rec = bench.record(primitive, label, f"{opt.id} -> [{gx:.1f}; {gy:.1f}]")
                        out.append(bench.run(rec, action))
        return out
    finally:
        bench.close()


def _unit(args) -> list[dict]:
    task, seed, primitive, config = args
    return [r.to_dict() for r in sweep_unit(task, seed, primitive, config)]


def sweep(config: SweepConfig | None = None, workers: int | None = None, progress=None) -> list[ChoiceRecord]:
    """The whole sweep, (task, seed, primitive) units in a process pool (``spawn``) of ``workers`` processes.

    ``progress(done, total, unit)`` is told of each finished unit. One
    worker runs the units in this process.
    """
    config = config or SweepConfig()
    units = [(t, s, p, config) for t in config.task_ids() for s in config.seeds for p in config.primitives]
    # the biggest first, so the pool does not end waiting on one long unit
    weight = {"observe": 3, "grasp": 2, "push": 1, "lift": 1}
    units.sort(key=lambda u: -weight.get(u[2], 1))
    workers = max(1, workers or os.cpu_count() or 1)
    rows: list[dict] = []
    if workers == 1:
        for k, u in enumerate(units, 1):
            rows += _unit(u)
            if progress:
                progress(k, len(units), u[:3])
    else:
        with ProcessPoolExecutor(workers, mp_context=get_context("spawn")) as pool:
            futures = {pool.submit(_unit, u): u for u in units}
            for k, fut in enumerate(as_completed(futures), 1):
                rows += fut.result()
                if progress:
                    progress(k, len(units), futures[fut][:3])
    records = [ChoiceRecord(**r) for r in rows]
    order = {t: i for i, t in enumerate(config.task_ids())}
    records.sort(key=lambda r: (order.get(r.task, 99), PRIMITIVES.index(r.primitive), r.seed))
    return records


# ------------------------------------------------------------------ the table
def summarise(records: Iterable[ChoiceRecord]) -> list[dict[str, Any]]:
    """One row per task and primitive: offered, executed, succeeded, failures by cause, disturbance, goal revealed."""
    groups: dict[tuple[str, str], list[ChoiceRecord]] = defaultdict(list)
    for r in records:
        groups[(r.task, r.primitive)].append(r)
    rows = []
    for (task, primitive), recs in groups.items():
        offered = [r for r in recs if r.offered]
        causes = Counter(r.failure for r in offered if not r.success and r.failure)
        ran = [r for r in offered if r.executed]
        rows.append({
            "task": task, "primitive": primitive,
            "not_offered": sorted({f"{r.object}: {r.reason}" for r in recs if not r.offered}),
            "offered": len(offered),
            "executed": len(ran),
            "succeeded": sum(r.success for r in offered),
            "failures": dict(causes),
            "untyped": sum(1 for r in offered if r.failure in ("untyped", "exception")),
            "geometry": sum(1 for r in offered if r.failure in GEOMETRY_FAILURES),
            # what the objects other than the target did, over the options that ran: mean of their summed
            # displacement per option, and the largest single displacement
            "mean_disturbance_m": float(np.mean([r.disturbance_sum_m for r in ran])) if ran else 0.0,
            "max_disturbance_m": float(max((r.disturbance_max_m for r in ran), default=0.0)),
            "moved_target": sum(r.target_moved_m >= 0.01 for r in ran),
            "goal_revealed": sum(r.goal_visible for r in offered),
        })
    return rows


def totals(records: Iterable[ChoiceRecord], task_objects_only: bool = False) -> dict[str, Any]:
    """The issue's figures over the whole sweep, by primitive: success share, geometry failures, untyped ones.

    ``task_objects_only``: over the options on the task's own objects (no desk clutter).
    """
    out: dict[str, Any] = {}
    records = [r for r in records if r.task_object or not task_objects_only]
    for p in PRIMITIVES:
        offered = [r for r in records if r.primitive == p and r.offered]
        if not offered:
            continue
        out[p] = {
            "offered": len(offered),
            "executed": sum(r.executed for r in offered),
            "succeeded": sum(r.success for r in offered),
            "success_rate": sum(r.success for r in offered) / len(offered),
            "geometry_rate": sum(r.failure in GEOMETRY_FAILURES for r in offered) / len(offered),
            "untyped": sum(r.failure in ("untyped", "exception") for r in offered),
        }
    return out


def table(records: Iterable[ChoiceRecord]) -> str:
    """The sweep as a Markdown table per task and primitive, then the totals and what was not offered."""
    records = list(records)
    rows = summarise(records)
    lines = [("| task | primitive | offered | executed | succeeded | failed (cause: n) | moved target | "
              "others moved, mean / max (m) | goal revealed |"),
             "| --- | --- | ---: | ---: | ---: | --- | ---: | --- | ---: |"]
    for r in rows:
        fails = ", ".join(f"{k}: {v}" for k, v in sorted(r["failures"].items())) or "–"
        lines.append(f"| {r['task']} | {r['primitive']} | {r['offered']} | {r['executed']} | {r['succeeded']} | "
                     f"{fails} | {r['moved_target']} | {r['mean_disturbance_m']:.3f} / {r['max_disturbance_m']:.3f} | "
                     f"{r['goal_revealed']} |")
    lines += ["", "| primitive | objects | offered | executed | succeeded | success | geometry failures | untyped |",
              "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: |"]
    for only, which in ((True, "the task's"), (False, "all (clutter too)")):
        for p, t in totals(records, only).items():
            lines.append(f"| {p} | {which} | {t['offered']} | {t['executed']} | {t['succeeded']} | "
                         f"{100 * t['success_rate']:.1f} % | {100 * t['geometry_rate']:.1f} % | {t['untyped']} |")
    skipped = sorted({(r["task"], r["primitive"], x) for r in rows for x in r["not_offered"]})
    if skipped:
        lines += ["", "Not offered (the handler's reason):", ""]
        lines += [f"- {t} {p} — {x}" for t, p, x in skipped]
    return "\n".join(lines)


__all__ = ["AXIS_TOLERANCE_M", "GEOMETRY_FAILURES", "PLACE_TOLERANCE_M", "PRIMITIVES", "ChoiceBench", "ChoiceRecord",
           "NameSegmenter", "SweepConfig", "free_place_cells", "summarise", "sweep", "sweep_unit", "table", "totals"]

"""What a benchmark task is: a seeded scene recipe, a query, its answer, an expert annotation, a judge.

A task is one module in this package that subclasses :class:`Task` and
decorates it with :func:`register`; nothing else needs to change to add one.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field, replace
from typing import ClassVar, Literal

import numpy as np

from zsip.errors import UnknownNameError, ZsipError
from zsip.sim.poses import quat_from_matrix, rotation_between, yaw_of
from zsip.sim.world import CAM2_HOLD_POINT, CAM2_POS, Look, Placed, World, WorldConfig
from zsip.tasks.grading import COMMON_OBJECTS, Verdict, grade, normalise  # noqa: F401 (normalise re-exported)
from zsip.types import Action, Pose, Vec3

Category = Literal["push", "grasp", "lift", "observe"]


@dataclass(frozen=True)
class Answer:
    """The ground truth of a query: what is accepted, its rejected near-misses, and what is too vague to count.

    ``text`` and ``synonyms`` are accepted; ``rejected`` are near-misses that
    must fail ("usb cable" for the pen drive); ``vague`` are phrasings that
    name no single thing ("clips"): graded ambiguous. ``kind`` is ``"text"``
    for a printed word (matched on the word itself, case- and
    mirror-insensitively) and ``"object"`` otherwise. The grader is
    :func:`zsip.tasks.grading.grade`.
    """

    text: str
    synonyms: tuple[str, ...] = ()
    rejected: tuple[str, ...] = ()
    vague: tuple[str, ...] = ()
    kind: Literal["object", "text"] = "object"

    @property
    def accepted(self) -> tuple[str, ...]:
        return (self.text, *self.synonyms)

    def grade(self, reply: str | None, query: str = "") -> Verdict:
        """The rule grader's verdict (correct, wrong, ambiguous) on the answer field ``reply``."""
        return grade(reply, self.accepted, self.rejected, self.vague, kind=self.kind, others=other_objects(),
                     query=query)

    def matches(self, reply: str | None) -> bool:
        """True when the rule grader calls ``reply`` correct."""
        return self.grade(reply).correct


def other_objects() -> tuple[str, ...]:
    """What else an answer may name: every object phrase a registered task accepts or rejects, and common objects."""
    found: dict[str, None] = {}
    for cls in _REGISTRY.values():
        ans = cls.answer
        if isinstance(ans, Answer) and ans.kind == "object":
            found.update(dict.fromkeys((*ans.accepted, *ans.rejected)))
    found.update(dict.fromkeys(COMMON_OBJECTS))
    return tuple(found)


# ------------------------------------------------------------- annotations
#: what an expert annotation is made of: the package's action types (``zsip.types``),
#: with ``object`` set for a push, grasp or lift
Step = Action


@dataclass(frozen=True)
class OracleAnnotation:
    """The expert's solution of one scene and the goal point PE and OSR are measured against.

    ``steps`` are actions (:data:`zsip.types.Action`); a grasp or lift whose
    ``grasp``/``yaw`` is None is grasped where its object is when it runs
    (:func:`resolve`). ``goal_point`` is where the expert's end effector ends:
    the last push's end point, the last place point, cam2's hold point, or the
    camera position.
    """

    steps: tuple[Action, ...]
    goal_point: Vec3

    def to_dict(self) -> dict:
        return {"steps": [s.to_dict() for s in self.steps], "goal_point": list(self.goal_point)}

    @property
    def moved(self) -> frozenset[str]:
        """The objects the expert's steps act on (every other one should stay where it is)."""
        return frozenset(o for o in (getattr(s, "object", None) for s in self.steps) if o)


@dataclass(frozen=True)
class Goal:
    """What must be seen to answer the query, and by which camera.

    ``label`` is a segmentation label (an object, or a text face such as
    ``"eraser/text"``); ``occluders`` are the objects hiding it at the start
    (moved away by the "solvable in principle" check); ``min_fraction`` is the
    share of its unoccluded pixels that must show; ``min_brightness``, when
    set, also asks the goal's pixels to be lit (Task II's shadow).
    """

    label: str
    camera: Literal["cam1", "cam2"] = "cam1"
    occluders: tuple[str, ...] = ()
    min_brightness: float | None = None
    min_fraction: float = 0.5
    text: str | None = None  # what a text face says (set per scene by Task.goal_for): OCR must read it


@dataclass
class Scene:
    """A built task scene: the task, its seed, the world, and the expert's annotation.

    ``initial_poses`` are every object's pose right after the world was built
    (what the disturbance metrics measure from).
    """

    task: Task
    seed: int
    world: World
    annotation: OracleAnnotation
    info: dict = field(default_factory=dict)  # per-seed facts (the text printed, the language, ...)
    initial_poses: dict[str, Pose] = field(default_factory=dict)

    @property
    def answer(self) -> Answer:
        return self.task.answer_for(self)

    def evaluate(self, answer: str | None) -> bool:
        return self.task.evaluate(self, answer)

    def grade(self, answer: str | None) -> Verdict:
        return self.task.grade(self, answer)

    @property
    def goal(self) -> Goal | None:
        """The goal to see in this scene (a text goal knows the words printed in it)."""
        return self.task.goal_for(self)


class Task(ABC):
    """Base of every benchmark task. Subclasses set the class attributes and write :meth:`layout` and :meth:`annotate`."""

    id: ClassVar[str]
    title: ClassVar[str]
    category: ClassVar[Category]
    query: ClassVar[str]
    #: the task's number in the paper (its Roman numeral, "I" ...), None for a task the paper does not have
    paper_id: ClassVar[str | None] = None
    answer: ClassVar[Answer | None] = None
    goal: ClassVar[Goal | None] = None
    #: how an episode is judged: by the answer given ("answer"), or by the world's final state ("state", Task V)
    judged_on: ClassVar[Literal["answer", "state"]] = "answer"
    shadows: ClassVar[bool] = False  # render shadows (costly on a CPU) only where the task needs them
    #: how far (m) the whole arrangement may shift and turn between seeds
    jitter_xy: ClassVar[float] = 0.03
    jitter_yaw: ClassVar[float] = np.radians(20)
    #: distractor kinds this task has no room for (``zsip.sim.objects.DISTRACTORS``; see ``tasks.clutter``)
    distractor_exclude: ClassVar[tuple[str, ...]] = ()

    # -------------------------------------------------- for subclasses
    @abstractmethod
    def layout(self, rng: np.random.Generator, origin: np.ndarray, yaw: float, info: dict) -> list[Placed]:
        """The objects of the scene around ``origin`` (x, y) turned by ``yaw``; per-seed facts go in ``info``."""

    @abstractmethod
    def annotate(self, world: World, info: dict) -> OracleAnnotation:
        """The expert solution of the scene as built."""

    def answer_for(self, scene: Scene) -> Answer:
        if self.answer is None:
            raise ZsipError(f"{self.id} has no fixed answer")
        return self.answer

    def expected_text(self, scene: Scene) -> str:
        """What a successful episode gives, in words, for records: the answer, or the state to reach."""
        return self.answer_for(scene).text

    def evaluate(self, scene: Scene, answer: str | None) -> bool:
        """Success of an episode: the grader calls the answer given correct (:meth:`grade`)."""
        return self.grade(scene, answer).correct

    def grade(self, scene: Scene, answer: str | None) -> Verdict:
        """The rule grader's verdict on ``answer``; a task judged on its state, by that state (grader ``"state"``)."""
        if self.judged_on == "state":
            ok = bool(self.evaluate(scene, answer))
            why = "the final state meets the task's condition" if ok else "the final state misses the task's condition"
            return Verdict("correct" if ok else "wrong", why, grader="state", answer=answer)
        return self.answer_for(scene).grade(answer, self.query)

    def goal_for(self, scene: Scene) -> Goal | None:
        """The goal of ``scene``: the task's, with the text to read filled in for a text face (per seed)."""
        goal = self.goal
        if goal is not None and goal.text is None and goal.label.endswith("/text") and scene.info.get("text"):
            goal = replace(goal, text=str(scene.info["text"]))
        return goal

    def reveal(self, scene: Scene) -> None:
        """Kinematically undo the occlusion — proof that the scene is solvable in principle.

        Occluders are lifted off to a free spot beside the table's work area; a
        goal for cam2 is put at the hold point with its face towards cam2.
        This teleports objects: it is for tests and checks, never for the robot.
        """
        world = scene.world
        if self.judged_on == "state" or self.goal is None:
            return
        if self.goal.camera == "cam2":
            body, normal = world.face_normals[self.goal.label]
            world.set_object_pose(body, CAM2_HOLD_POINT, _quat_turning(normal, _to_cam2()))
            return
        for k, name in enumerate(self.goal.occluders):
            world.set_object_pose(name, (0.30 + 0.15 * k, 0.45, 0.0))

    # -------------------------------------------------- building
    #: centre of the arrangement before jitter (base frame, table top)
    origin: ClassVar[tuple[float, float]] = (0.46, 0.0)

    def build(self, seed: int = 0, config: WorldConfig | None = None, clutter: int | None = None) -> Scene:
        """The scene of ``seed``: same seed, same scene; different seeds move and turn things, change colours,
        the table and the light, and the desk clutter.

        ``clutter`` is the most distractors the scene gets (None: the paper-like
        :data:`zsip.tasks.clutter.DEFAULT_CLUTTER`; 0: the task's objects alone).
        The task's own objects are the same at every clutter level.
        """
        placed, info, look = self._layout(seed, clutter)
        cfg = config or WorldConfig(shadows=self.shadows)
        world = World(placed, cfg, look)
        initial = world.object_poses()
        return Scene(self, int(seed), world, self.annotate(world, info), info, initial)

    def expert_steps(self, seed: int = 0) -> int:
        """How many steps the expert takes in ``seed``'s scene, without building a world (a sweep's guess at
        how long an episode runs: it starts the longest first)."""
        from zsip.tasks.clutter import PlannedScene

        placed, info, _ = self._layout(seed, 0)
        return len(self.annotate(PlannedScene(placed), info).steps)

    def facts(self, seed: int = 0, clutter: int | None = None) -> dict:
        """The per-seed facts of ``seed``'s scene (the word printed, the language ...), without building a world."""
        return self._layout(seed, clutter)[1]

    def _layout(self, seed: int, clutter: int | None = None) -> tuple[list[Placed], dict, Look]:
        from zsip.tasks.clutter import DEFAULT_CLUTTER, PlannedScene, place_distractors

        if not isinstance(seed, (int, np.integer)) or isinstance(seed, bool) or seed < 0:
            raise ZsipError(f"seed must be a non-negative integer, got {seed!r}")
        clutter = DEFAULT_CLUTTER if clutter is None else clutter
        if not isinstance(clutter, (int, np.integer)) or isinstance(clutter, bool) or clutter < 0:
            raise ZsipError(f"clutter must be a non-negative integer (0: no distractors), got {clutter!r}")
        rng = np.random.default_rng([int(seed), _stable_hash(self.id)])
        origin = np.array(self.origin) + rng.uniform(-self.jitter_xy, self.jitter_xy, 2)
        yaw = float(rng.uniform(-self.jitter_yaw, self.jitter_yaw))
        info: dict = {}
        placed = self.layout(rng, origin, yaw, info)
        # the look and the clutter draw from streams of their own: the task's objects do not depend on them
        look = Look.draw(_stream(seed, self.id, 2), vary_sun_direction=not self.shadows)
        extra: list[Placed] = []
        if clutter:
            steps = self.annotate(PlannedScene(placed), info).steps
            views = [s.pose.pos for s in steps if s.kind == "observe"]
            extra = place_distractors(placed, steps, _stream(seed, self.id, 1), int(clutter), exclude_kinds=self.distractor_exclude,
                                      exclude_colours=self._colour_words(placed), shadows=self.shadows, views=views)
        info["distractors"] = [p.spec.name for p in extra]
        info["table"] = look.table
        return placed + extra, info, look

    def _colour_words(self, placed: list[Placed]) -> set[str]:
        """The colours a distractor block may not take: those the query names and those of the task's objects."""
        from zsip.perception.segment import ObjectInfo, colour_words

        words = colour_words(self.query)
        words |= {ObjectInfo.from_spec(p.spec).colour for p in placed}
        return {w for w in words if w}


def _stable_hash(text: str) -> int:
    return int.from_bytes(text.encode(), "little") % (2**31)


def _stream(seed: int, task_id: str, k: int) -> np.random.Generator:
    """Random stream ``k`` of a task's seed (1: its clutter, 2: its look), one for every task id."""
    import zlib

    return np.random.default_rng([int(seed), zlib.crc32(task_id.encode()), k])


def rot2(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s], [s, c]])


def at(origin: np.ndarray, yaw: float, local_xy, z: float = 0.0) -> tuple[float, float, float]:
    """A point given in the arrangement's frame, in the base frame."""
    p = origin + rot2(yaw) @ np.asarray(local_xy, float)
    return (float(p[0]), float(p[1]), float(z))


# ------------------------------------------------------------- registry
_REGISTRY: dict[str, type[Task]] = {}


def register(task: type[Task] | str | None = None, **metadata):
    """Class decorator making a task available by its id, with its metadata (as ManiSkill registers its envs).

    ``@register("task4", paper_id="IV", category="grasp")`` sets those class
    attributes and registers the class; a bare ``@register`` (or
    ``register(cls)``) registers a class that sets ``id`` itself.
    """
    def add(cls: type[Task]) -> type[Task]:
        if isinstance(task, str):
            cls.id = task
        for name, value in metadata.items():
            setattr(cls, name, value)
        if cls.id in _REGISTRY and _REGISTRY[cls.id] is not cls:
            raise ZsipError(f"two tasks claim the id {cls.id!r}")
        _REGISTRY[cls.id] = cls
        return cls

    return add(task) if isinstance(task, type) else add


def registry() -> dict[str, type[Task]]:
    """Every registered task by id, in the order they were registered."""
    return dict(_REGISTRY)


def get_task(task_id: str) -> Task:
    if task_id not in _REGISTRY:
        raise UnknownNameError("task", task_id, registry())
    return _REGISTRY[task_id]()


def push_through(center, direction, half_depth: float, z: float, *, clearance: float = 0.04,
                 travel: float = 0.10) -> tuple[Vec3, Vec3]:
    """Start and end (TCP, base frame) of a push through ``center`` along ``direction``.

    The pusher starts ``clearance`` before the near face (``half_depth`` from
    the centre) and ends having moved that face ``travel`` forward.
    """
    c = np.asarray(center, float)[:2]
    d = np.asarray(direction, float)[:2]
    d /= np.linalg.norm(d)
    start = c - d * (half_depth + clearance)
    end = c - d * half_depth + d * travel
    return (float(start[0]), float(start[1]), float(z)), (float(end[0]), float(end[1]), float(z))


def _to_cam2() -> np.ndarray:
    d = np.subtract(CAM2_POS, CAM2_HOLD_POINT)
    return d / np.linalg.norm(d)


def _quat_turning(a, b) -> tuple[float, float, float, float]:
    """The shortest rotation taking unit vector ``a`` onto unit vector ``b`` (w, x, y, z)."""
    return quat_from_matrix(rotation_between(a, b))


def footprint(world: World, name: str) -> tuple[float, float]:
    """Extent (m) of an object's collidable parts along its own x and y axes."""
    lo, hi = np.full(2, np.inf), np.full(2, -np.inf)
    for part in world.objects[name].parts:
        if not part.collide:
            continue
        r = part.size[0]
        half = np.array(part.size[:2]) if part.shape == "box" else np.array([r, r])
        lo = np.minimum(lo, np.array(part.pos[:2]) - half)
        hi = np.maximum(hi, np.array(part.pos[:2]) + half)
    return float(hi[0] - lo[0]), float(hi[1] - lo[1])


def grasp_point(world: World, name: str) -> Vec3:
    """The centre of ``name``'s footprint where it is now, at half its height (a top-down grasp there)."""
    p = world.object_pose(name).pos
    return (p[0], p[1], p[2] + world.objects[name].height / 2)


def resolve(scene: Scene, action: Action) -> Action:
    """``action`` ready to run: a grasp point or yaw left None is taken from the world now (privileged).

    The grasp is at :func:`grasp_point` of ``action.object``, the yaw
    :func:`closing_yaw` (across its narrower side). Anything else is returned as is.
    """
    if getattr(action, "grasp", 0) is not None and getattr(action, "yaw", 0) is not None:
        return action
    grasp = action.grasp if action.grasp is not None else grasp_point(scene.world, action.object)
    yaw = action.yaw if action.yaw is not None else closing_yaw(scene.world, action.object)
    return replace(action, grasp=grasp, yaw=yaw)


def closing_yaw(world: World, name: str) -> float:
    """Yaw of the fingers' closing axis for a top-down grasp of ``name``: across its narrower side."""
    yaw = yaw_of(world.object_pose(name).quat)
    length, width = footprint(world, name)
    return yaw + np.pi / 2 if width <= length else yaw

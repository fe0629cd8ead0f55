"""Every registered task (the paper's among them): at rest as built, seeded, hidden at home, solvable in principle,
judged right."""

import json
import pkgutil
import sys

import numpy as np
import pytest

import zsip.tasks
from zsip.errors import UnknownNameError, ZsipError
from zsip.perception.grid import detect_marker
from zsip.sim.world import MARKER_POS, MARKER_SIZE
from zsip.tasks import base as task_base
from zsip.tasks import build_scene, get_task, registry
from zsip.tasks.base import Answer, Goal, OracleAnnotation, Task, closing_yaw, register, resolve
from zsip.tasks.visibility import HIDDEN_FRACTION, goal_visibility

TASKS = list(registry())
SEEDS = (0, 7)


#: the paper's tasks: id -> (its Roman numeral in the paper, category)
PAPER_TASKS = {"task1": ("I", "push"), "task2": ("II", "push"), "task3": ("III", "push"), "task4": ("IV", "grasp"),
               "task5": ("V", "grasp"), "task6": ("VI", "lift"), "task7": ("VII", "lift"), "task8": ("VIII", "observe")}


def test_the_papers_tasks_are_registered_in_the_papers_order():
    reg = registry()
    assert set(PAPER_TASKS) <= set(reg)
    assert [t for t in reg if t in PAPER_TASKS] == list(PAPER_TASKS)
    assert {t: (reg[t].paper_id, reg[t].category) for t in PAPER_TASKS} == PAPER_TASKS


@pytest.mark.parametrize("tid", TASKS)
def test_every_registered_task_keeps_the_contract(tid):
    cls = registry()[tid]
    assert issubclass(cls, Task) and cls.id == tid and isinstance(get_task(tid), cls)
    assert cls.category in {"push", "grasp", "lift", "observe"} and cls.title and cls.query.strip()
    assert cls.judged_on in {"answer", "state"}
    assert cls.judged_on == "state" or cls.goal is not None  # an answer needs a goal to see
    doc = sys.modules[cls.__module__].__doc__ or ""  # a task is one file: what it is, what is randomised, success
    assert "Randomised" in doc and "Success" in doc, cls.__module__
    paper_ids = [c.paper_id for c in registry().values() if c.paper_id is not None]
    assert len(paper_ids) == len(set(paper_ids))


def test_every_module_of_the_package_is_imported_whatever_its_name():
    names = [m.name for m in pkgutil.iter_modules(zsip.tasks.__path__)]
    assert {"base", "visibility", "snapshot", "task1"} <= set(names)
    assert all(f"zsip.tasks.{n}" in sys.modules for n in names)


def test_registry_keeps_the_order_of_registration_not_of_ids(monkeypatch):
    monkeypatch.setattr(task_base, "_REGISTRY", dict(task_base._REGISTRY))

    @register
    class Aardvark(Task):  # an id without digits that sorts before every other: registered last, listed last
        id = "aardvark"
        title = "a throwaway task"
        category = "observe"
        query = "Is there an aardvark?"
        answer = Answer("no")
        goal = Goal("nothing")

        def layout(self, rng, origin, yaw, info):
            return []

        def annotate(self, world, info):
            return OracleAnnotation((), (0.0, 0.0, 0.0))

    assert list(registry()) == [*TASKS, "aardvark"]
    assert isinstance(get_task("aardvark"), Aardvark)


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("tid", TASKS)
def test_scene_is_at_rest_as_built(tid, seed):
    scene = build_scene(tid, seed)
    w = scene.world
    before = {n: np.array(p.pos) for n, p in w.object_poses().items()}
    w.step(1.0)
    moved = {n: float(np.linalg.norm(np.array(w.object_pose(n).pos) - before[n])) for n in before}
    assert max(moved.values()) < 0.005, moved
    assert w.penetrations() == []


@pytest.mark.parametrize("tid", TASKS)
def test_same_seed_same_scene_other_seed_other_scene(tid):
    a, b, c = (build_scene(tid, s).world.object_poses() for s in (3, 3, 4))
    assert all(np.allclose(a[n].pos, b[n].pos) and np.allclose(a[n].quat, b[n].quat) for n in a)
    shift = max(np.linalg.norm(np.subtract(a[n].pos, c[n].pos)) for n in a if n in c)  # clutter differs too
    assert shift > 0.01


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("tid", TASKS)
def test_goal_hidden_at_home_and_revealed_when_the_occluder_is_moved(tid, seed):
    scene = build_scene(tid, seed)
    task = scene.task
    if task.judged_on == "state":  # Task V: an instruction judged on the final state
        assert not scene.evaluate(None)
        task.reveal(scene)
        assert scene.evaluate(None)
        return
    home = scene.world.render("cam1", depth=False)
    start = goal_visibility(scene.world, task.goal, home if task.goal.camera == "cam1" else None)
    assert start.hidden, start
    if task.goal.min_brightness is None:
        assert start.fraction < HIDDEN_FRACTION
    else:  # Task II: in the image but in deep shadow
        assert start.brightness < task.goal.min_brightness
    task.reveal(scene)
    after = goal_visibility(scene.world, scene.goal)
    # uncovered (solvable in principle); whether it is then legible is tests/tasks/test_visibility.py's question
    assert after.there, after


def test_task5_judges_the_left_right_order():
    scene = build_scene("task5", 0)
    task = scene.task
    task.reveal(scene)
    assert scene.evaluate("anything")
    w = scene.world
    red, green = w.object_pose("red_block"), w.object_pose("green_structure")
    w.set_object_pose("red_block", green.pos, red.quat)
    w.set_object_pose("green_structure", red.pos, green.quat)
    assert not scene.evaluate(None)


@pytest.mark.parametrize("tid", TASKS)
def test_marker_found_at_home_within_1cm_and_2deg(tid):
    scene = build_scene(tid, 5)
    frame = scene.world.render("cam1", depth=False)
    found = detect_marker(frame.rgb, frame.camera.K, MARKER_SIZE)
    assert found is not None
    T = frame.camera.T_base_cam @ found.T_cam_marker
    assert np.linalg.norm(T[:3, 3] - [MARKER_POS[0], MARKER_POS[1], 0.0005]) < 0.01
    # the printed marker's frame is the base frame's orientation (x far, y left, z up)
    angle = np.degrees(np.arccos(np.clip((np.trace(T[:3, :3]) - 1) / 2, -1, 1)))
    assert angle < 2.0


@pytest.mark.parametrize("tid", TASKS)
def test_annotation_is_a_plausible_expert_solution(tid):
    scene = build_scene(tid, 2)
    ann = scene.annotation
    assert ann.steps and np.all(np.isfinite(ann.goal_point))
    for step in ann.steps:
        assert step.kind in {"push", "grasp", "lift", "observe"}
        if step.kind == "push":
            start, end = np.array(step.start), np.array(step.end)
            obj = np.array(scene.world.object_pose(step.object).pos)
            # P before the object, D beyond its centre, the line passing near the centre
            d = (end - start)[:2] / np.linalg.norm((end - start)[:2])
            assert (obj - start)[:2] @ d > 0.04 and (end - obj)[:2] @ d > 0.03
            r = (obj - start)[:2]
            assert abs(d[0] * r[1] - d[1] * r[0]) < 0.01
            assert 0.005 < step.start[2] < 0.06
    assert ann.steps[-1].kind == scene.task.category or tid == "task7"
    assert all(getattr(step, "object", "camera") for step in ann.steps)  # a push, grasp or lift names its object
    json.dumps(ann.to_dict())
    assert [d["kind"] for d in ann.to_dict()["steps"]] == [step.kind for step in ann.steps]


def test_scene_keeps_the_initial_poses_and_resolve_grasps_where_the_object_is_now():
    scene = build_scene("task7", 1)
    w = scene.world
    assert set(scene.initial_poses) == set(w.objects)
    assert all(np.allclose(scene.initial_poses[n].pos, p.pos) for n, p in w.object_poses().items())
    push, lift = scene.annotation.steps
    assert resolve(scene, push) is push and lift.grasp is None and lift.yaw is None
    w.set_object_pose("eraser", (0.50, 0.10, 0.0))
    ready = resolve(scene, lift)
    assert np.allclose(ready.grasp, (0.50, 0.10, w.objects["eraser"].height / 2), atol=1e-6)
    assert ready.yaw == pytest.approx(closing_yaw(w, "eraser")) and ready.object == "eraser"
    assert scene.annotation.moved == {"eraser"}
    assert registry()["task5"].judged_on == "state" and registry()["task1"].judged_on == "answer"


def test_answers_accept_synonyms_and_reject_others():
    t1 = build_scene("task1", 0)
    assert t1.evaluate("It is a box of paper clips.")
    assert t1.evaluate("Paperclips")
    assert not t1.evaluate("a screw")
    assert not t1.evaluate(None)
    t7 = build_scene("task7", 1)
    lang = t7.info["language"]
    assert t7.evaluate(f"The text is in {lang}.")
    others = {"German", "French", "Spanish", "Italian"} - {lang}
    assert not any(t7.evaluate(o) for o in others)
    t4 = build_scene("task4", 3)
    assert t4.evaluate(t4.info["text"].lower())


def test_task_text_varies_with_the_seed():
    words = {build_scene("task6", s).info["text"] for s in range(6)}
    assert len(words) >= 3


def test_bad_task_and_seed_get_plain_errors():
    with pytest.raises(UnknownNameError, match="valid tasks: task1, task2"):
        get_task("task9")
    with pytest.raises(ZsipError, match="non-negative integer"):
        build_scene("task1", -3)

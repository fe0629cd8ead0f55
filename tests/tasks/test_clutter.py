"""Desk clutter: seeded, kept off the goal and the expert's way, and the task still hidden at the start and
solvable in principle with it; clutter 0 is the bare scene."""

import numpy as np
import pytest

from zsip.errors import ZsipError
from zsip.sim.world import MARKER_POS
from zsip.tasks import build_scene, get_task, registry
from zsip.tasks.clutter import DEFAULT_CLUTTER, PlannedScene, footprint, keep_out, overlap
from zsip.tasks.visibility import HIDDEN_FRACTION, goal_visibility

TASKS = list(registry())


def _split(task, seed, clutter=None):
    placed, info, look = task._layout(seed, clutter)
    extra = set(info["distractors"])
    return [p for p in placed if p.spec.name not in extra], [p for p in placed if p.spec.name in extra], info, look


@pytest.mark.parametrize("tid", TASKS)
def test_distractors_never_cover_the_goal_the_tasks_objects_or_the_experts_way(tid):
    task = get_task(tid)
    counts = []
    for seed in range(10):
        own, extra, info, _ = _split(task, seed)
        counts.append(len(info["distractors"]))
        goal = task.goal.label.split("/")[0] if task.goal is not None else None
        zones = keep_out(own, task.annotate(PlannedScene(own), info).steps, margin=0.0)
        for d in extra:
            fp = footprint(d.spec, d.pos, d.orientation)
            for p in own:  # on no task object (the goal among them), not even its footprint's edge
                assert not overlap(fp, footprint(p.spec, p.pos, p.orientation)), (seed, d.spec.name, p.spec.name)
            blocked = [z.why for z in zones if z.max_height < d.spec.height and overlap(z.polygon, fp)]
            assert not blocked, (seed, d.spec.name, blocked)
            assert np.linalg.norm(np.subtract(d.pos[:2], MARKER_POS)) > 0.07
        assert goal is None or goal in {p.spec.name for p in own}
    # 2-5 desk things a scene; the coins come in twos
    assert min(counts) >= 2 and max(counts) <= 2 * DEFAULT_CLUTTER
    if tid == "task8":  # no second cup-like thing beside the cup
        assert not any("mug" in d for s in range(10) for d in task.facts(s)["distractors"])


@pytest.mark.parametrize("tid", TASKS)
def test_clutter_is_seeded_and_leaves_the_tasks_own_objects_where_they_are(tid):
    task = get_task(tid)
    own_a, extra_a, info_a, look_a = _split(task, 4)
    _, extra_b, info_b, look_b = _split(task, 4)
    assert [(p.spec.name, p.pos, p.yaw) for p in extra_a] == [(p.spec.name, p.pos, p.yaw) for p in extra_b]
    assert look_a == look_b and info_a == info_b
    bare, none, info0, look0 = _split(task, 4, clutter=0)
    assert none == [] and info0["distractors"] == [] and look0 == look_a
    assert [(p.spec.name, p.pos, p.orientation) for p in bare] == [(p.spec.name, p.pos, p.orientation) for p in own_a]
    others = {tuple(task.facts(s)["distractors"]) for s in range(6)}
    looks = {task._layout(s)[2] for s in range(6)}
    assert len(others) >= 3 and len(looks) == 6


def test_the_clutter_level_bounds_the_number_of_distractors():
    task = get_task("task6")
    def kinds(info):  # the two coins are one distractor
        return len({d.split("_")[0] for d in info["distractors"]})

    assert all(1 <= kinds(task.facts(s, clutter=1)) <= 1 for s in range(5))
    assert all(kinds(task.facts(s, clutter=8)) >= 5 for s in range(5))
    with pytest.raises(ZsipError, match="clutter must be a non-negative integer"):
        task.facts(0, clutter=-1)


@pytest.mark.parametrize("tid", TASKS)
def test_goal_hidden_at_home_and_revealed_with_heavy_clutter(tid):
    scene = build_scene(tid, 3, clutter=8)
    task = scene.task
    assert len(scene.info["distractors"]) >= 5
    if task.judged_on == "state":
        assert not scene.evaluate(None)
        task.reveal(scene)
        assert scene.evaluate(None)
        return
    home = scene.world.render("cam1", depth=False)
    start = goal_visibility(scene.world, task.goal, home if task.goal.camera == "cam1" else None)
    assert start.hidden, start
    if task.goal.min_brightness is None:
        assert start.fraction < HIDDEN_FRACTION
    task.reveal(scene)
    after = goal_visibility(scene.world, scene.goal)
    assert after.there, after
    scene.world.close()


def test_a_bare_scene_has_only_the_tasks_objects():
    scene = build_scene("task1", 0, clutter=0)
    assert set(scene.world.objects) == {"eraser", "paperclip_box"} and scene.info["distractors"] == []
    scene.world.close()

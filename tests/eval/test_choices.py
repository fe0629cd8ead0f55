"""The choice-space sweep (issue 13): every option executed from the same start, typed causes, what else moved."""

import numpy as np

from zsip.eval.choices import ChoiceBench, ChoiceRecord, SweepConfig, summarise, sweep, table, totals
from zsip.eval.metrics import disturbance
from zsip.eval.summary import summary_tables
from zsip.robot.base import Failure

TYPED = {None, "no_effect", "not_offered", *(f.value for f in Failure)}


def test_a_push_that_drives_the_target_into_its_neighbour_records_the_neighbour_as_disturbed():
    bench = ChoiceBench("task7", 0)
    q, label = bench.question("push", "red_block")
    red = np.array(bench.world.object_pose("red_block").pos[:2])
    eraser = np.array(bench.world.object_pose("eraser").pos[:2])
    towards = (eraser - red) / np.linalg.norm(eraser - red)

    def along(opt):
        d = np.subtract(opt.meaning.end, opt.meaning.start)[:2]
        return float(d @ towards / np.linalg.norm(d))

    opt = max(q.lines, key=along)
    assert along(opt) > 0.8
    rec = bench.run(bench.record("push", label, opt.id), opt.meaning)
    assert rec.executed and rec.success, rec.reason
    assert rec.target_moved_m > 0.03
    assert rec.others_moved.get("eraser", 0.0) > 0.01  # the eraser, resting against it, was shoved too
    assert rec.disturbance_max_m >= rec.others_moved["eraser"]
    # the episode metric sees it the same way: the red block is not what the task's annotation moves
    assert disturbance(bench.scene)["disturbance_max_m"] > 0.03
    # a fresh start for the next option: everything back where it was
    bench.reset()
    assert np.allclose(bench.world.object_pose("eraser").pos[:2], eraser, atol=1e-6)
    bench.close()


def test_the_sweep_executes_every_offered_option_and_types_every_outcome():
    config = SweepConfig(tasks=("task6",), seeds=(0,), primitives=("lift", "push"), both_directions=False)
    records = sweep(config, workers=1)
    assert {r.primitive for r in records} == {"lift", "push"}
    assert all(r.failure in TYPED for r in records), {r.failure for r in records}
    lifts = [r for r in records if r.primitive == "lift" and r.object == "eraser"]
    assert lifts and all(r.offered and r.task_object and r.success and r.goal_visible for r in lifts)  # read in cam2
    assert all(r.action["kind"] == r.primitive for r in records if r.offered)
    assert all(not r.task_object for r in records if r.object not in ("eraser", None))  # the rest is desk clutter
    rows = {(r["task"], r["primitive"]): r for r in summarise(records)}
    offered = [r for r in records if r.primitive == "lift" and r.offered]
    assert rows[("task6", "lift")]["offered"] == len(offered)
    assert rows[("task6", "lift")]["succeeded"] == sum(r.success for r in offered)
    text = table(records)
    assert "| task6 | lift |" in text and "| task6 | push |" in text
    assert totals(records)["lift"]["untyped"] == 0


def test_not_offered_options_carry_the_handlers_reason():
    recs = [ChoiceRecord("task2", 0, "grasp", "tin", "-", offered=False, failure="not_offered",
                         reason="the tin cannot be grasped: too wide"),
            ChoiceRecord("task2", 0, "grasp", "screw", "P1", executed=True, success=True)]
    row = summarise(recs)[0]
    assert row["offered"] == 1 and row["succeeded"] == 1
    assert row["not_offered"] == ["tin: the tin cannot be grasped: too wide"]
    assert "too wide" in table(recs)


def test_the_summary_shows_the_disturbance_of_non_target_objects():
    def row(seed, total, biggest):
        return {"task": "task7", "method": "zsip", "vlm": "oracle", "seed": seed, "success": True,
                "metrics": {"tl_m": 1.0, "pe_m": 0.05, "oracle_hit": True, "disturbance_sum_m": total,
                            "disturbance_max_m": biggest}}

    md = summary_tables([row(0, 0.02, 0.015), row(1, 0.04, 0.03)])
    assert "## Disturbance of non-target objects" in md
    assert "| zsip | oracle | 0.030 / 0.030 |" in md

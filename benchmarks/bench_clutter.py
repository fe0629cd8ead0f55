"""Cluttered scenes, measured over seeds (issue 15): each task's goal hidden at the start and uncovered when its
occluder is taken away, the expert's success, the physics at rest, the marker found.

For every task and seed (0-19 by default, the default clutter level): the goal's visible share at home (hidden
means < 10 %; Task II: too dark), whether it is there once ``Task.reveal`` takes the occluder off, the
largest drift of any object in the first second (< 0.05 mm as the bare scenes), whether the ArUco marker is
detected at home, and whether the ``expert`` method solves the episode. Prints a table per task; exits 0
whatever the figures (benchmarks report, tests judge).

    python benchmarks/bench_clutter.py [--seeds 20] [--clutter 5] [--workers 1] [--no-expert]
"""

from __future__ import annotations

import argparse
import os
import time
from concurrent.futures import ProcessPoolExecutor

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np


def one(tid: str, seed: int, clutter: int, expert: bool) -> dict:
    from zsip.perception.grid import detect_marker
    from zsip.sim.world import MARKER_SIZE
    from zsip.tasks import build_scene
    from zsip.tasks.visibility import HIDDEN_FRACTION, goal_visibility

    scene = build_scene(tid, seed, clutter=clutter)
    w, task = scene.world, scene.task
    row = {"task": tid, "seed": seed, "distractors": len(scene.info["distractors"])}
    home = w.render("cam1", depth=False)
    row["marker"] = detect_marker(home.rgb, home.camera.K, MARKER_SIZE) is not None
    before = {n: np.array(p.pos) for n, p in w.object_poses().items()}
    if task.judged_on == "state":
        row["hidden"] = not scene.evaluate(None)
    else:
        vis = goal_visibility(w, task.goal, home if task.goal.camera == "cam1" else None)
        row["hidden"] = bool(vis.hidden and (task.goal.min_brightness is not None or vis.fraction < HIDDEN_FRACTION))
        row["fraction"] = vis.fraction
    snap = w.snapshot()
    w.step(1.0)
    row["drift_mm"] = 1000 * max(float(np.linalg.norm(np.array(w.object_pose(n).pos) - p)) for n, p in before.items())
    with w.restored(snap):
        task.reveal(scene)
        row["revealed"] = bool(scene.evaluate(None)) if task.judged_on == "state" else \
            goal_visibility(w, scene.goal).there
    w.close()
    if expert:
        from zsip.eval.episode import EpisodeConfig, run_episode

        t = time.perf_counter()
        ep = run_episode(tid, seed, None, EpisodeConfig(method="expert", clutter=clutter))
        row.update(expert=bool(ep.success), expert_status=ep.status, expert_s=time.perf_counter() - t,
                   disturbance_max_mm=1000 * ep.metrics.get("disturbance_max_m", 0.0))
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--clutter", type=int, default=None, help="default: the paper-like level")
    ap.add_argument("--tasks", default="all")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--no-expert", action="store_true")
    args = ap.parse_args()
    from zsip.tasks import registry
    from zsip.tasks.clutter import DEFAULT_CLUTTER

    clutter = DEFAULT_CLUTTER if args.clutter is None else args.clutter
    tids = list(registry()) if args.tasks == "all" else args.tasks.split(",")
    jobs = [(t, s, clutter, not args.no_expert) for t in tids for s in range(args.seeds)]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(args.workers) as pool:
        rows = list(pool.map(one, *zip(*jobs)))
    print(f"clutter {clutter}, seeds 0-{args.seeds - 1}, {time.perf_counter() - t0:.0f} s")
    print(f"{'task':6} {'distr.':>6} {'hidden':>7} {'revealed':>8} {'marker':>7} {'expert':>7} {'drift mm':>9} "
          f"{'disturb mm':>10}  failures")
    for tid in tids:
        rs = [r for r in rows if r["task"] == tid]
        n = len(rs)
        fails = [f"s{r['seed']}:{r.get('expert_status')}" for r in rs if "expert" in r and not r["expert"]]
        fails += [f"s{r['seed']}:shown" for r in rs if not r["hidden"]]
        fails += [f"s{r['seed']}:covered" for r in rs if not r["revealed"]]
        fails += [f"s{r['seed']}:no marker" for r in rs if not r["marker"]]
        ex = f"{sum(r['expert'] for r in rs)}/{n}" if "expert" in rs[0] else "-"
        dist = np.mean([r["distractors"] for r in rs])
        disturb = max((r.get("disturbance_max_mm", 0.0) for r in rs), default=0.0)
        print(f"{tid:6} {dist:6.1f} {sum(r['hidden'] for r in rs):4d}/{n:<2} {sum(r['revealed'] for r in rs):5d}/{n:<2} "
              f"{sum(r['marker'] for r in rs):4d}/{n:<2} {ex:>7} {max(r['drift_mm'] for r in rs):9.4f} "
              f"{disturb:10.1f}  {' '.join(fails)}")


if __name__ == "__main__":
    main()

"""Simulator speed: scene build, frame rendering, physics steps per second, for every task.

Targets (issue 2): build < 1.5 s, 640x480 RGB < 60 ms with shadows off where a
task does not need them, physics >= 20,000 steps/s with a task's objects.
Issue 15 (recognisable objects, desk clutter): RGB at most 1.5x the bare
scenes' (Task II with its shadow <= 150 ms), a build after the first <= 0.3 s.
``--clutter N`` sets the scenes' clutter (default: the paper-like level; 0:
the bare scenes). The build column is a scene's second build in the process
(another seed: the first pays for parsing and drawing what is cached), the
``cpu ms`` column the process's CPU time per RGB frame (the renderer's threads
included: steadier than wall time on a shared machine), ``detail cpu ms``
the same for one native-detail frame (RGB, depth and segmentation at
``detail_scale`` times the size: what a zoomed view is cut from).
Prints a table; exits 0 whatever the figures (benchmarks report, tests judge).
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
from timing import median_ms  # noqa: E402  (benchmarks/ is the script folder)

from zsip.sim.world import World  # noqa: E402
from zsip.tasks import build_scene, registry  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description="simulator speed per task")
    ap.add_argument("--clutter", type=int, default=None, help="most distractors a scene gets (0: bare scenes)")
    args = ap.parse_args()
    t = time.perf_counter()
    World([]).close()  # parses the Menagerie meshes once per process
    first = time.perf_counter() - t
    print(f"first world of the process (parses the Panda): {first:.2f} s; clutter {args.clutter}")
    print(f"{'task':6} {'shadows':>7} {'build s':>8} {'rgb ms':>7} {'cpu ms':>7} {'depth ms':>8} {'seg ms':>7} "
          f"{'detail cpu ms':>13} {'steps/s':>9} {'x realtime':>10}")
    for tid in registry():
        build_scene(tid, 0, clutter=args.clutter).world.close()
        t = time.perf_counter()
        scene = build_scene(tid, 1, clutter=args.clutter)
        build = time.perf_counter() - t
        w = scene.world
        rgb = median_ms(lambda: w.render_rgb("cam1"), 10)
        cpu = _cpu_ms(lambda: w.render_rgb("cam1"), 10)
        depth = median_ms(lambda: w.render_depth("cam1"), 10)
        seg = median_ms(lambda: w.render_seg("cam1"), 10)
        detail = _cpu_ms(lambda: w.render("cam1", scale=w.config.detail_scale), 5)
        n = 5000
        t = time.perf_counter()
        mujoco.mj_step(w.model, w.data, nstep=n)
        rate = n / (time.perf_counter() - t)
        print(f"{tid:6} {str(w.config.shadows):>7} {build:8.3f} {rgb:7.1f} {cpu:7.1f} {depth:8.1f} {seg:7.1f} "
              f"{detail:13.1f} {rate:9.0f} {rate * w.model.opt.timestep:10.1f}")
        w.close()


def _cpu_ms(fn, n: int) -> float:
    import statistics

    fn()
    times = []
    for _ in range(n):
        c = time.process_time()
        fn()
        times.append(time.process_time() - c)
    return 1000 * statistics.median(times)


if __name__ == "__main__":
    main()

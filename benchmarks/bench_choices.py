"""The choice-space sweep (issue 13): every option the Enhanced Observations offer, executed, in a table.

For every task x seed, from the initial state, every push line (both
directions), every grasp keypoint with free place cells, every lift keypoint
and every observe-cube vertex x orientation is executed from a fresh copy of
the start (:mod:`zsip.eval.choices`). Prints the table per task and
primitive (offered, executed, succeeded, failures by cause, what else moved,
goal revealed), the totals the issue measures, and the run time. Usage:

    python benchmarks/bench_choices.py [--quick] [--tasks task1,task7] [--seeds 0,1,2] [--workers 2]
                                       [--out sweep.jsonl] [--table sweep.md]

The default is the issue's sweep: 8 tasks x 3 seeds, 2 worker processes
(about 15 minutes on two free cores: 5 900 options). ``--quick``: one seed, one place cell,
one push direction, the cube's corners only (a minute or two). Exits 0
whatever the figures are.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace
from pathlib import Path

import zsip  # noqa: F401  (chooses the OpenGL back end before MuJoCo loads)
from zsip.eval.choices import GEOMETRY_FAILURES, SweepConfig, sweep, table, totals


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="one seed, one place cell, one push direction, cube corners")
    ap.add_argument("--tasks", default="", help="comma-separated task ids (default: all)")
    ap.add_argument("--seeds", default="", help="comma-separated seeds (default 0,1,2; --quick: 0)")
    ap.add_argument("--primitives", default="", help="comma-separated: push,grasp,lift,observe (default: all)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=None, help="write every option's record as JSON lines here")
    ap.add_argument("--table", type=Path, default=None, help="write the Markdown table here too")
    args = ap.parse_args()
    tasks = tuple(t for t in args.tasks.split(",") if t)
    config = SweepConfig.quick(tasks) if args.quick else SweepConfig(tasks=tasks)
    if args.seeds:
        config = replace(config, seeds=tuple(int(s) for s in args.seeds.split(",")))
    if args.primitives:
        config = replace(config, primitives=tuple(p for p in args.primitives.split(",") if p))
    t0 = time.perf_counter()

    def progress(done, total, unit):
        print(f"[{time.perf_counter() - t0:6.0f} s] {done}/{total} {'/'.join(map(str, unit))}", file=sys.stderr,
              flush=True)

    records = sweep(config, workers=args.workers, progress=progress)
    wall = time.perf_counter() - t0
    text = table(records)
    n_tasks, n_seeds = len(config.task_ids()), len(config.seeds)
    footer = (f"\n{len(records)} options over {n_tasks} tasks x {n_seeds} seeds in {wall / 60:.1f} min "
              f"({args.workers} worker processes)")
    print(text + footer)
    t = totals(records)
    for only, which in ((True, "the task's objects"), (False, "all objects, desk clutter too")):
        gl = [r for r in records if r.offered and r.primitive in ("grasp", "lift") and (r.task_object or not only)]
        if gl:
            print(f"grasp + lift on {which}: {sum(r.success for r in gl)}/{len(gl)} succeeded "
                  f"({100 * sum(r.success for r in gl) / len(gl):.1f} %)")
    if "push" in t:
        print(f"push: {t['push']['executed']}/{t['push']['offered']} executed")
    offered = [r for r in records if r.offered]
    if offered:
        geo = sum(r.failure in GEOMETRY_FAILURES for r in offered)
        print(f"geometry failures ({', '.join(GEOMETRY_FAILURES)}): {geo}/{len(offered)} "
              f"({100 * geo / len(offered):.1f} %); untyped failures: "
              f"{sum(r.failure in ('untyped', 'exception') for r in offered)}")
    if args.out:
        with args.out.open("w") as f:
            for r in records:
                f.write(json.dumps(r.to_dict(), default=float) + "\n")
    if args.table:
        args.table.write_text(text + footer + "\n")


if __name__ == "__main__":
    main()

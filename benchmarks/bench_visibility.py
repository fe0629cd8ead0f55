"""The oracle's success per task under the reader's visibility test, against the old one (uncovered only).

"Visible" (``zsip.tasks.visibility``) asks the goal to be uncovered *and*
legible: an object at least ``MIN_SPAN_PX`` long, a text read by the OCR, in
an image the model was given. The old test asked only the first half. This
runs ZS-IP with the oracle on every answer task under both, and prints, per
task, the success and what the legibility test measured on the expert's
final images (the span in px, or what the OCR read). Usage:

    python benchmarks/bench_visibility.py [--seeds 5] [--tasks task1,...]

Exits 0 whatever the figures are.
"""

from __future__ import annotations

import argparse
import time
from unittest import mock

import zsip  # noqa: F401  (chooses the OpenGL back end before MuJoCo loads)
from zsip.baselines.expert import run_expert
from zsip.eval.episode import EpisodeConfig, run_episode
from zsip.tasks import build_scene, registry, visibility


def _old_test(goal, images):
    """The test before: uncovered is enough (no size, no OCR)."""
    return 0.0, None, True


def oracle_success(tid: str, seeds: range, old: bool) -> tuple[int, list[str]]:
    wins, why = 0, []
    with mock.patch.object(visibility, "_legibility", _old_test) if old else _nothing():
        for seed in seeds:
            ep = run_episode(tid, seed, None, EpisodeConfig(animation_period_s=0))
            wins += ep.success
            if not ep.success:
                why.append(f"seed {seed}: {ep.status}")
    return wins, why


class _nothing:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


def measured(tid: str, seed: int) -> str:
    scene = build_scene(tid, seed)
    vis = run_expert(scene).visibility
    scene.world.close()
    if vis is None:
        return "judged on the state"
    what = f"OCR read {vis['read']!r}" if vis["read"] is not None else f"span {vis['span_px']:.0f} px"
    return f"{what}; {vis['reason']}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--tasks", default=",".join(t for t in registry() if t.startswith("task")))
    args = ap.parse_args()
    seeds = range(args.seeds)
    t0 = time.perf_counter()
    print(f"oracle (zsip) success over seeds 0-{args.seeds - 1}; min span {visibility.MIN_SPAN_PX:.0f} px\n")
    print(f"{'task':6} {'old test':>9} {'reader':>7}  what the expert's final images show (seed 0)")
    for tid in args.tasks.split(","):
        old, _ = oracle_success(tid, seeds, old=True)
        new, why = oracle_success(tid, seeds, old=False)
        print(f"{tid:6} {old:>5}/{len(seeds)} {new:>4}/{len(seeds)}  {measured(tid, 0)}"
              + (f"  [fails: {', '.join(why)}]" if why else ""), flush=True)
    print(f"\n{time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()

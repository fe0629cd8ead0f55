"""The oracle's success per task under the reader's visibility test, against the old one (uncovered only).

"Visible" (``zsip.tasks.visibility``) asks the goal to be uncovered *and*
legible: an object at least ``MIN_SPAN_PX`` long, a text read by the OCR, in
an image the model was given. The old test asked only the first half. This
runs ZS-IP with the oracle on every answer task under the old test, under the
reader's test on the wrist image alone (as before zoomed views were sent),
and under the reader's test on every image sent, and prints, per task, the
success and what the legibility test measured on the expert's final images
(the span in px in the wrist image and in the best image, or what the OCR
read). Usage:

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


_reader_test = visibility._legibility


def _wrist_only(goal, images):
    """The reader's test on the first image only: the wrist image (or cam2), no zoomed view."""
    return _reader_test(goal, images[:1])


TESTS = {"old": _old_test, "wrist": _wrist_only, "reader": None}


def oracle_success(tid: str, seeds: range, test: str) -> tuple[int, list[str]]:
    wins, why = 0, []
    with mock.patch.object(visibility, "_legibility", TESTS[test]) if TESTS[test] else _nothing():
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
    with mock.patch.object(visibility, "_legibility", _wrist_only):
        wrist = run_expert(scene).visibility
    scene.world.close()
    scene = build_scene(tid, seed)
    vis = run_expert(scene).visibility
    scene.world.close()
    if vis is None:
        return "judged on the state"
    if vis["read"] is not None:
        return f"OCR reads {wrist['read']!r} in the wrist image, {vis['read']!r} in the best image"
    return f"span {wrist['span_px']:.0f} px in the wrist image, {vis['span_px']:.0f} px in the best image"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--tasks", default=",".join(t for t in registry() if t.startswith("task")))
    args = ap.parse_args()
    seeds = range(args.seeds)
    t0 = time.perf_counter()
    print(f"oracle (zsip) success over seeds 0-{args.seeds - 1}; min span {visibility.MIN_SPAN_PX:.0f} px\n")
    print(f"{'task':6} {'old test':>9} {'wrist only':>11} {'reader':>7}  what the expert's final images show (seed 0)")
    n = len(seeds)
    for tid in args.tasks.split(","):
        old, _ = oracle_success(tid, seeds, "old")
        wrist, _ = oracle_success(tid, seeds, "wrist")
        new, why = oracle_success(tid, seeds, "reader")
        print(f"{tid:6} {old:>5}/{n} {wrist:>8}/{n} {new:>4}/{n}  {measured(tid, 0)}"
              + (f"  [fails: {', '.join(why)}]" if why else ""), flush=True)
    print(f"\n{time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()

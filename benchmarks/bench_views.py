"""What the model is shown once the goal is revealed: the goal's size in every image of the answering question.

For every task x seed, a ZS-IP episode with the oracle runs; the question the
analyser answered from (the last one) is kept, and for each of its images
(the wrist view, the zoomed view of the uncovered region, cam2's view) the
goal's longest side in pixels is measured from that image's segmentation (the
simulator's, privileged: a benchmark may). Prints a row per task: the
largest extent over the images (target: >= 80 px) and which image it is in,
plus images and estimated image tokens per episode.

    python benchmarks/bench_views.py [--seeds 3] [--tasks task1,task4]
"""

from __future__ import annotations

import argparse

import numpy as np

from zsip.agent.loop import Agent
from zsip.agent.questions import AnalyserQuestion
from zsip.oracle import OracleVLM
from zsip.perception.segment import SimSegmenter
from zsip.perception.zoom import region_box
from zsip.robot.mujoco_robot import MujocoRobot
from zsip.tasks import build_scene, registry

TARGET_PX = 80


class KeepingOracle(OracleVLM):
    """The oracle, keeping the last analyser question it was asked."""

    last: AnalyserQuestion | None = None

    def answer(self, question, noisy):
        if isinstance(question, AnalyserQuestion):
            self.last = question
        return super().answer(question, noisy)


def extent(frame, label: str) -> int:
    box = region_box(frame.mask(label)) if frame is not None else None
    return 0 if box is None else int(max(box[2] - box[0], box[3] - box[1]))


def measure(task: str, seed: int) -> dict:
    scene = build_scene(task, seed)
    oracle = KeepingOracle(scene=scene)
    agent = Agent(MujocoRobot(scene.world), oracle, SimSegmenter.for_world(scene.world))
    result = agent.run(scene.task.query)
    q, goal = oracle.last, scene.task.goal
    sizes = {}
    if q is not None and goal is not None:
        sizes = {"wrist": extent(q.frame, goal.label), "zoom": extent(q.zoom, goal.label),
                 "cam2": extent(q.cam2, goal.label)}
    images = sum(s.images_sent for s in result.steps)
    scene.world.close()
    return {"resolved": result.status == "resolved", "sizes": sizes, "images": images,
            "image_tokens": oracle.usage.totals().image_tokens}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--tasks", default="all")
    args = ap.parse_args()
    tasks = list(registry()) if args.tasks == "all" else args.tasks.split(",")
    print(f"{'task':8} {'goal':16} {'largest px':>10} {'in':6} {'>=80':>5} {'images/ep':>9} {'img tokens/ep':>13}")
    for task in tasks:
        rows = [measure(task, s) for s in range(args.seeds)]
        goal = registry()[task].goal
        best = [max(r["sizes"].items(), key=lambda kv: kv[1]) if r["sizes"] else ("-", 0) for r in rows]
        px = min(b[1] for b in best)
        where = max({b[0] for b in best}, key=[b[0] for b in best].count)
        print(f"{task:8} {goal.label if goal else '(state)':16} {px:>10} {where:6} "
              f"{'yes' if px >= TARGET_PX or goal is None else 'NO':>5} "
              f"{np.mean([r['images'] for r in rows]):>9.1f} {np.mean([r['image_tokens'] for r in rows]):>13.0f}")


if __name__ == "__main__":
    main()

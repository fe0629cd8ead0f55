"""One simulated episode end to end: scene, robot, the method (the ZS-IP loop with a VLM, or the expert), judging,
metrics (:func:`zsip.eval.metrics.episode_metrics`, the same for every method), records.

Writes into the episode folder as it goes: every image (raw and annotated),
``episode.json`` after every step (so a crash loses nothing), and at the end
``report.html`` and ``cam1.gif`` (cam1 over the whole episode, one frame per
``animation_period_s`` of simulated time).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image

from zsip.agent.judge import judge_episode, make_judge
from zsip.agent.loop import Agent, AgentConfig
from zsip.baselines.expert import run_expert
from zsip.baselines.methods import get_method
from zsip.errors import ZsipError
from zsip.eval.metrics import episode_metrics
from zsip.eval.records import EpisodeWriter
from zsip.eval.report import write_report
from zsip.perception.segment import SimSegmenter
from zsip.robot.mujoco_robot import MujocoRobot
from zsip.tasks import build_scene
from zsip.tasks.base import Scene
from zsip.types import Episode, StepRecord


@dataclass
class EpisodeConfig:
    method: str = "zsip"
    vlm: str = "oracle"
    oracle_noise: float = 0.0
    judge: str | None = None  # a model judge's VLM string (text only); None: the rule grader alone
    max_steps: int = 5
    animation_period_s: float = 1.0  # simulated seconds between animation frames; 0 turns it off
    agent: AgentConfig | None = None
    oracle_latency: float = 0.0  # seconds the oracle waits before each reply (a slow model; it uses no CPU)
    oracle_jitter: float = 0.0  # ... drawn uniformly within this many seconds of oracle_latency
    cache: str | Path | None = None  # the response cache (a folder or a .jsonl file, zsip.vlm.cache); None: off
    clutter: int | None = None  # the most desk distractors in the scene (zsip.tasks.clutter); None: the default, 0: none


class Animation:
    """cam1 frames taken every ``period`` simulated seconds while the robot moves."""

    def __init__(self, period: float, size=(320, 240)):
        self.period, self.size = period, size
        self.frames: list[Image.Image] = []
        self._next = 0.0

    def __call__(self, world) -> None:
        if self.period <= 0 or world.data.time < self._next:
            return
        self._next = world.data.time + self.period
        self.frames.append(Image.fromarray(world.render_rgb("cam1")).resize(self.size))

    def write(self, path: Path) -> Path | None:
        if not self.frames:
            return None
        self.frames[0].save(path, save_all=True, append_images=self.frames[1:], duration=250, loop=0)
        return path


def judge(scene: Scene, status: str, answer: str | None, judge_vlm=None) -> bool:
    """A task judged on its state (Task V) by the world at the end (and the method must have said it is done);
    the rest by the answer, with the rule grader (and the model judge ``judge_vlm`` when given:
    :func:`zsip.agent.judge.judge_episode`)."""
    return judge_episode(scene, status, answer, judge_vlm).success


def run_episode(task: str, seed: int, out: Path | None, config: EpisodeConfig | None = None) -> Episode:
    """Run ``task``/``seed`` with the configured method and VLM; write the folder ``out`` (None: write nothing).

    Every method, the expert included, returns its outcome (status, answer,
    steps, last end point); the episode is judged and measured here, once,
    with :func:`zsip.eval.metrics.episode_metrics`.
    """
    cfg = config or EpisodeConfig()
    method = get_method(cfg.method)
    judge_vlm = make_judge(cfg.judge) if cfg.judge else None  # a bad VLM string fails before the episode runs
    t0 = time.perf_counter()
    scene = build_scene(task, seed, clutter=cfg.clutter)
    writer = EpisodeWriter(out) if out is not None else None
    anim = Animation(cfg.animation_period_s if writer else 0.0)
    robot = MujocoRobot(scene.world, on_step=anim if anim.period > 0 else None)
    ep = Episode(task=task, query=scene.task.query, method=cfg.method, vlm=cfg.vlm if method.uses_vlm else "none",
                 seed=seed, expected=scene.task.expected_text(scene))

    def progress(rec: StepRecord) -> None:
        ep.steps.append(rec)
        if writer:
            ep.status = "running"
            writer.write(ep)

    try:
        if method.uses_vlm:
            outcome, usage = _run_agent(scene, robot, cfg, method, writer, progress)
        else:
            save = writer.save_frame if writer else None
            outcome, usage = run_expert(scene, robot, save_frame=save, on_step=progress), (None, None)
        ep.status, ep.answer, ep.steps = outcome.status, outcome.answer, list(outcome.steps)
        judged = judge_episode(scene, outcome.status, outcome.answer, judge_vlm)
        ep.success, ep.verdict, ep.grader = judged.success, judged.verdict.verdict, judged.verdict.grader
        ep.verdict_reason, ep.verdicts = judged.verdict.reason, judged.verdicts
        if judged.judge_error:
            ep.verdicts["model_error"] = judged.judge_error
        ep.metrics = episode_metrics(scene, outcome, path_length_m=robot.path_length,
                                     wall_s=time.perf_counter() - t0, usage=usage[0], usage_before=usage[1])
        if writer:
            _finish(ep, scene, writer, anim)
    finally:
        scene.world.close()
    return ep


def _run_agent(scene: Scene, robot: MujocoRobot, cfg: EpisodeConfig, method, writer: EpisodeWriter | None,
               progress) -> tuple:
    """The ZS-IP loop (as the method configures it) on ``scene``: its result and the VLM's usage (end, start)."""
    from zsip.vlm import make_vlm

    if cfg.vlm == "oracle":  # the privileged reasoner is given the scene it may read
        vlm = make_vlm("oracle", noise=cfg.oracle_noise, seed=scene.seed, scene=scene,
                       latency_s=cfg.oracle_latency, jitter_s=cfg.oracle_jitter, cache=cfg.cache)
    else:
        if cfg.oracle_noise:
            raise ZsipError("--oracle-noise applies only to --vlm oracle")
        if cfg.oracle_latency or cfg.oracle_jitter:
            raise ZsipError("--oracle-latency applies only to --vlm oracle")
        vlm = make_vlm(cfg.vlm, cache=cfg.cache)
    usage0 = vlm.usage.totals()  # before the method's set-up calls (a RAIG pick counts too)
    agent_cfg = cfg.agent or method.agent_config(cfg.max_steps, scene, vlm)

    def save(name: str, rgb: np.ndarray) -> str:
        return writer.save_rgb(name, rgb) if writer else ""

    def step_done(rec: StepRecord) -> None:  # a reader (files:, human) sees how the episode goes
        vlm.notify(f"{scene.task.id} seed {scene.seed}, step {rec.t}: {rec.outcome}")
        progress(rec)

    agent = Agent(robot, vlm, SimSegmenter.for_world(scene.world), agent_cfg, save_image=save, on_step=step_done)
    result = agent.run(scene.task.query)
    return result, (vlm.usage.totals(), usage0)


def _finish(ep: Episode, scene: Scene, writer: EpisodeWriter, anim: Animation) -> None:
    """The final cam1 image, the animation, ``episode.json`` and ``report.html``."""
    writer.save_rgb("final_cam1", scene.world.render("cam1", depth=False).rgb)
    gif = anim.write(writer.out / "cam1.gif")
    writer.write(ep)
    write_report(ep, writer.out, animation=gif.name if gif else None)

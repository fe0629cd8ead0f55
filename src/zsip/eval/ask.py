"""``zsip ask``: the loop on a free-form question, on any scene: no task file, no success judging.

The same :class:`~zsip.agent.loop.Agent` as a benchmark episode, on a rig
(:func:`zsip.lab.rig.build_rig`: the simulated Panda on a task's scene, a
real Franka with RealSense cameras, or a real Franka's dry run in its twin).
The folder it writes is an episode's — ``episode.json`` (rewritten after every
step), ``images/``, ``report.html`` — plus ``commands.json``, every command a
real (or dry-run) robot was sent after its safety checks. The episode's
``task`` is the scene's id (or ``free-form``), ``expected`` is empty, and its
``verdict`` is ``not judged``: nobody knows the answer to a question asked of
a real table. ``status`` is the loop's (``resolved``, ``max_steps``,
``vlm_error``) or ``robot_error`` (the robot could not be reached or refused
to start), ``not_enabled`` (the first motion was not confirmed) or
``stopped`` (Ctrl-C: the robot was stopped, the record written, and the
interrupt goes on). A Franka (or its dry run) is first sent home, where the
paper's images are taken: that is the motion the operator confirms.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from zsip.agent.loop import Agent
from zsip.baselines.methods import get_method
from zsip.errors import ZsipError
from zsip.eval.metrics import usage_metrics
from zsip.eval.records import EpisodeWriter, json_default
from zsip.eval.report import _value, render_template, step_view
from zsip.lab.rig import build_rig
from zsip.types import Episode, StepRecord


@dataclass
class AskConfig:
    robot: str = "sim"  # sim | franka:IP | franka (IP from lab.yaml)
    scene: str | None = None  # a task's scene (simulation, or a real robot's --dry-run)
    seed: int = 0
    camera: str | None = None  # realsense:SERIAL
    cam2: str | None = None
    lab: Path | None = None  # lab.yaml
    vlm: str = "oracle"
    method: str = "zsip"
    segmenter: str = "auto"  # auto | sim | grounded-sam
    max_steps: int = 5
    dry_run: bool = False
    confirm: Callable[[str], bool] | None = None  # the first motion's question (None: none is asked)


def run_ask(question: str, out: Path, config: AskConfig | None = None) -> Episode:
    """Run the loop on ``question`` with the configured rig and VLM; write the episode folder ``out``."""
    cfg = config or AskConfig()
    if not question or not question.strip():
        raise ZsipError("the question is empty; ask something about the table, e.g. \"What is under the red cup?\"")
    method = get_method(cfg.method)
    if not method.uses_vlm:
        raise ZsipError(f"--method {cfg.method} runs a task's expert annotation; `zsip ask` has no task: use a VLM method")
    if cfg.vlm == "oracle" and cfg.scene is None:
        raise ZsipError("the oracle reads a simulated task's world: give --scene TASK (e.g. --scene task1), "
                        "or a real VLM with --vlm")
    writer = EpisodeWriter(out)
    t0 = time.perf_counter()
    rig = build_rig(cfg.robot, scene=cfg.scene, seed=cfg.seed, camera=cfg.camera, cam2=cfg.cam2, lab=cfg.lab,
                    dry_run=cfg.dry_run, segmenter=cfg.segmenter, confirm=cfg.confirm)
    ep = Episode(task=cfg.scene or "free-form", query=question.strip(), method=cfg.method, vlm=cfg.vlm, seed=cfg.seed,
                 expected="", verdict="not judged", grader="none",
                 verdict_reason="a free-form question: `zsip ask` does not judge answers")
    try:
        from zsip.vlm import make_vlm

        if cfg.vlm == "oracle":
            vlm = make_vlm("oracle", seed=cfg.seed, scene=rig.scene)
        else:
            vlm = make_vlm(cfg.vlm)
        usage0 = vlm.usage.totals()

        def step_done(rec: StepRecord) -> None:
            vlm.notify(f"ask, step {rec.t}: {rec.outcome}")
            ep.steps.append(rec)
            writer.write(ep)

        agent_cfg = method.agent_config(cfg.max_steps, rig.scene, vlm)
        agent = Agent(rig.robot, vlm, rig.segmenter, agent_cfg, save_image=writer.save_rgb, on_step=step_done)
        error = None
        try:
            if rig.info.get("robot") != "sim":  # a real arm starts wherever it was left: the paper's images are from home
                home = rig.robot.home()
                if not home.ok:
                    raise ZsipError(f"the robot could not go home before the first image: {home.reason}")
            result = agent.run(ep.query)
            ep.status, ep.answer, ep.steps = result.status, result.answer, list(result.steps)
            error = result.error
        except KeyboardInterrupt:
            ep.status, error = "stopped", "stopped by Ctrl-C (the robot was stopped)"
            raise
        except ZsipError as exc:
            from zsip.robot.franka import NotEnabled

            ep.status = "not_enabled" if isinstance(exc, NotEnabled) else "robot_error"
            error = str(exc)
        finally:
            ep.metrics = {
                "tl_m": round(float(rig.robot.path_length), 4),
                "n_steps": len(ep.steps),
                "images_sent": sum(s.images_sent for s in ep.steps),
                **usage_metrics(vlm.usage.totals(), usage0),
                "wall_s": round(time.perf_counter() - t0, 2),
                "rig": rig.info,
            }
            if error:
                ep.metrics["error"] = error
            commands = list(getattr(rig.robot, "log", []))
            if commands:
                (writer.out / "commands.json").write_text(json.dumps(commands, indent=1, default=json_default))
                ep.metrics["commands_sent"] = len(commands)
            _finish(ep, writer, rig)
    finally:
        rig.close()
    return ep


def _finish(ep: Episode, writer: EpisodeWriter, rig) -> None:
    try:
        frame = rig.camera.capture() if rig.camera is not None else None
        if frame is not None:
            writer.save_rgb("final_cam1", frame.rgb)
    except Exception:  # the last picture is a courtesy; the record matters
        pass
    writer.write(ep)
    write_ask_report(ep, writer.out)


def write_ask_report(ep: Episode, out: Path) -> Path:
    """``report.html`` of an ask episode: the episode page, headed by the answer instead of a verdict."""
    from zsip.eval.summary import answered_by

    out = Path(out)
    metrics = [(k, _value(v)) for k, v in (ep.metrics or {}).items() if not isinstance(v, dict)]
    nested = [(k, v) for k, v in (ep.metrics or {}).items() if isinstance(v, dict)]
    extra = []
    if (out / "images/final_cam1.png").is_file():
        extra.append({"name": "cam1 at the end", "src": "images/final_cam1.png", "missing": None})
    status = "answered" if ep.answer else "unanswered"
    page = render_template(
        "report.html", ep=ep, status=status, answered_by=answered_by(ep.vlm), metrics=metrics,
        nested=[(k, json.dumps(v, indent=1, default=json_default)) for k, v in nested], extra=extra,
        steps=[step_view(out, s) for s in ep.steps],
        files=[n for n in ("episode.json", "commands.json") if (out / n).is_file()])
    path = out / "report.html"
    path.write_text(page, encoding="utf-8")
    return path

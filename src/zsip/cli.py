"""The ``zsip`` command: a thin layer over the library (every command calls one library function)."""

from __future__ import annotations

import sys
from pathlib import Path

import typer

from zsip.errors import ZsipError

app = typer.Typer(add_completion=False, no_args_is_help=True,
                  help="Zero-Shot Interactive Perception on a simulated Franka Panda.")


def _echo_written(headline: str, paths: list[Path]) -> None:
    """Say what a command wrote: the headline, then one indented line per file."""
    typer.echo(headline)
    for path in paths:
        typer.echo(f"  {path}")


@app.command("tasks")
def tasks_cmd() -> None:
    """List the benchmark tasks: id, category, query."""
    from zsip.tasks import registry

    for tid, cls in registry().items():
        typer.echo(f"{tid}\t{cls.category}\t{cls.query}")


@app.command("render")
def render_cmd(
    task: str = typer.Argument(..., help="task id, e.g. task1 (see `zsip tasks`)"),
    out: Path = typer.Option(..., "--out", help="folder to write the images and scene.json into"),
    seed: int = typer.Option(0, "--seed", help="scene variation (a non-negative integer)"),
) -> None:
    """Render a task's initial scene: cam1 RGB, depth, segmentation, cam2 RGB and scene.json."""
    from zsip.tasks import build_scene
    from zsip.tasks.snapshot import write_snapshot

    scene = build_scene(task, seed)
    written = write_snapshot(scene, out)
    _echo_written(f"{task} seed {seed}: wrote {len(written)} files to {out}", written)


@app.command("annotate")
def annotate_cmd(
    image: Path = typer.Argument(..., help="an RGB image (a `zsip render` cam1_rgb.png, or any photo)"),
    out: Path = typer.Option(..., "--out", help="the annotated PNG to write"),
    mask: Path = typer.Option(None, "--mask", help="PNG mask of the target (white = object)"),
    object_: str = typer.Option(None, "--object", help="describe the target instead, e.g. 'the black eraser'"),
    mode: str = typer.Option("push", "--mode", help="push | grasp | grid | cube"),
    camera: Path = typer.Option(None, "--camera", help="JSON with fx, fy, cx, cy (needed by grid/cube on photos)"),
    both_directions: bool = typer.Option(False, "--both-directions", help="offer each push line both ways"),
) -> None:
    """Enhanced Observation on any image: push lines, grasp keypoints, the marker grid or the observe cube."""
    from zsip.perception.enhanced import MODES, annotate
    from zsip.perception.sidecar import load_image_input, load_mask, save_overlay

    if mode not in MODES:
        raise ZsipError(f"unknown mode {mode!r}; modes: {', '.join(MODES)}")
    if mask is not None and object_ is not None:
        raise ZsipError("give either --mask or --object, not both")
    if mode in ("push", "grasp") and mask is None and object_ is None:
        raise ZsipError(f"--mode {mode} needs the target: --mask MASK.png or --object TEXT")
    src = load_image_input(image, camera)
    target = None
    label = None
    if mask is not None:
        target = load_mask(mask, src.rgb.shape)
    elif object_ is not None:
        seg = _segmenter_for(src)
        best = seg.segment(src.frame if src.frame is not None else src.rgb, object_)[0]
        target, label = best.mask, best.label
    if mode in ("grid", "cube") and src.camera is None:
        raise ZsipError(f"--mode {mode} needs the camera intrinsics: pass --camera CAMERA.json (fx, fy, cx, cy), "
                        "or annotate a `zsip render` folder's cam1_rgb.png")
    try:
        eo = annotate(src.rgb, mode, mask=target, camera=src.camera, depth=src.depth,
                      both_directions=both_directions)
    except ValueError as exc:
        raise ZsipError(str(exc)) from exc
    out.parent.mkdir(parents=True, exist_ok=True)
    save_overlay(out, eo.image)  # OUT.png and OUT.labels.json, the labels it drew
    what = f" on {label}" if label else ""
    typer.echo(f"{mode}{what}: {', '.join(eo.options()) or 'grid drawn'} -> {out}")


def _segmenter_for(src):
    """The simulator segmenter for a `zsip render` image, Grounded-SAM for anything else."""
    if src.frame is not None:
        from zsip.perception.segment import ObjectInfo, SimSegmenter

        infos = {n: ObjectInfo(n, (n.replace("_", " "), *[p.strip() for p in o["description"].split(",")]),
                               o.get("colour")) for n, o in src.objects.items()}
        return SimSegmenter(infos)
    from zsip.perception.grounded_sam import GroundedSAMSegmenter

    return GroundedSAMSegmenter()




@app.command("run")
def run_cmd(
    task: str = typer.Argument(..., help="task id, e.g. task1 (see `zsip tasks`)"),
    out: Path = typer.Option(..., "--out", help="episode folder: episode.json, images/, report.html, cam1.gif"),
    method: str = typer.Option("zsip", "--method", help="zsip, zsip-observe, zsip-push, zsip-grasp, passive, expert"),
    vlm: str = typer.Option("oracle", "--vlm", help="oracle, openai:MODEL, openai-compatible:MODEL@URL, "
                            "anthropic:MODEL, gemini:MODEL, hf:PATH, replay:FILE, files:DIR (a reader answers "
                            "request folders), human or human:PORT (a person answers on a local page)"),
    oracle_noise: float = typer.Option(0.0, "--oracle-noise", help="probability the oracle picks a wrong option"),
    seed: int = typer.Option(0, "--seed", help="scene variation (a non-negative integer)"),
    max_steps: int = typer.Option(5, "--max-steps", help="iterations before giving up"),
    judge: str | None = typer.Option(None, "--judge", help="a model judge beside the rule grader (any VLM string, "
                                     "sent text only); its verdict decides, both are recorded"),
) -> None:
    """Run one episode and write DIR/episode.json, every image, prompt and reply, and DIR/report.html."""
    from zsip.baselines.methods import get_method

    get_method(method)
    if max_steps < 1:
        raise ZsipError(f"--max-steps must be at least 1, got {max_steps}")
    episode, folder = _run_episode(task, seed, out, method, vlm, oracle_noise, max_steps, judge)
    m = episode.metrics
    typer.echo(f"{task} seed {seed} [{method}, vlm {episode.vlm}]: {episode.status}, success={episode.success}, "
               f"answer={episode.answer!r} (expected {episode.expected!r})")
    typer.echo(f"  verdict {episode.verdict} by {episode.grader}: {episode.verdict_reason}")
    pe = f"{m['pe_m']:.3f} m" if m.get("pe_m") is not None else "n/a"
    typer.echo(f"  TL {m['tl_m']:.2f} m, PE {pe}, oracle hit {m['oracle_hit']}, {m['n_steps']} steps, "
               f"{m['vlm_calls']} VLM calls, {m['wall_s']:.1f} s")
    typer.echo(f"  wrote {folder / 'episode.json'} and {folder / 'report.html'}")


def _run_episode(task, seed, out, method, vlm, oracle_noise, max_steps, judge=None):
    from zsip.eval.episode import EpisodeConfig, run_episode

    episode = run_episode(task, seed, out, EpisodeConfig(method=method, vlm=vlm, oracle_noise=oracle_noise,
                                                         max_steps=max_steps, judge=judge))
    return episode, Path(out)


@app.command("judge")
def judge_cmd(
    task: str = typer.Argument(..., help="task id, e.g. task1 (see `zsip tasks`)"),
    answer: str = typer.Argument(..., help="the answer to grade, e.g. \"a box of paper clips\""),
    seed: int = typer.Option(0, "--seed", help="the scene variation (the word printed, the language, ...)"),
    as_json: bool = typer.Option(False, "--json", help="print the verdict as one JSON object"),
    judge: str | None = typer.Option(None, "--judge", help="a model judge beside the rule grader (any VLM string)"),
) -> None:
    """The grader's verdict on one answer: correct, wrong or ambiguous, with the reason (no episode runs)."""
    import json

    from zsip.agent.judge import judge_answer, make_judge

    judged = judge_answer(task, answer, seed, make_judge(judge) if judge else None)
    v = judged.verdict
    if as_json:
        typer.echo(json.dumps({"task": task, "seed": seed, "answer": answer, "verdict": v.verdict, "grader": v.grader,
                               "reason": v.reason, "verdicts": judged.verdicts, "judge_error": judged.judge_error}))
        return
    typer.echo(f"{v.verdict}: {v.reason} (grader {v.grader})")
    for name, other in judged.verdicts.items():
        if other["grader"] != v.grader:
            typer.echo(f"  {name}: {other['verdict']}: {other['reason']}")
    if judged.judge_error:
        typer.echo(f"  the model judge failed ({judged.judge_error}); the rules decided")


@app.command("bench")
def bench_cmd(
    out: Path = typer.Option(..., "--out", help="sweep folder: results.jsonl, summary.md/.csv, plots, episodes/"),
    tasks: str = typer.Option("all", "--tasks", help="comma-separated task ids, or all"),
    methods: str = typer.Option("zsip", "--methods", help="comma-separated: zsip, zsip-observe, zsip-push, "
                                "zsip-grasp, passive, expert"),
    vlm: str = typer.Option("oracle", "--vlm", help="comma-separated VLM strings (files:DIR and human: the human "
                            "baseline; human runs one episode at a time)"),
    trials: int = typer.Option(10, "--trials", help="seeds per task and method"),
    workers: int = typer.Option(0, "--workers", help="parallel episodes (0: one per CPU)"),
    executor: str = typer.Option("process", "--executor", help="process | ray"),
    ray_address: str = typer.Option(None, "--ray-address", help="--executor ray on a cluster: the head's HOST:PORT "
                                    "(default: RAY_ADDRESS; neither: a Ray on this machine with --workers CPUs)"),
    max_steps: int = typer.Option(5, "--max-steps"),
    oracle_noise: float = typer.Option(0.0, "--oracle-noise"),
    judge: str | None = typer.Option(None, "--judge", help="a model judge beside the rule grader (any VLM string)"),
    no_episodes: bool = typer.Option(False, "--no-episodes", help="do not keep each episode's folder"),
) -> None:
    """Sweep tasks x methods x VLMs x trials; results appended as episodes end, a rerun resumes."""
    import os

    from tqdm import tqdm

    from zsip.eval.bench import BenchConfig, run_bench
    from zsip.eval.summary import write_summary
    from zsip.tasks import registry

    task_list = list(registry()) if tasks == "all" else [t.strip() for t in tasks.split(",") if t.strip()]
    cfg = BenchConfig(task_list, [m.strip() for m in methods.split(",") if m.strip()],
                      [v.strip() for v in vlm.split(",") if v.strip()], trials=trials,
                      workers=workers or max(1, os.cpu_count() or 1), executor=executor, max_steps=max_steps,
                      oracle_noise=oracle_noise, judge=judge, save_episodes=not no_episodes, ray_address=ray_address)
    bar = None
    won = {"ok": 0, "n": 0}

    def progress(row, done, total):
        nonlocal bar
        if bar is None:
            bar = tqdm(total=total, initial=done - 1, unit="episode", dynamic_ncols=True)
        won["n"] += 1
        won["ok"] += bool(row.get("success"))
        bar.update(1)
        bar.set_postfix_str(f"SR {won['ok'] / won['n']:.2f} | {row['task']} {row['method']} "
                            f"{'ok' if row.get('success') else row.get('status')}")

    rows = run_bench(cfg, out, progress)
    if bar is not None:
        bar.close()
    written = write_summary(rows, out)
    typer.echo(f"{len(rows)} episodes in {out / 'results.jsonl'}")
    typer.echo((out / "summary.md").read_text())
    typer.echo("wrote " + ", ".join(str(p) for p in written))


@app.command("report")
def report_cmd(folder: Path = typer.Argument(..., help="a `zsip bench` folder")) -> None:
    """Rebuild a sweep's summary.md, summary.csv, plot and index.html (linking every episode's report)."""
    from zsip.eval.bench import read_results
    from zsip.eval.summary import write_summary

    rows = read_results(folder / "results.jsonl")
    if not rows:
        raise ZsipError(f"no results in {folder / 'results.jsonl'}; run `zsip bench --out {folder}` first")
    _echo_written(f"{len(rows)} episodes; open {(folder / 'index.html').resolve()}", write_summary(rows, folder))


@app.command("demo")
def demo_cmd(
    out: Path = typer.Option(Path("runs/demo"), "--out", help="episode folder"),
    task: str = typer.Option("task1", "--task", help="task id"),
    vlm: str = typer.Option("oracle", "--vlm", help="the VLM (default: the simulator's oracle)"),
) -> None:
    """The quick start: one ZS-IP episode with the default VLM; prints where the report is."""
    episode, folder = _run_episode(task, 0, out, "zsip", vlm, 0.0, 5)
    typer.echo(f"{task}: {episode.query} -> {episode.answer!r} ({'success' if episode.success else episode.status}, "
               f"{episode.metrics['n_steps']} steps, VLM {episode.vlm})")
    typer.echo(f"report: {(folder / 'report.html').resolve()}")


def main() -> None:
    """Entry point: library errors and file-system errors become one plain line, not a traceback."""
    try:
        app()
    except ZsipError as exc:
        typer.echo(f"error: {exc}", err=True)
        sys.exit(2)
    except OSError as exc:
        where = f" ({exc.filename})" if getattr(exc, "filename", None) else ""
        typer.echo(f"error: {exc.strerror or exc}{where}", err=True)
        sys.exit(2)


if __name__ == "__main__":
    main()

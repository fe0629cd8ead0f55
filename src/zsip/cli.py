"""The ``zsip`` command: a thin layer over the library (every command calls one library function)."""

from __future__ import annotations

import sys
from pathlib import Path

import typer

from zsip.errors import ZsipError

app = typer.Typer(add_completion=False, no_args_is_help=True,
                  help="Zero-Shot Interactive Perception on a simulated Franka Panda.")

#: every registered method, for the help texts (kept here so that --help needs no import of the baselines;
#: tests/baselines/test_methods.py checks it names every method registered)
METHOD_NAMES = ("zsip, zsip-observe, zsip-push, zsip-grasp, zsip-incontext, zsip-raig, moka, moka-zero-shot, pivot, "
                "pivot-active, pivot-all, passive, expert")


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
    clutter: int | None = typer.Option(None, "--clutter", min=0, help="the most desk distractors in a scene "
                                       "(pencil, stapler, mug, ...; default 5: two to five; 0: the task's objects alone)"),
) -> None:
    """Render a task's initial scene: cam1 RGB, depth, segmentation, cam2 RGB, objects.png (every object alone,
    zoomed: a contact sheet to check that each looks like what it is) and scene.json."""
    from zsip.tasks import build_scene
    from zsip.tasks.snapshot import write_snapshot

    scene = build_scene(task, seed, clutter=clutter)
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
    method: str = typer.Option("zsip", "--method", help=METHOD_NAMES),
    vlm: str = typer.Option("oracle", "--vlm", help="oracle, openai:MODEL, openai-compatible:MODEL@URL, "
                            "anthropic:MODEL, gemini:MODEL, hf:PATH, replay:FILE, files:DIR (a reader answers "
                            "request folders), human or human:PORT (a person answers on a local page)"),
    oracle_noise: float = typer.Option(0.0, "--oracle-noise", help="probability the oracle picks a wrong option"),
    seed: int = typer.Option(0, "--seed", help="scene variation (a non-negative integer)"),
    max_steps: int = typer.Option(5, "--max-steps", help="iterations before giving up"),
    judge: str | None = typer.Option(None, "--judge", help="a model judge beside the rule grader (any VLM string, "
                                     "sent text only); its verdict decides, both are recorded"),
    clutter: int | None = typer.Option(None, "--clutter", min=0, help="the most desk distractors in a scene "
                                       "(pencil, stapler, mug, ...; default 5: two to five; 0: the task's objects alone)"),
    oracle_latency: float = typer.Option(0.0, "--oracle-latency", min=0.0, help="seconds the oracle waits "
                                         "before each reply, using no CPU (a slow model)"),
    oracle_jitter: float = typer.Option(0.0, "--oracle-jitter", min=0.0, help="... drawn uniformly within "
                                        "this many seconds of --oracle-latency"),
    cache: Path | None = typer.Option(None, "--cache", help="answer requests asked before from this response "
                                      "cache (a folder or a .jsonl file) and add new ones to it (default: none)"),
) -> None:
    """Run one episode and write DIR/episode.json, every image, prompt and reply, and DIR/report.html."""
    from zsip.baselines.methods import get_method

    get_method(method)
    if max_steps < 1:
        raise ZsipError(f"--max-steps must be at least 1, got {max_steps}")
    episode, folder = _run_episode(task, seed, out, method, vlm, oracle_noise, max_steps, judge, clutter,
                                   oracle_latency=oracle_latency, oracle_jitter=oracle_jitter, cache=cache)
    m = episode.metrics
    typer.echo(f"{task} seed {seed} [{method}, vlm {episode.vlm}]: {episode.status}, success={episode.success}, "
               f"answer={episode.answer!r} (expected {episode.expected!r})")
    typer.echo(f"  verdict {episode.verdict} by {episode.grader}: {episode.verdict_reason}")
    pe = f"{m['pe_m']:.3f} m" if m.get("pe_m") is not None else "n/a"
    typer.echo(f"  TL {m['tl_m']:.2f} m, PE {pe}, oracle hit {m['oracle_hit']}, {m['n_steps']} steps, "
               f"{m['vlm_calls']} VLM calls, {m['wall_s']:.1f} s")
    typer.echo(f"  wrote {folder / 'episode.json'} and {folder / 'report.html'}")


def _run_episode(task, seed, out, method, vlm, oracle_noise, max_steps, judge=None, clutter=None, **more):
    from zsip.eval.episode import EpisodeConfig, run_episode

    episode = run_episode(task, seed, out, EpisodeConfig(method=method, vlm=vlm, oracle_noise=oracle_noise,
                                                         max_steps=max_steps, judge=judge, clutter=clutter, **more))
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
    methods: str = typer.Option("zsip", "--methods", help=f"comma-separated: {METHOD_NAMES}"),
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
    clutter: int | None = typer.Option(None, "--clutter", min=0, help="the most desk distractors in a scene "
                                       "(pencil, stapler, mug, ...; default 5: two to five; 0: the task's objects alone)"),
    in_flight: int = typer.Option(0, "--in-flight", min=0, help="episodes at once over the sweep, on threads of "
                                  "the --workers processes (0: enough to keep the CPUs busy for the model's "
                                  "measured latency)"),
    oracle_latency: float = typer.Option(0.0, "--oracle-latency", min=0.0, help="seconds the oracle waits "
                                         "before each reply, using no CPU (a slow model, for throughput)"),
    oracle_jitter: float = typer.Option(0.0, "--oracle-jitter", min=0.0, help="... drawn uniformly within "
                                        "this many seconds of --oracle-latency"),
    no_cache: bool = typer.Option(False, "--no-cache", help="ask the model every time (default: the response "
                                  "cache in OUT/vlm-cache/ answers a request asked before)"),
    rpm: float | None = typer.Option(None, "--rpm", min=0.0, help="requests/min for each provider and key, "
                                     "shared by all workers and sweeps on this machine (default: the provider's "
                                     "published limit; --rpm or --tpm replaces both, the other then unlimited)"),
    tpm: float | None = typer.Option(None, "--tpm", min=0.0, help="tokens/min, likewise (0: no limit)"),
) -> None:
    """Sweep tasks x methods x VLMs x trials; results appended as episodes end, a rerun resumes."""
    import os
    import threading

    from tqdm import tqdm

    from zsip.eval.bench import BenchConfig, run_bench
    from zsip.eval.inflight import SweepMonitor
    from zsip.eval.summary import write_summary
    from zsip.tasks import registry

    task_list = list(registry()) if tasks == "all" else [t.strip() for t in tasks.split(",") if t.strip()]
    cfg = BenchConfig(task_list, [m.strip() for m in methods.split(",") if m.strip()],
                      [v.strip() for v in vlm.split(",") if v.strip()], trials=trials,
                      workers=workers or max(1, os.cpu_count() or 1), executor=executor, max_steps=max_steps,
                      oracle_noise=oracle_noise, judge=judge, save_episodes=not no_episodes, ray_address=ray_address,
                      clutter=clutter, in_flight=in_flight, cache=not no_cache, oracle_latency=oracle_latency,
                      oracle_jitter=oracle_jitter, rpm=rpm, tpm=tpm)
    bar = None
    monitor = SweepMonitor()  # in flight, calls/min, tokens/min, rate-limit waits, cache hits, SR, cost
    shown = threading.Lock()
    last = [""]
    stop = threading.Event()

    def show(row=None) -> None:
        """The bar, once the sweep knows its size; refreshed as episodes end and every 2 s between
        (a slow model's first episode ends minutes in: the bar shows the episodes in flight before that)."""
        nonlocal bar
        with shown:
            if bar is None:
                if not monitor.total or (row is None and monitor.total == monitor.resumed):
                    return
                bar = tqdm(total=monitor.total, initial=monitor.resumed, unit="episode", dynamic_ncols=True)
            if row is not None:
                bar.update(1)
                last[0] = f" | {row['task']} {row['method']} {'ok' if row.get('success') else row.get('status')}"
            bar.set_postfix_str(monitor.postfix() + last[0])

    def tick() -> None:
        while not stop.wait(2.0):
            show()

    threading.Thread(target=tick, name="zsip-progress", daemon=True).start()
    try:
        rows = run_bench(cfg, out, lambda row, done, total: show(row), monitor)
    finally:
        stop.set()
        with shown:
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


# ----------------------------------------------------------------- the real lab: ask, calibrate
def _confirm(yes: bool):
    """The first motion's question on the terminal, or none with --yes."""
    if yes:
        return None
    return lambda message: typer.confirm(message, default=False)


@app.command("ask")
def ask_cmd(
    question: str = typer.Argument(..., help="a free-form question about the table, e.g. \"What is under the red cup?\""),
    out: Path = typer.Option(..., "--out", help="episode folder: episode.json, commands.json, images/, report.html"),
    robot: str = typer.Option("sim", "--robot", help="sim, franka:IP, or franka (the IP from --lab)"),
    scene: str = typer.Option(None, "--scene", help="a task's scene (e.g. task3): with --robot sim, or a --dry-run"),
    seed: int = typer.Option(0, "--seed", help="the scene's variation"),
    camera: str = typer.Option(None, "--camera", help="the wrist camera: realsense:SERIAL (default: lab.yaml's)"),
    cam2: str = typer.Option(None, "--cam2", help="the fixed camera: realsense:SERIAL (default: lab.yaml's)"),
    lab: Path = typer.Option(None, "--lab", help="lab.yaml: robot IP, camera serials, calibration files, limits"),
    vlm: str = typer.Option("oracle", "--vlm", help="any VLM string (the oracle needs --scene)"),
    method: str = typer.Option("zsip", "--method", help="zsip, zsip-push, zsip-grasp, zsip-observe, ..."),
    segmenter: str = typer.Option("auto", "--segmenter", help="auto (sim for simulated frames, else grounded-sam), "
                                  "sim, grounded-sam"),
    max_steps: int = typer.Option(5, "--max-steps"),
    dry_run: bool = typer.Option(False, "--dry-run", help="plan, check and translate every command, run it in the "
                                 "twin only: nothing real moves"),
    yes: bool = typer.Option(False, "--yes", help="do not ask before the first motion"),
) -> None:
    """The loop on a free-form question, on a simulated scene or a real table (no task file, no success judging)."""
    from zsip.eval.ask import AskConfig, run_ask

    if max_steps < 1:
        raise ZsipError(f"--max-steps must be at least 1, got {max_steps}")
    cfg = AskConfig(robot=robot, scene=scene, seed=seed, camera=camera, cam2=cam2, lab=lab, vlm=vlm, method=method,
                    segmenter=segmenter, max_steps=max_steps, dry_run=dry_run, confirm=_confirm(yes))
    try:
        ep = run_ask(question, out, cfg)
    except KeyboardInterrupt:
        typer.echo(f"stopped by Ctrl-C: the robot was stopped; what ran is in {out / 'episode.json'}", err=True)
        raise typer.Exit(130) from None
    m = ep.metrics
    typer.echo(f"{ep.query} -> {ep.answer!r} ({ep.status}, {m['n_steps']} steps, VLM {ep.vlm}, robot "
               f"{m['rig'].get('robot')}{' dry run' if m['rig'].get('dry_run') else ''})")
    if m.get("error"):
        typer.echo(f"  error: {m['error']}")
    typer.echo(f"  TL {m['tl_m']:.2f} m, {m['vlm_calls']} VLM calls, {m['wall_s']:.1f} s; wrote {out / 'episode.json'} "
               f"and {out / 'report.html'}")


calibrate_app = typer.Typer(no_args_is_help=True, help="Lab calibration with the table's ArUco marker.")
app.add_typer(calibrate_app, name="calibrate")


def _lab_marker(lab: Path | None, size: float | None, marker_id: int | None):
    from zsip.lab.config import load_lab_config
    from zsip.sim.world import MARKER_ID, MARKER_SIZE

    cfg = load_lab_config(lab) if lab is not None else None
    return (cfg, size or (cfg.marker.size_m if cfg else MARKER_SIZE),
            marker_id if marker_id is not None else (cfg.marker.id if cfg else MARKER_ID))


def _calib_path(cfg, given: Path | None, key: str) -> Path:
    if given is not None:
        return given
    p = cfg.path(getattr(cfg.calibration, key)) if cfg is not None else None
    if p is None:
        raise ZsipError(f"which {key.replace('_', '-')} calibration? give --{key.replace('_', '-')} FILE "
                        f"or calibration.{key} in --lab lab.yaml")
    return p


_ROBOT_HELP = "sim, franka:IP, or franka (the IP from --lab)"


@calibrate_app.command("hand-eye")
def calibrate_hand_eye_cmd(
    out: Path = typer.Option(None, "--out", help="the YAML to write (default: calibration.hand_eye of --lab, "
                             "else calib/hand_eye.yaml)"),
    robot: str = typer.Option("sim", "--robot", help=_ROBOT_HELP),
    camera: str = typer.Option(None, "--camera", help="the wrist camera: realsense:SERIAL (default: lab.yaml's)"),
    lab: Path = typer.Option(None, "--lab", help="lab.yaml"),
    poses: int = typer.Option(12, "--poses", help="robot poses to see the marker from"),
    method: str = typer.Option("park", "--method", help="OpenCV's first estimate: park, tsai, horaud, andreff, "
                               "daniilidis (then refined on the corners)"),
    marker_size: float = typer.Option(None, "--marker-size", help="the marker's black square (m; default lab.yaml's)"),
    marker_id: int = typer.Option(None, "--marker-id"),
    seed: int = typer.Option(0, "--seed", help="which poses around the marker"),
    dry_run: bool = typer.Option(False, "--dry-run", help="with --robot franka: run in the twin only"),
    yes: bool = typer.Option(False, "--yes", help="do not ask before the first motion"),
) -> None:
    """The wrist camera sees the marker from N robot poses; writes T_tcp_cam, the marker's pose and the residual."""
    import numpy as np

    from zsip.lab import calibrate as cal
    from zsip.lab.rig import build_rig
    from zsip.perception.calibration import pose_error, save_calibration

    cfg, size, mid = _lab_marker(lab, marker_size, marker_id)
    out = out or (cfg.path(cfg.calibration.hand_eye) if cfg and cfg.calibration.hand_eye else Path("calib/hand_eye.yaml"))
    rig = build_rig(robot, camera=camera, lab=cfg, dry_run=dry_run, confirm=_confirm(yes), calibrations=())
    try:
        result, _ = cal.hand_eye(rig.robot, rig.camera, size, mid, n=poses, seed=seed, method=method,
                                 progress=typer.echo)
        save_calibration(out, result)
        typer.echo(cal.describe_hand_eye(result))
        world = getattr(rig.robot, "world", None) or getattr(getattr(rig.robot, "backend", None), "world", None)
        if world is not None and rig.info.get("cameras") in ("simulator", "twin"):  # the simulator knows the truth
            truth = np.linalg.inv(rig.robot.tcp_pose()) @ world.camera_info("cam1").T_base_cam
            mm, deg = pose_error(result.T_tcp_cam, truth)
            typer.echo(f"  against the simulator's mount: {mm:.2f} mm, {deg:.3f} deg")
        typer.echo(f"wrote {out}")
    finally:
        rig.close()


@calibrate_app.command("cam2")
def calibrate_cam2_cmd(
    out: Path = typer.Option(None, "--out", help="the YAML to write (default: calibration.cam2 of --lab, "
                             "else calib/cam2.yaml)"),
    hand_eye: Path = typer.Option(None, "--hand-eye", help="the hand-eye calibration (default: lab.yaml's)"),
    robot: str = typer.Option("sim", "--robot", help=_ROBOT_HELP),
    camera: str = typer.Option(None, "--camera", help="the wrist camera: realsense:SERIAL"),
    cam2: str = typer.Option(None, "--cam2", help="the fixed camera: realsense:SERIAL"),
    lab: Path = typer.Option(None, "--lab", help="lab.yaml"),
    marker_size: float = typer.Option(None, "--marker-size"),
    marker_id: int = typer.Option(None, "--marker-id"),
    shots: int = typer.Option(5, "--shots", help="cam2 images averaged"),
    dry_run: bool = typer.Option(False, "--dry-run"),
) -> None:
    """cam2's pose from the marker, located by the wrist camera (hand-eye) and seen by cam2."""
    from zsip.lab import calibrate as cal
    from zsip.lab.rig import build_rig
    from zsip.perception.calibration import load_calibration, pose_error, save_calibration

    cfg, size, mid = _lab_marker(lab, marker_size, marker_id)
    he = load_calibration(_calib_path(cfg, hand_eye, "hand_eye"), "hand_eye")
    out = out or (cfg.path(cfg.calibration.cam2) if cfg and cfg.calibration.cam2 else Path("calib/cam2.yaml"))
    rig = build_rig(robot, camera=camera, cam2=cam2, lab=cfg, dry_run=dry_run, calibrations=("hand_eye",))
    try:
        if rig.cam2 is None:
            raise ZsipError("no cam2: give --cam2 realsense:SERIAL or cameras.cam2 in lab.yaml")
        result = cal.cam2(rig.robot, rig.camera, rig.cam2, he["T_tcp_cam"], size, mid, shots)
        save_calibration(out, result)
        p = result.T_base_cam[:3, 3]
        typer.echo(f"cam2 at ({p[0]:.3f}, {p[1]:.3f}, {p[2]:.3f}) m; residual {result.reprojection_px:.2f} px RMS over "
                   f"{result.n_views} images")
        if rig.info.get("cameras") in ("simulator", "twin"):
            mm, deg = pose_error(result.T_base_cam, rig.cam2.capture().camera.T_base_cam)
            typer.echo(f"  against the simulator's cam2: {mm:.1f} mm, {deg:.2f} deg")
        typer.echo(f"wrote {out}")
    finally:
        rig.close()


@calibrate_app.command("check")
def calibrate_check_cmd(
    which: str = typer.Option("wrist", "--which", help="wrist or cam2"),
    hand_eye: Path = typer.Option(None, "--hand-eye", help="the hand-eye calibration (default: lab.yaml's)"),
    cam2_calibration: Path = typer.Option(None, "--cam2-calibration", help="cam2's (default: lab.yaml's)"),
    robot: str = typer.Option("sim", "--robot", help=_ROBOT_HELP),
    camera: str = typer.Option(None, "--camera", help="the wrist camera: realsense:SERIAL"),
    cam2: str = typer.Option(None, "--cam2", help="the fixed camera: realsense:SERIAL"),
    lab: Path = typer.Option(None, "--lab", help="lab.yaml"),
    poses: int = typer.Option(3, "--poses", help="wrist: new poses to check from, besides the current one"),
    marker_size: float = typer.Option(None, "--marker-size"),
    marker_id: int = typer.Option(None, "--marker-id"),
    dry_run: bool = typer.Option(False, "--dry-run"),
    yes: bool = typer.Option(False, "--yes", help="do not ask before the first motion"),
) -> None:
    """Project the marker's corners with the calibration and report the pixel error against the image."""
    import numpy as np

    from zsip.lab import calibrate as cal
    from zsip.lab.rig import build_rig
    from zsip.perception.calibration import load_calibration

    if which not in ("wrist", "cam2"):
        raise ZsipError(f"--which must be wrist or cam2, got {which!r}")
    cfg, size, mid = _lab_marker(lab, marker_size, marker_id)
    he = load_calibration(_calib_path(cfg, hand_eye, "hand_eye"), "hand_eye")
    kw = {"T_tcp_cam": he["T_tcp_cam"]}
    if which == "cam2":
        kw = {"T_base_cam": load_calibration(_calib_path(cfg, cam2_calibration, "cam2"), "fixed_camera")["T_base_cam"]}
    rig = build_rig(robot, camera=camera, cam2=cam2, lab=cfg, dry_run=dry_run, confirm=_confirm(yes),
                    calibrations=("hand_eye",))
    try:
        cam = rig.camera if which == "wrist" else rig.cam2
        if cam is None:
            raise ZsipError("no cam2: give --cam2 realsense:SERIAL or cameras.cam2 in lab.yaml")
        results = cal.check(rig.robot, cam, he["T_base_marker"], size, mid, poses=poses if which == "wrist" else 0,
                            **kw)
        for k, r in enumerate(results):
            typer.echo(f"view {k}: mean {r.mean_px:.2f} px, max {r.max_px:.2f} px")
        worst = max(r.max_px for r in results)
        typer.echo(f"{which}: {len(results)} views, mean {np.mean([r.mean_px for r in results]):.2f} px, "
                   f"worst corner {worst:.2f} px")
    finally:
        rig.close()


@calibrate_app.command("example-config")
def calibrate_example_cmd(out: Path = typer.Argument(Path("lab.yaml"), help="where to write it")) -> None:
    """Write a lab.yaml with every field and its default, commented."""
    from zsip.lab.config import write_example

    typer.echo(f"wrote {write_example(out)}")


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

"""Legibility of every overlay's labels: OCR read rate and overlaps, over all tasks x seeds (issue 12).

For each task and seed, the initial cam1 image is annotated in every overlay
mode — ZS-IP push lines, grasp keypoints, the table grid, the observe cube,
MOKA's tiles with keypoints, PIVOT's arrows (a spread first round and a tight
third round), PIVOT's points on the target and on the table — for every
object the task's expert moves (or the goal's occluder). Each overlay's
recorded labels are then checked:

* read — ``rapidocr-onnxruntime`` (recognition only) reads the text inside
  each label's recorded box (3 px margin, upscaled 2x); target >= 95 %;
* overlaps — pairs of label boxes that overlap (target 0); labels on a mark
  (dot, ring, arrow head) and labels across the target's outline (target 0);
* left out — labels not drawn for want of room (grid and cube vertices may
  be; a tile's name only when its tile and the tile's margins are full).

Prints a table per overlay and the misreads; exits 0. ``--out DIR`` saves
each task's first-seed images with their ``.labels.json`` for viewing.

    MUJOCO_GL=egl python benchmarks/bench_legibility.py [--seeds 10] [--tasks all] [--out DIR]
"""

from __future__ import annotations

import argparse
import collections
import time
from pathlib import Path

import numpy as np

import zsip  # noqa: F401  (chooses the OpenGL back end before MuJoCo loads)
from zsip.baselines import moka, pivot
from zsip.perception.enhanced import annotate
from zsip.perception.geometry import mask_depth, metres_to_pixels
from zsip.perception.legibility import layout_problems, ocr_engine, outline_raster, overlapping_pairs, read_labels
from zsip.perception.overlay import labels_of
from zsip.perception.sidecar import save_overlay
from zsip.tasks import build_scene, registry

OVERLAYS = ("push", "grasp", "grid", "cube", "moka", "pivot_arrows_r1", "pivot_arrows_r3", "pivot_points_target",
            "pivot_points_table")


def targets(scene) -> list[str]:
    names = []
    for s in scene.annotation.steps:
        name = getattr(s, "object", None)
        if name and name not in names:
            names.append(name)
    if not names and scene.task.goal is not None:
        names = list(scene.task.goal.occluders or [])
    return names


def pivot_sets(frame, mask, rng) -> dict[str, np.ndarray]:
    """Candidates as PIVOT draws them: arrows round the target (round 1, then refitted twice), points."""
    from zsip.agent.policy import PolicyConfig

    cfg = PolicyConfig()
    h, w = frame.rgb.shape[:2]
    ys, xs = np.nonzero(mask)
    centroid = np.array([xs.mean(), ys.mean()])
    px_per_m = metres_to_pixels(1.0, mask_depth(centroid, frame.depth, mask), frame.camera)
    spread = np.sqrt(max(np.linalg.eigvalsh(np.cov(np.column_stack([xs, ys]), rowvar=False)).max(), 1.0))
    r = 2 * spread + cfg.clearance_m * px_per_m
    length = cfg.push_m * px_per_m + r
    n = pivot.PivotConfig().samples
    ang = rng.uniform(0, 2 * np.pi) + np.arange(n) * 2 * np.pi / n
    u = np.column_stack([np.cos(ang), np.sin(ang)])
    s = centroid - r * rng.uniform(0.8, 1.3, n)[:, None] * u
    r1 = np.hstack([s, s + length * rng.uniform(0.7, 1.4, n)[:, None] * u])
    cands = r1
    for _ in range(2):  # a model that keeps choosing neighbours: rounds 2 and 3 tighten
        mean, cov = pivot.refit(cands[:3], pivot.PivotConfig().floor_px)
        cands = pivot.sample(rng, mean, cov, n)
    out = {"pivot_arrows_r1": r1, "pivot_arrows_r3": cands}
    for c in out.values():
        c[:, 0::2] = np.clip(c[:, 0::2], 2, w - 3)
        c[:, 1::2] = np.clip(c[:, 1::2], 2, h - 3)
    pts = pivot.sample(rng, centroid, np.eye(2) * spread ** 2, n)
    mask_pts = np.column_stack([xs, ys]).astype(float)
    for i, p in enumerate(pts):
        x, y = int(round(np.clip(p[0], 0, w - 1))), int(round(np.clip(p[1], 0, h - 1)))
        if not mask[y, x]:
            pts[i] = mask_pts[np.argmin(((mask_pts - p) ** 2).sum(1))]
    out["pivot_points_target"] = pts
    table = pivot.sample(rng, np.array([w / 2, h / 2]), np.diag([(w / 4) ** 2, (h / 4) ** 2]), n)
    out["pivot_points_table"] = np.column_stack([np.clip(table[:, 0], 2, w - 3), np.clip(table[:, 1], 2, h - 3)])
    return out


def in_view(grid, vertices, shape) -> int:
    h, w = shape[:2]
    px = np.array([grid.to_pixel(gx, gy) for gx, gy in vertices])
    return int((np.isfinite(px).all(axis=1) & (px[:, 0] >= 0) & (px[:, 0] < w) & (px[:, 1] >= 0)
                & (px[:, 1] < h)).sum())


def overlays(scene, frame, rng):
    """(overlay name, image, target mask or None, labels it should draw) for every overlay of this scene."""
    names = [t for t in targets(scene) if frame.mask(t).sum() >= 12]
    try:
        from zsip.perception.obstacles import obstacle_mask
    except ImportError:  # pragma: no cover
        obstacle_mask = None
    first = frame.mask(names[0]) if names else None
    for mode in ("grid", "cube"):
        try:
            eo = annotate(frame.rgb, mode, mask=first if mode == "grid" else None, camera=frame.camera)
        except ValueError:
            continue
        verts = eo.grid.vertices() if mode == "grid" else eo.cube.vertices()
        yield mode, eo.image, first if mode == "grid" else None, in_view(eo.grid, verts, frame.rgb.shape)
    for name in names:
        mask = frame.mask(name)
        others = None
        if obstacle_mask is not None:
            try:
                others = obstacle_mask(frame, mask)
            except Exception:  # noqa: BLE001 (the obstacle model is another part's; the lines work without)
                others = None
        eo = annotate(frame.rgb, "push", mask=mask, camera=frame.camera, depth=frame.depth, obstacles=others)
        yield "push", eo.image, mask, 2 * len(eo.pushlines)
        kp = annotate(frame.rgb, "grasp", mask=mask)
        yield "grasp", kp.image, mask, len(kp.keypoints)
        yield "moka", moka.mark(frame.rgb, mask).image, mask, 25 + len(kp.keypoints)
        for key, cands in pivot_sets(frame, mask, rng).items():
            on = mask if key != "pivot_points_table" else None
            yield key, pivot.draw_candidates(frame.rgb, cands, on), on, len(cands)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--tasks", default="all")
    ap.add_argument("--out", type=Path, default=None, help="save each task's seed-0 overlays here")
    args = ap.parse_args()
    tasks = list(registry()) if args.tasks == "all" else args.tasks.split(",")
    engine = ocr_engine()
    stats = collections.defaultdict(lambda: collections.Counter())
    misreads = collections.defaultdict(list)
    t0 = time.perf_counter()
    for tid in tasks:
        for seed in range(args.seeds):
            scene = build_scene(tid, seed)
            frame = scene.world.render("cam1")
            rng = np.random.default_rng(seed)
            for k, (name, image, mask, expected) in enumerate(overlays(scene, frame, rng)):
                labels = labels_of(image) or []
                readings = read_labels(image, labels, engine)
                st = stats[name]
                st["images"] += 1
                st["labels"] += len(labels)
                st["left_out"] += expected - len(labels)
                st["read"] += sum(r.ok for r in readings)
                st["overlaps"] += overlapping_pairs(labels)
                problems = layout_problems(labels, outline_raster(mask) if mask is not None else None)
                st["on_mark"] += sum("mark" in p for p in problems)
                st["on_outline"] += sum("outline" in p for p in problems)
                st["leaders"] += sum(bool(lb.leader) for lb in labels)
                for r in readings:
                    if not r.ok:
                        misreads[name].append(f"{tid}/s{seed}: {r.text!r} read {r.read!r} ({r.score:.2f})")
                if args.out is not None and seed == 0:
                    args.out.mkdir(parents=True, exist_ok=True)
                    save_overlay(args.out / f"{tid}_s{seed}_{k:02d}_{name}.png", image)
            print(f"{tid} seed {seed} done ({time.perf_counter() - t0:.0f} s)", flush=True)
    print(f"\n{'overlay':22} {'images':>6} {'labels':>7} {'left out':>8} {'read %':>7} {'overlap':>8} "
          f"{'on mark':>8} {'on outl.':>8} {'leaders':>8}")
    total = collections.Counter()
    for name in OVERLAYS:
        st = stats.get(name)
        if not st:
            continue
        total.update(st)
        pct = 100.0 * st["read"] / max(st["labels"], 1)
        print(f"{name:22} {st['images']:6d} {st['labels']:7d} {st['left_out']:8d} {pct:7.1f} {st['overlaps']:8d} "
              f"{st['on_mark']:8d} {st['on_outline']:8d} {st['leaders']:8d}")
    pct = 100.0 * total["read"] / max(total["labels"], 1)
    print(f"{'all':22} {total['images']:6d} {total['labels']:7d} {total['left_out']:8d} {pct:7.1f} "
          f"{total['overlaps']:8d} {total['on_mark']:8d} {total['on_outline']:8d} {total['leaders']:8d}")
    for name in OVERLAYS:
        if misreads.get(name):
            print(f"\nmisread ({name}, {len(misreads[name])}): " + "; ".join(misreads[name][:12]))
    print(f"\n{time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()

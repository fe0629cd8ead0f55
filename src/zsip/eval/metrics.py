"""The paper's metrics (adapted from R2R-VLN), over episode rows.

* SR — success rate: the share of trials that gave a correct, conclusive answer.
* TL — trajectory length: mean end-effector travel (m) over all trials.
* TLS — TL over the successful trials only (None when there is none).
* PE — position error: mean distance (m) from where the last action ended to
  the task's annotated goal point, over the trials that acted.
* OSR — oracle success rate: the share of trials that stopped within ``OSR_MARGIN_M`` (0.1 m) of
  the goal point (``oracle_hit``).
* Disturbance — how far the objects the task's annotation does not act on
  moved (:func:`disturbance`): ``dist`` the mean over trials of their summed
  displacement, ``dist_max`` the largest single one (m).

A row is a dict with ``success`` and ``metrics`` (``tl_m``, ``pe_m``,
``oracle_hit``), as ``episode.json`` and ``results.jsonl`` hold them; a row
with an ``error`` (the episode crashed) counts as a failed trial with no
travel and no position.

:func:`episode_metrics` makes one episode's ``metrics`` dict, the same for
every method (the expert included).
"""

from __future__ import annotations

from collections.abc import Iterable
from statistics import mean
from typing import Any

import numpy as np

#: a trial whose last action ended within this distance (m) of the goal point is an oracle hit (OSR)
OSR_MARGIN_M = 0.1


def position_error(end_point, goal_point) -> float | None:
    """Distance (m) from where the last action ended to the goal point; None when nothing acted."""
    if end_point is None:
        return None
    return float(np.linalg.norm(np.subtract(end_point, goal_point)))


def disturbance(scene) -> dict[str, float]:
    """How far (xy, m) the objects the expert's annotation does not act on moved from the start to now.

    ``disturbance_sum_m`` sums over those objects, ``disturbance_max_m`` is the largest.
    """
    moved = scene.annotation.moved
    shifts = [float(np.linalg.norm(np.subtract(scene.world.object_pose(n).pos[:2], p.pos[:2])))
              for n, p in scene.initial_poses.items() if n not in moved]
    return {"disturbance_sum_m": round(float(sum(shifts)), 4), "disturbance_max_m": round(max(shifts, default=0.0), 4)}


def usage_metrics(usage=None, before=None) -> dict[str, Any]:
    """The model's usage in the episode (``UsageTotals`` now minus ``before``); zeros for a method without one."""
    if usage is None:
        return {"vlm_calls": 0, "input_tokens": 0, "output_tokens": 0, "image_tokens": 0, "cost_usd": 0.0,
                "vlm_latency_s": 0.0}
    b = before
    cost = None if usage.cost_usd is None else round(usage.cost_usd - ((b.cost_usd or 0.0) if b else 0.0), 6)
    return {
        "vlm_calls": usage.calls - (b.calls if b else 0),
        "input_tokens": usage.input_tokens - (b.input_tokens if b else 0),
        "output_tokens": usage.output_tokens - (b.output_tokens if b else 0),
        "image_tokens": usage.image_tokens - (b.image_tokens if b else 0),
        "cost_usd": cost,
        "vlm_latency_s": round(usage.latency_s - (b.latency_s if b else 0.0), 3),
    }


def episode_metrics(scene, outcome, *, path_length_m: float, wall_s: float, usage=None,
                    usage_before=None) -> dict[str, Any]:
    """One episode's metrics, for any method: the scene at its end and what the method's run returned.

    ``outcome`` has ``steps``, ``last_end_point`` and, optionally, ``error``
    and ``visibility`` (an :class:`~zsip.types.EpisodeOutcome` or the agent's
    result); ``path_length_m`` is the robot's TCP travel (TL); ``usage`` and
    ``usage_before`` the VLM's usage totals at the end and before the
    episode (None: no model). Keys: ``tl_m``, ``pe_m``, ``oracle_hit``
    (within :data:`OSR_MARGIN_M`), ``n_steps``, the usage keys, ``wall_s``,
    ``sim_s``, ``disturbance_sum_m``, ``disturbance_max_m``, ``visibility``,
    and ``error`` where the run reported one.
    """
    pe = position_error(outcome.last_end_point, scene.annotation.goal_point)
    metrics = {
        "tl_m": round(path_length_m, 4),
        "pe_m": None if pe is None else round(pe, 4),
        "oracle_hit": bool(pe is not None and pe <= OSR_MARGIN_M),
        "n_steps": len(outcome.steps),
        "images_sent": sum(getattr(s, "images_sent", 0) for s in outcome.steps),
        **usage_metrics(usage, usage_before),
        "wall_s": round(wall_s, 2),
        "sim_s": round(float(scene.world.data.time), 2),
        **disturbance(scene),
        "visibility": getattr(outcome, "visibility", None),
    }
    if getattr(outcome, "error", None):
        metrics["error"] = outcome.error
    return metrics


def summarise(rows: Iterable[dict]) -> dict:
    rows = list(rows)
    n = len(rows)
    if n == 0:
        return {"n": 0, "sr": None, "tl": None, "tls": None, "pe": None, "osr": None}
    ok = [r for r in rows if r.get("success")]
    tl = [float((r.get("metrics") or {}).get("tl_m") or 0.0) for r in rows]
    tls = [float((r.get("metrics") or {}).get("tl_m") or 0.0) for r in ok]
    pe = [float(r["metrics"]["pe_m"]) for r in rows if (r.get("metrics") or {}).get("pe_m") is not None]
    hits = [bool((r.get("metrics") or {}).get("oracle_hit")) for r in rows]
    dist = [float(r["metrics"]["disturbance_sum_m"]) for r in rows
            if (r.get("metrics") or {}).get("disturbance_sum_m") is not None]
    dist_max = [float(r["metrics"]["disturbance_max_m"]) for r in rows
                if (r.get("metrics") or {}).get("disturbance_max_m") is not None]
    return {
        "n": n,
        "sr": len(ok) / n,
        "tl": mean(tl),
        "tls": mean(tls) if tls else None,
        "pe": mean(pe) if pe else None,
        "osr": sum(hits) / n,
        "dist": mean(dist) if dist else None,  # mean over episodes of the summed displacement of non-targets (m)
        "dist_max": max(dist_max) if dist_max else None,  # the largest single non-target displacement (m)
    }

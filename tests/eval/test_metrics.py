"""The paper's metrics on hand-computed cases, and one episode's metrics on a real scene."""

import numpy as np
import pytest

from zsip.eval.metrics import OSR_MARGIN_M, episode_metrics, summarise
from zsip.tasks import build_scene
from zsip.types import EpisodeOutcome


def row(success, tl, pe, hit):
    return {"success": success, "metrics": {"tl_m": tl, "pe_m": pe, "oracle_hit": hit}}


def test_metrics_on_a_hand_computed_set():
    rows = [row(True, 1.0, 0.05, True), row(False, 2.0, 0.30, False), row(True, 3.0, 0.02, True),
            row(False, 0.0, None, False)]  # the last one never acted
    s = summarise(rows)
    assert s["n"] == 4
    assert s["sr"] == pytest.approx(0.5)
    assert s["tl"] == pytest.approx((1 + 2 + 3 + 0) / 4)
    assert s["tls"] == pytest.approx((1 + 3) / 2)
    assert s["pe"] == pytest.approx((0.05 + 0.30 + 0.02) / 3)
    assert s["osr"] == pytest.approx(0.5)


def test_no_success_and_no_rows():
    s = summarise([row(False, 1.5, 0.4, False), {"success": False, "error": "boom", "metrics": {}}])
    assert s["sr"] == 0 and s["tls"] is None and s["tl"] == pytest.approx(0.75) and s["pe"] == pytest.approx(0.4)
    assert summarise([])["sr"] is None


def test_episode_metrics_measure_position_error_osr_and_disturbance():
    scene = build_scene("task1", 0)
    goal = np.array(scene.annotation.goal_point)
    near = EpisodeOutcome("resolved", "x", [], tuple(goal + [OSR_MARGIN_M * 0.9, 0, 0]))
    m = episode_metrics(scene, near, path_length_m=1.23456, wall_s=2.0)
    assert m["pe_m"] == pytest.approx(OSR_MARGIN_M * 0.9, abs=1e-4) and m["oracle_hit"] and m["tl_m"] == 1.2346
    assert m["vlm_calls"] == 0 and m["n_steps"] == 0 and m["disturbance_sum_m"] == 0.0
    far = EpisodeOutcome("max_steps", None, [], tuple(goal + [0, OSR_MARGIN_M * 1.1, 0]), error="boom")
    m = episode_metrics(scene, far, path_length_m=0.0, wall_s=0.0)
    assert not m["oracle_hit"] and m["error"] == "boom"
    assert episode_metrics(scene, EpisodeOutcome("max_steps", None, [], None), path_length_m=0, wall_s=0)["pe_m"] is None
    # the box of paper clips is not what the expert acts on: moving it counts; moving the eraser does not
    w = scene.world
    box = np.array(w.object_pose("paperclip_box").pos)
    w.set_object_pose("paperclip_box", tuple(box + [0.03, 0.04, 0.0]))
    w.set_object_pose("eraser", (0.3, 0.3, 0.0))
    m = episode_metrics(scene, near, path_length_m=0.0, wall_s=0.0)
    assert m["disturbance_sum_m"] == pytest.approx(0.05, abs=1e-4) and m["disturbance_max_m"] == pytest.approx(0.05, abs=1e-4)
    scene.world.close()

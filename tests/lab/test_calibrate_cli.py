"""``zsip calibrate hand-eye | cam2 | check`` on the simulated lab (a real subprocess): the robot moves the wrist
camera around the marker, the files are written, and the check reports sub-pixel errors."""

import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("yaml")


def zsip(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "zsip.cli", *args], capture_output=True, text=True, timeout=600,
                          cwd=cwd)


def test_hand_eye_then_cam2_then_check_in_simulation(tmp_path):
    from zsip.perception.calibration import load_calibration

    he = tmp_path / "calib" / "hand_eye.yaml"
    run = zsip("calibrate", "hand-eye", "--robot", "sim", "--poses", "8", "--out", str(he))
    assert run.returncode == 0, run.stderr
    assert "marker seen" in run.stdout and "against the simulator's mount" in run.stdout
    mm, deg = _errors(run.stdout)
    assert mm < 3.0 and deg < 0.5
    data = load_calibration(he, "hand_eye")
    assert data["n_views"] >= 6 and np.isfinite(data["T_tcp_cam"]).all()

    c2 = tmp_path / "calib" / "cam2.yaml"
    run = zsip("calibrate", "cam2", "--robot", "sim", "--hand-eye", str(he), "--out", str(c2))
    assert run.returncode == 0, run.stderr
    assert load_calibration(c2, "fixed_camera")["T_base_cam"].shape == (4, 4)

    run = zsip("calibrate", "check", "--robot", "sim", "--hand-eye", str(he), "--poses", "2")
    assert run.returncode == 0, run.stderr
    worst = float(run.stdout.split("worst corner ")[1].split(" px")[0])
    assert worst < 1.5
    run = zsip("calibrate", "check", "--which", "cam2", "--robot", "sim", "--hand-eye", str(he),
               "--cam2-calibration", str(c2))
    assert run.returncode == 0, run.stderr
    assert float(run.stdout.split("worst corner ")[1].split(" px")[0]) < 2.0


def _errors(stdout: str) -> tuple[float, float]:
    tail = stdout.split("against the simulator's mount: ")[1]
    mm, rest = tail.split(" mm, ")
    return float(mm), float(rest.split(" deg")[0])


def test_example_config_and_a_missing_calibration(tmp_path):
    run = zsip("calibrate", "example-config", str(tmp_path / "lab.yaml"))
    assert run.returncode == 0 and (tmp_path / "lab.yaml").is_file()
    run = zsip("calibrate", "check", "--robot", "sim", "--lab", str(tmp_path / "lab.yaml"))
    assert run.returncode == 2 and "does not exist" in run.stderr and "zsip calibrate" in run.stderr

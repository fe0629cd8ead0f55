"""lab.yaml: validated with pydantic, every error names its field."""

import pytest

from zsip.lab.config import EXAMPLE, LabConfigError, load_lab_config, validate, write_example
from zsip.lab.rig import build_rig, parse_robot_spec

pytest.importorskip("yaml")


def test_the_example_file_loads_and_fills_the_limits(tmp_path):
    cfg = load_lab_config(write_example(tmp_path / "lab.yaml"))
    assert cfg.robot.ip == "172.16.0.2" and cfg.marker.size_m == 0.09
    assert cfg.limits.safety_limits().y == (-0.55, 0.55)
    assert cfg.limits.motion_limits().max_tcp_speed == 0.10
    assert cfg.path(cfg.calibration.hand_eye) == tmp_path / "calib" / "hand_eye.yaml"  # relative to the file
    assert "robot:" in EXAMPLE


def test_every_error_names_its_field():
    with pytest.raises(LabConfigError) as e:
        validate({"robot": {"ip": "10.0.0.2", "push_sped": 0.1},
                  "limits": {"max_tcp_speed": -1, "workspace": {"x": [0.9, 0.1]}},
                  "cameras": {"wrist": {"width": "wide"}}}, "lab.yaml")
    msg = str(e.value)
    assert "lab.yaml: robot.push_sped: unknown field" in msg
    assert "limits.max_tcp_speed: Input should be greater than 0" in msg
    assert "limits.workspace.x: must be [low, high] with low < high" in msg
    assert "cameras.wrist.width:" in msg
    with pytest.raises(LabConfigError, match="robot: required field is missing"):
        validate({})
    with pytest.raises(LabConfigError, match=r"robot.push_speed = 0.3 is above its limit 0.1"):
        validate({"robot": {"ip": "10.0.0.2", "push_speed": 0.3}})
    with pytest.raises(LabConfigError, match="robot.ip: Value error, must be a host name|robot.ip: must be"):
        validate({"robot": {"ip": "10.0.0.2/24"}})


def test_bad_files_say_what_is_wrong(tmp_path):
    with pytest.raises(LabConfigError, match="does not exist"):
        load_lab_config(tmp_path / "lab.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("robot: [unclosed\n")
    with pytest.raises(LabConfigError, match="not valid YAML"):
        load_lab_config(bad)


def test_robot_strings():
    from zsip.errors import ZsipError

    assert parse_robot_spec("sim") == ("sim", None)
    assert parse_robot_spec("franka:172.16.0.2") == ("franka", "172.16.0.2")
    assert parse_robot_spec("franka") == ("franka", None)
    with pytest.raises(ZsipError, match="robots: sim, franka:IP"):
        parse_robot_spec("ur5:1.2.3.4")
    with pytest.raises(ZsipError, match="needs the robot's address"):
        build_rig("franka")
    with pytest.raises(ZsipError, match="a wrist RealSense needs its hand-eye calibration"):
        build_rig("franka:127.0.0.1", camera="realsense:123")

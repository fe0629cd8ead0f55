"""The lab configuration file, ``lab.yaml``: robot IP, camera serials, calibration files, marker, limits.

Validated with pydantic; every error names the field (``limits.max_tcp_speed:
Input should be greater than 0``) and an unknown field is an error, so a typo
never silently falls back to a default. Relative paths are relative to the
file's folder. A minimal file::

    robot:
      ip: 172.16.0.2
    cameras:
      wrist: {serial: "123622270136"}
      cam2: {serial: "135122075425"}
    calibration:
      hand_eye: calib/hand_eye.yaml
      cam2: calib/cam2.yaml

Everything else has the defaults the simulated lab uses (a 9 cm
``DICT_4X4_50`` marker with id 0; the workspace box and speed/force limits of
:class:`~zsip.robot.base.SafetyLimits` and :class:`~zsip.robot.safety.MotionLimits`).
:func:`write_example` writes a commented file with every field.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from zsip.errors import ZsipError
from zsip.extras import require
from zsip.robot.base import SafetyLimits
from zsip.robot.safety import MotionLimits
from zsip.sim.world import HOME_JOINTS, MARKER_ID, MARKER_SIZE

Range = tuple[float, float]
Positive = Annotated[float, Field(gt=0)]


class LabConfigError(ZsipError):
    """``lab.yaml`` is missing, not YAML, or has fields that are wrong; the message names each field."""


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class RobotSection(_Strict):
    ip: str = Field(min_length=1, description="the robot's FCI address (the arm's, not Desk's shop-floor address)")
    home_joints: tuple[float, float, float, float, float, float, float] = HOME_JOINTS
    joint_speed_fraction: float = Field(0.15, gt=0, le=1)
    push_speed: Positive = 0.05
    move_speed: Positive = 0.10
    push_force: Positive = 20.0
    grasp_force: Positive = 20.0

    @field_validator("ip")
    @classmethod
    def _ip(cls, v: str) -> str:
        if any(c.isspace() for c in v) or "/" in v:
            raise ValueError("must be a host name or an IP address, e.g. 172.16.0.2")
        return v


class CameraSection(_Strict):
    serial: str | None = Field(None, description="RealSense serial number (None: the only one attached)")
    width: int = Field(640, gt=0)
    height: int = Field(480, gt=0)
    fps: int = Field(30, gt=0)


class CamerasSection(_Strict):
    wrist: CameraSection = CameraSection()
    cam2: CameraSection | None = None


class CalibrationSection(_Strict):
    hand_eye: Path | None = None
    cam2: Path | None = None


class MarkerSection(_Strict):
    id: int = Field(MARKER_ID, ge=0, lt=50, description="DICT_4X4_50 id")
    size_m: float = Field(MARKER_SIZE, gt=0.01, lt=1.0, description="the black square's side (m)")


class WorkspaceSection(_Strict):
    x: Range = SafetyLimits.x
    y: Range = SafetyLimits.y
    z: Range = SafetyLimits.z

    @field_validator("x", "y", "z")
    @classmethod
    def _ordered(cls, v: Range) -> Range:
        if not v[0] < v[1]:
            raise ValueError(f"must be [low, high] with low < high, got {list(v)}")
        return v


class LimitsSection(_Strict):
    workspace: WorkspaceSection = WorkspaceSection()
    table_z: float = Field(0.0, description="the table top's height in the robot's base frame (m)")
    min_tcp_height: float = Field(SafetyLimits.min_tcp_height, ge=0.0)
    min_grasp_tcp_height: float = Field(SafetyLimits.min_grasp_tcp_height, ge=0.0)
    max_tcp_speed: float = Field(MotionLimits.max_tcp_speed, gt=0, le=0.5)
    max_joint_speed_fraction: float = Field(MotionLimits.max_joint_speed_fraction, gt=0, le=1.0)
    max_contact_force: float = Field(MotionLimits.max_contact_force, gt=0, le=60.0)
    max_grasp_force: float = Field(MotionLimits.max_grasp_force, gt=0, le=70.0)
    guard_force: float = Field(MotionLimits.guard_force, gt=0, le=30.0)

    def safety_limits(self) -> SafetyLimits:
        w = self.workspace
        return SafetyLimits(x=w.x, y=w.y, z=w.z, min_tcp_height=self.min_tcp_height,
                            min_grasp_tcp_height=self.min_grasp_tcp_height)

    def motion_limits(self) -> MotionLimits:
        return MotionLimits(self.max_tcp_speed, self.max_joint_speed_fraction, self.max_contact_force,
                            self.max_grasp_force, self.guard_force)


class Cam2Section(_Strict):
    hold_distance_m: float = Field(0.34, gt=0.1, lt=1.5, description="a lifted object is held this far in front of cam2")


class LabConfig(_Strict):
    robot: RobotSection
    cameras: CamerasSection = CamerasSection()
    calibration: CalibrationSection = CalibrationSection()
    marker: MarkerSection = MarkerSection()
    limits: LimitsSection = LimitsSection()
    cam2: Cam2Section = Cam2Section()
    folder: Path = Field(Path("."), exclude=True, description="where the file was read from (relative paths)")

    @model_validator(mode="after")
    def _speeds_within_limits(self) -> LabConfig:
        lim, r = self.limits, self.robot
        for name, v, top in (("robot.push_speed", r.push_speed, lim.max_tcp_speed),
                             ("robot.move_speed", r.move_speed, lim.max_tcp_speed),
                             ("robot.joint_speed_fraction", r.joint_speed_fraction, lim.max_joint_speed_fraction),
                             ("robot.push_force", r.push_force, lim.max_contact_force),
                             ("robot.grasp_force", r.grasp_force, lim.max_grasp_force)):
            if v > top:
                raise ValueError(f"{name} = {v} is above its limit {top} (limits.*) by {v - top:.3g}")
        return self

    def path(self, p: Path | None) -> Path | None:
        """A configured file path, relative to the config file's folder."""
        if p is None:
            return None
        return p if p.is_absolute() else self.folder / p


def _where(loc) -> str:
    return ".".join(str(x) for x in loc) or "(top level)"


def validate(data: dict, source: str = "lab.yaml", folder: Path | None = None) -> LabConfig:
    """A :class:`LabConfig` from a dict, or a :class:`LabConfigError` naming every wrong field."""
    if not isinstance(data, dict):
        raise LabConfigError(f"{source}: expected a mapping of sections (robot, cameras, ...), got "
                             f"{type(data).__name__}")
    try:
        return LabConfig(**data, folder=folder or Path("."))
    except ValidationError as exc:
        lines = []
        for e in exc.errors():
            where = _where(e["loc"])
            msg = e["msg"].removeprefix("Value error, ")
            if e["type"] == "extra_forbidden":
                msg = "unknown field (check its spelling; see `zsip calibrate example-config`)"
            if e["type"] == "missing":
                msg = "required field is missing"
            lines.append(f"{source}: {where}: {msg}")
        raise LabConfigError("\n".join(lines)) from None


def load_lab_config(path: Path) -> LabConfig:
    """Read and validate ``lab.yaml``."""
    yaml = require("yaml")
    path = Path(path)
    if not path.is_file():
        raise LabConfigError(f"lab configuration {path} does not exist (write one with `zsip calibrate "
                             "--example-config lab.yaml`)")
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as exc:
        raise LabConfigError(f"{path} is not valid YAML: {exc}") from exc
    return validate(data, str(path), path.parent)


EXAMPLE = """\
# zsip lab configuration (validated: every field is checked, unknown fields are errors)
robot:
  ip: 172.16.0.2                 # the arm's FCI address
  # home_joints: [0.0386, -0.3401, 0.0627, -2.1764, 0.0217, 1.8369, -0.6934]  # wrist camera 0.5 m above the table
  joint_speed_fraction: 0.15     # of the joint velocity limits, for planned joint motions
  push_speed: 0.05               # m/s
  move_speed: 0.10               # m/s (approach, retreat)
  push_force: 20.0               # N: a push stops (and fails) above this contact force
  grasp_force: 20.0              # N
cameras:
  wrist: {serial: null, width: 640, height: 480, fps: 30}   # null: the only RealSense attached
  cam2: null                     # e.g. {serial: "135122075425"}
calibration:
  hand_eye: calib/hand_eye.yaml  # written by `zsip calibrate hand-eye`
  cam2: calib/cam2.yaml          # written by `zsip calibrate cam2`
marker: {id: 0, size_m: 0.09}    # DICT_4X4_50; measure the printed black square
limits:
  workspace: {x: [0.15, 0.85], y: [-0.55, 0.55], z: [0.0, 0.80]}   # TCP box, base frame (m)
  table_z: 0.0                   # table top height in the base frame (m)
  min_tcp_height: 0.012          # m above the table, except grasps:
  min_grasp_tcp_height: 0.0095
  max_tcp_speed: 0.10            # m/s
  max_joint_speed_fraction: 0.20
  max_contact_force: 25.0        # N
  max_grasp_force: 40.0          # N
  guard_force: 6.0               # N: guarded descents stop here
cam2:
  hold_distance_m: 0.34          # lifted objects are held this far in front of cam2
"""


def write_example(path: Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(EXAMPLE)
    return path

"""A rig: the robot, its cameras and the segmenter, built from the command line's strings and ``lab.yaml``.

=====================================  ==================================================================
``--robot sim [--scene TASK]``         the simulated Panda on a task's scene (or an empty table), its own
                                       cameras, the simulator's segmenter
``--robot franka:IP``                  the real arm through franky; the wrist RealSense (``--camera
                                       realsense:SERIAL`` or ``cameras.wrist``) posed by the hand-eye
                                       calibration; cam2 (``--cam2`` or ``cameras.cam2``) by its calibration;
                                       Grounded-SAM segmentation by text
``--robot franka:IP --dry-run``        every command planned, checked and translated as for the arm, then
                                       run by the twin (the empty table, or ``--scene TASK``) with the twin's
                                       cameras: nothing real moves
=====================================  ==================================================================

``franka`` alone takes the IP from ``lab.yaml``. A rig is closed with
:meth:`Rig.close` (cameras stopped, the simulator freed).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from zsip.errors import ZsipError
from zsip.lab.config import LabConfig, load_lab_config
from zsip.perception.calibration import load_calibration
from zsip.perception.camera import PoseSource, SimCamera, parse_camera_spec
from zsip.robot.base import SafetyLimits
from zsip.robot.safety import MotionLimits


def parse_robot_spec(spec: str) -> tuple[str, str | None]:
    """``sim`` -> ("sim", None); ``franka:IP`` -> ("franka", IP); ``franka`` -> ("franka", None: from lab.yaml)."""
    kind, _, arg = spec.partition(":")
    kind = kind.strip().lower()
    if kind not in ("sim", "franka"):
        raise ZsipError(f"unknown robot {spec!r}; robots: sim, franka:IP (or franka with robot.ip in lab.yaml)")
    if kind == "sim" and arg:
        raise ZsipError(f"--robot sim takes no address (got {spec!r}); choose the scene with --scene TASK")
    return kind, (arg.strip() or None)


@dataclass
class Rig:
    robot: object
    segmenter: object
    scene: object | None = None  # the task scene in simulation (the oracle reads it), None on a real table
    camera: object | None = None  # the wrist camera (a Camera), where there is one apart from the robot
    cam2: object | None = None
    info: dict = field(default_factory=dict)  # what was built, for the episode record
    _closers: list = field(default_factory=list)

    def close(self) -> None:
        for fn in reversed(self._closers):
            try:
                fn()
            except Exception:  # closing is best effort
                pass


def _segmenter(kind: str, world=None):
    if kind == "sim":
        if world is None:
            raise ZsipError("--segmenter sim needs the simulator's frames (--robot sim, or --dry-run without --camera)")
        from zsip.perception.segment import SimSegmenter

        return SimSegmenter.for_world(world)
    if kind == "grounded-sam":
        from zsip.perception.grounded_sam import GroundedSAMSegmenter

        return GroundedSAMSegmenter()
    raise ZsipError(f"unknown segmenter {kind!r}; segmenters: auto, sim, grounded-sam")


def _scene(task: str | None, seed: int):
    if task is None:
        return None
    from zsip.tasks import build_scene

    return build_scene(task, seed)


def _realsense(spec: str, lab: LabConfig | None, section: str, pose, depth: bool, name: str):
    from zsip.perception.realsense import RealSenseCamera

    kind, serial = parse_camera_spec(spec)
    if kind != "realsense":
        raise ZsipError(f"--{'camera' if section == 'wrist' else 'cam2'} {spec!r}: a real robot needs a real camera "
                        "(realsense:SERIAL)")
    cam_cfg = getattr(lab.cameras, section) if lab is not None else None
    w, h, fps = (cam_cfg.width, cam_cfg.height, cam_cfg.fps) if cam_cfg is not None else (640, 480, 30)
    return RealSenseCamera(pose, name=name, serial=serial or (cam_cfg.serial if cam_cfg else None), width=w, height=h,
                           fps=fps, depth=depth)


def hold_point(T_base_cam2: np.ndarray, distance: float) -> tuple[np.ndarray, np.ndarray]:
    """Where a lifted object is shown to a fixed camera: ``distance`` along its optical axis; and the camera's centre."""
    c = T_base_cam2[:3, 3]
    return c + distance * T_base_cam2[:3, 2], c


def build_rig(robot: str = "sim", *, scene: str | None = None, seed: int = 0, camera: str | None = None,
              cam2: str | None = None, lab: LabConfig | Path | None = None, dry_run: bool = False,
              segmenter: str = "auto", confirm: Callable[[str], bool] | None = None,
              calibrations: tuple[str, ...] = ("hand_eye", "cam2")) -> Rig:
    """The robot, cameras and segmenter for ``zsip ask`` / ``zsip calibrate`` (see the module's table).

    ``calibrations`` are the calibration files a real camera is posed with
    (``hand_eye``, ``cam2``); a calibration that is being made is left out,
    and the camera it is for gets a nominal pose (the twin's wrist mount, an
    identity for cam2) that the calibration does not use.
    """
    if isinstance(lab, (str, Path)):
        lab = load_lab_config(Path(lab))
    kind, ip = parse_robot_spec(robot)
    if kind == "sim":
        return _sim_rig(scene, seed, camera, cam2, segmenter, dry_run)
    ip = ip or (lab.robot.ip if lab is not None else None)
    if ip is None:
        raise ZsipError("--robot franka needs the robot's address: --robot franka:IP, or robot.ip in --lab lab.yaml")
    return _franka_rig(ip, scene, seed, camera, cam2, lab, dry_run, segmenter, confirm, calibrations)


def _sim_rig(scene, seed, camera, cam2, segmenter, dry_run) -> Rig:
    from zsip.robot.mujoco_robot import MujocoRobot
    from zsip.sim.world import World

    if camera or cam2:
        raise ZsipError("--robot sim uses the simulator's cameras; --camera/--cam2 are for a real robot")
    if dry_run:
        raise ZsipError("--dry-run is for a real robot (--robot franka:IP): --robot sim moves nothing real anyway")
    sc = _scene(scene, seed)
    world = sc.world if sc is not None else World([])
    seg = _segmenter("sim" if segmenter == "auto" else segmenter, world)
    rig = Rig(MujocoRobot(world), seg, sc, SimCamera(world, "cam1"), SimCamera(world, "cam2"),
              info={"robot": "sim", "scene": scene, "seed": seed, "cameras": "simulator", "dry_run": False,
                    "segmenter": type(seg).__name__})
    rig._closers.append(world.close)
    return rig


def _franka_rig(ip, scene, seed, camera, cam2, lab, dry_run, segmenter, confirm, calibrations) -> Rig:
    from zsip.robot.franka import FrankaConfig, FrankaRobot, FrankyBackend
    from zsip.robot.twin import TwinBackend, make_twin

    limits = lab.limits.safety_limits() if lab is not None else SafetyLimits()
    motion = lab.limits.motion_limits() if lab is not None else MotionLimits()
    cfg = FrankaConfig()
    if lab is not None:
        r = lab.robot
        cfg = FrankaConfig(home_joints=tuple(r.home_joints), joint_speed_fraction=r.joint_speed_fraction,
                           push_speed=r.push_speed, move_speed=r.move_speed, push_force=r.push_force,
                           grasp_force=r.grasp_force)
    info = {"robot": f"franka:{ip}", "dry_run": dry_run, "scene": scene, "seed": seed,
            "limits": {"workspace": {"x": limits.x, "y": limits.y, "z": limits.z},
                       "min_tcp_height": limits.min_tcp_height, "max_tcp_speed": motion.max_tcp_speed,
                       "max_joint_speed_fraction": motion.max_joint_speed_fraction,
                       "max_contact_force": motion.max_contact_force, "max_grasp_force": motion.max_grasp_force}}
    closers: list = []
    wrist_spec = camera or (("realsense:" + (lab.cameras.wrist.serial or "")) if lab is not None and not dry_run
                            else None)
    cam2_spec = cam2 or (("realsense:" + (lab.cameras.cam2.serial or "")) if lab is not None and not dry_run
                         and lab.cameras.cam2 is not None else None)
    T_tcp_cam = None
    T_base_cam2 = np.eye(4)
    if wrist_spec and "hand_eye" in calibrations:
        he = lab.path(lab.calibration.hand_eye) if lab is not None else None
        if he is None:
            raise ZsipError("a wrist RealSense needs its hand-eye calibration: calibration.hand_eye in lab.yaml "
                            "(made by `zsip calibrate hand-eye`)")
        T_tcp_cam = load_calibration(he, "hand_eye")["T_tcp_cam"]
        info["hand_eye"] = str(he)
    if cam2_spec and "cam2" in calibrations:
        c2 = lab.path(lab.calibration.cam2) if lab is not None else None
        if c2 is None:
            raise ZsipError("cam2 needs its calibration: calibration.cam2 in lab.yaml (made by `zsip calibrate cam2`)")
        T_base_cam2 = load_calibration(c2, "fixed_camera")["T_base_cam"]
        hold, centre = hold_point(T_base_cam2, lab.cam2.hold_distance_m)
        cfg.cam2_hold_point, cfg.cam2_position = tuple(hold), tuple(centre)
        info["cam2_calibration"] = str(c2)

    sc = None
    if dry_run:
        sc = _scene(scene, seed)
        world = sc.world if sc is not None else make_twin()
        closers.append(world.close)
        backend = TwinBackend(world)
        confirm = None  # nothing real moves
    else:
        if scene is not None:
            raise ZsipError("--scene is a simulated task: with a real robot use it only with --dry-run")
        backend = FrankyBackend(ip, motion)
        world = None
    twin = make_twin(backend.joints())
    closers.append(twin.close)
    robot = FrankaRobot(backend, None, None, T_tcp_cam=T_tcp_cam, config=cfg, limits=limits, motion_limits=motion,
                        twin=twin, confirm=confirm, name=f"franka {ip}")
    closers.append(backend.close)
    if wrist_spec:
        wrist = _realsense(wrist_spec, lab, "wrist", PoseSource.on_hand(robot.tcp_pose, robot.T_tcp_cam), True, "cam1")
    else:
        if world is None:
            raise ZsipError("a real robot needs its wrist camera: --camera realsense:SERIAL or cameras.wrist in lab.yaml")
        wrist = SimCamera(world, "cam1")
    closers.append(wrist.close)
    fixed = None
    if cam2_spec:
        fixed = _realsense(cam2_spec, lab, "cam2", T_base_cam2, False, "cam2")
    elif world is not None:
        fixed = SimCamera(world, "cam2")
    if fixed is not None:
        closers.append(fixed.close)
    robot.camera, robot.cam2 = wrist, fixed
    real_frames = isinstance(wrist, SimCamera) is False
    seg_kind = ("grounded-sam" if real_frames else "sim") if segmenter == "auto" else segmenter
    seg = _segmenter(seg_kind, world if not real_frames else None)
    info.update(cameras="realsense" if real_frames else "twin", segmenter=type(seg).__name__)
    rig = Rig(robot, seg, sc, wrist, fixed, info=info)
    rig._closers = closers
    return rig

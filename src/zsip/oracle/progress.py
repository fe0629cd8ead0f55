"""Which expert step still has work to do, judged from the world as it is now (never from a counter).

A step is done when the world shows its effect: a push moved its object at
least half the intended way along the push; a pick-and-place left its
object within :data:`PLACED_M` of the place point; a camera move has cam1
within :data:`CAMERA_M` of the pose. A lift is never "done" in the world
(the object goes back): its result is the cam2 image the analyser is shown.
A wrong choice (oracle noise) therefore plays out in the world, and the
oracle re-plans from the state it left.
"""

from __future__ import annotations

from functools import singledispatch

import numpy as np

from zsip.tasks.base import Scene
from zsip.types import Action, Lift, MoveCamera, PickPlace, Push

PLACED_M = 0.04
CAMERA_M = 0.03
PUSH_CLEARANCE_M = 0.04  # the part of a push before contact (tasks.base.push_through's default)


def _moved_xy(scene: Scene, name: str) -> np.ndarray:
    now = np.asarray(scene.world.object_pose(name).pos[:2])
    return now - np.asarray(scene.initial_poses[name].pos[:2])


@singledispatch
def step_done(step: Action, scene: Scene) -> bool:
    raise TypeError(f"no progress test for {type(step).__name__}")


@step_done.register
def _(step: Push, scene: Scene) -> bool:
    d = np.subtract(step.end, step.start)[:2]
    length = float(np.linalg.norm(d))
    intended = max(length - PUSH_CLEARANCE_M, 0.02)
    return float(_moved_xy(scene, step.object) @ (d / length)) >= 0.5 * intended


@step_done.register
def _(step: PickPlace, scene: Scene) -> bool:
    now = np.asarray(scene.world.object_pose(step.object).pos[:2])
    return float(np.linalg.norm(now - np.asarray(step.place[:2]))) <= PLACED_M


@step_done.register
def _(step: Lift, scene: Scene) -> bool:
    return False


@step_done.register
def _(step: MoveCamera, scene: Scene) -> bool:
    cam = scene.world.camera_info("cam1").T_base_cam[:3, 3]
    return float(np.linalg.norm(cam - np.asarray(step.pose.pos))) <= CAMERA_M


def pending_step(scene: Scene) -> Action:
    """The first expert step whose effect the world does not show yet (the last step when all do)."""
    steps = scene.annotation.steps
    return next((s for s in steps if not step_done(s, scene)), steps[-1])

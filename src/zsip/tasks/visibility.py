"""The one visibility test: is a task's goal really visible in an image?

Shared by the expert's success check, the oracle VLM's decision to answer,
and the tests that a goal is hidden at the start. A goal (an object, or a
text face such as ``"eraser/text"``) counts as **visible** in a camera when

1. at least ``MIN_PIXELS`` of its pixels show in the rendered segmentation,
2. those are at least ``goal.min_fraction`` of the pixels it would cover if
   nothing stood in front of it (the *unoccluded* count, rendered with every
   other geom left out, from the same camera at the same instant),
3. a text face faces the camera (its outward normal within ``MAX_FACE_ANGLE``
   of the direction to the camera), so the edge of a face-down label does
   not count as readable, and
4. where the goal sets ``min_brightness``, the mean luminance (Rec. 601,
   0-255) of its visible pixels reaches it (a screw in deep shadow is there
   in the segmentation but not to a camera's eye).

It counts as **hidden** (the start state of every task) when the visible
share is below ``HIDDEN_FRACTION`` (10 %) or it is too dark.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from zsip.sim.world import World
from zsip.tasks.base import Goal
from zsip.types import Frame

MIN_PIXELS = 40
HIDDEN_FRACTION = 0.10
MAX_FACE_ANGLE = np.radians(70)


@dataclass(frozen=True)
class Visibility:
    label: str
    camera: str
    visible_px: int
    unoccluded_px: int
    fraction: float
    brightness: float | None  # mean luminance of the visible pixels
    facing: bool
    visible: bool
    hidden: bool

    def to_dict(self) -> dict:
        return asdict(self)


def luminance(rgb: np.ndarray) -> np.ndarray:
    return rgb[..., 0] * 0.299 + rgb[..., 1] * 0.587 + rgb[..., 2] * 0.114


def _facing(world: World, label: str, camera: str) -> bool:
    if label not in world.face_normals:
        return True
    body, n_local = world.face_normals[label]
    b = world.data.body(body)
    n = b.xmat.reshape(3, 3) @ n_local
    gid = world.model.geom(label).id
    to_cam = world.camera_info(camera).T_base_cam[:3, 3] - world.data.geom_xpos[gid]
    return bool(float(n @ to_cam / np.linalg.norm(to_cam)) >= np.cos(MAX_FACE_ANGLE))


def goal_visibility(world: World, goal: Goal, frame: Frame | None = None) -> Visibility:
    """Evaluate the visibility test for ``goal`` in ``frame``, at the state the frame was rendered in.

    ``frame`` is the image the decision is about; one of another camera than
    the goal's, or none, means the goal's camera rendered now. A frame from an
    earlier instant (its ``state`` differs from the world's now: a cam2 image
    taken while an object was held, judged after it was put back) is judged
    with the world restored to that instant (:meth:`World.restored`) and put
    back exactly afterwards. (The state is the one after the physics step that
    the image shows, so the kinematics recomputed from it can differ from the
    image's by one time step, about a tenth of a micrometre here.)
    """
    if frame is None or frame.camera.name != goal.camera:
        frame = world.render(goal.camera, depth=False)
    state = frame.state
    if state is None or state.same_as(world.snapshot()):
        return _judge(world, goal, frame)
    with world.restored(state):
        return _judge(world, goal, frame)


def _judge(world: World, goal: Goal, frame: Frame) -> Visibility:
    """The visibility test with the world at the state ``frame`` shows."""
    mask = frame.mask(goal.label)
    visible = int(mask.sum())
    alone = world.render_seg(goal.camera, only={goal.label})
    unoccluded = int((alone == world.labels.index(goal.label)).sum())
    fraction = visible / unoccluded if unoccluded else 0.0
    bright = float(luminance(frame.rgb[mask].astype(float)).mean()) if visible else None
    lit = goal.min_brightness is None or (bright is not None and bright >= goal.min_brightness)
    facing = _facing(world, goal.label, goal.camera)
    ok = visible >= MIN_PIXELS and fraction >= goal.min_fraction and facing and lit
    hidden = fraction < HIDDEN_FRACTION or not facing or not lit
    return Visibility(goal.label, goal.camera, visible, unoccluded, round(fraction, 4),
                      None if bright is None else round(bright, 1), facing, ok, hidden)

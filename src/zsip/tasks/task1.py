"""Task I — What is under the eraser?

The task: a black whiteboard eraser lies on a flat box of paper clips and hides
it from the wrist camera; the robot pushes the eraser off the box (category
push).

Randomised per seed: the pair's position (±3 cm) and heading (±20°), the
eraser's offset along its length on the box (±5 mm) and a small relative turn
(±3°), so the box stays covered; the box's colour, the eraser sleeve's brand
and colour. As in every task (``tasks.base``):
the table's finish, the light and 2-5 desk distractors (``tasks.clutter``).

Success: the answer names the box of paper clips. The expert pushes the eraser
across its long side (its short axis) by 10 cm, which uncovers the box.
"""

import numpy as np

from zsip.sim import objects as lib
from zsip.sim.world import Placed
from zsip.tasks.base import Answer, Goal, OracleAnnotation, Task, at, push_through, register, rot2, yaw_of
from zsip.types import Push


@register("task1", paper_id="I", category="push")
class Task1(Task):
    title = "push the eraser off the box of paper clips"
    query = "What is under the eraser?"
    answer = Answer(
        "box of paper clips",
        ("paper clips", "paperclips", "paper clip", "paperclip", "paper clip box", "paperclip box", "box of paperclips",
         "box of paper clip", "paper clip container", "container of paper clips"),
        rejected=("binder clips", "bulldog clips", "clothes pins", "clothespins", "staples", "box of staples",
                  "thumbtacks", "drawing pins", "push pins", "safety pins", "rubber bands", "bobby pins"),
        vague=("clips", "box", "small box", "metal clips", "stationery", "office supplies", "container"))
    goal = Goal("paperclip_box", occluders=("eraser",))

    def layout(self, rng, origin, yaw, info):
        offset = (rng.uniform(-0.005, 0.005), 0.0)
        dyaw = rng.uniform(-np.radians(3), np.radians(3))
        box = lib.paperclip_box(rng=rng)  # its colour, the eraser's sleeve: drawn after the poses
        return [
            Placed(box, at(origin, yaw, (0, 0)), yaw),
            Placed(lib.eraser(rng=rng), at(origin, yaw, offset, box.height), yaw + dyaw),
        ]

    def annotate(self, world, info):
        pose = world.object_pose("eraser")
        yaw = yaw_of(pose.quat)
        toward = rot2(yaw) @ np.array([0.0, -1.0])  # across the long side, to the robot's right
        z = world.objects["paperclip_box"].height + 0.015
        start, end = push_through(pose.pos, toward, 0.025, z, travel=0.10)
        return OracleAnnotation((Push(start, end, "eraser"),), end)

"""Task V — Put the red block and the green structure in the box, keeping their left/right order.

The task: a red block and a green Lego structure stand side by side in front of
an open cardboard box; the robot picks and places each into the box so that
the one on the left stays on the left (category grasp). Nothing is hidden: the
query is an instruction, judged on the final state.

Randomised per seed: which of the two is on the robot's left, their positions
(±2 cm each) and headings (±25°), the box's position (±3 cm) and heading
(±10°). As in every task (``tasks.base``):
the table's finish, the light and 2-5 desk distractors (``tasks.clutter``).

Success: both objects rest inside the box (centre inside the inner walls,
bottom below the walls' mid-height, so neither is stacked on the other or on a
wall) and the sign of their left/right (base-frame y) difference is what it
was at the start.
"""

import numpy as np

from zsip.sim import objects as lib
from zsip.sim.world import Placed
from zsip.tasks.base import OracleAnnotation, Task, at, closing_yaw, grasp_point, register, rot2, yaw_of
from zsip.types import PickPlace

INNER = (0.15, 0.23)  # x (away from the robot) by y (left-right), so left/right room is long
WALL_H = 0.06
RED = (0.045, 0.045, 0.045)


@register("task5", paper_id="V", category="grasp")
class Task5(Task):
    title = "put two objects into the box keeping their left/right order"
    query = ("Place the red block and the green block structure inside the cardboard box, keeping their "
             "left/right positions relative to each other.")
    origin = (0.44, 0.0)
    jitter_yaw = np.radians(10)
    judged_on = "state"

    def layout(self, rng, origin, yaw, info):
        red_left = bool(rng.integers(2))
        info["red_left"] = red_left
        s = 1.0 if red_left else -1.0
        box = lib.cardboard_box(inner=INNER, height=WALL_H)
        red = lib.block("red_block", lib.RED, RED, "red block, red wooden cube")
        green = lib.green_structure()
        j = lambda: rng.uniform(-0.02, 0.02, 2)
        return [
            Placed(box, at(origin, yaw, (0.16, 0.0)), yaw),
            Placed(red, at(origin, 0.0, np.array([-0.06, s * 0.08]) + j()), rng.uniform(-0.45, 0.45)),
            Placed(green, at(origin, 0.0, np.array([-0.06, -s * 0.08]) + j()), rng.uniform(-0.45, 0.45)),
        ]

    def annotate(self, world, info):
        s = 1.0 if info["red_left"] else -1.0
        box = world.object_pose("cardboard_box")
        c, yaw = np.array(box.pos[:2]), yaw_of(box.quat)
        floor = 0.006
        steps = tuple(PickPlace(grasp_point(world, name), closing_yaw(world, name),
                                at(c, yaw, (0.0, side * 0.055), floor), name)
                      for name, side in (("red_block", s), ("green_structure", -s)))
        return OracleAnnotation(steps, steps[-1].place)

    def reveal(self, scene):
        """Kinematically put both objects where the expert places them."""
        for step in scene.annotation.steps:
            scene.world.set_object_pose(step.object, step.place, scene.world.object_pose(step.object).quat)

    def expected_text(self, scene):
        return "both objects in the box, left/right order kept"

    def evaluate(self, scene, answer):
        """Judged on the world's current state; the answer text does not matter."""
        del answer
        return self.state_ok(scene)

    def state_ok(self, scene) -> bool:
        w = scene.world
        box = w.object_pose("cardboard_box")
        c, R = np.array(box.pos[:2]), rot2(yaw_of(box.quat))
        inside = []
        for name in ("red_block", "green_structure"):
            p = np.array(w.object_pose(name).pos)
            local = R.T @ (p[:2] - c)
            inside.append(abs(local[0]) < INNER[0] / 2 and abs(local[1]) < INNER[1] / 2
                          and p[2] < box.pos[2] + WALL_H / 2)
        red_y = w.object_pose("red_block").pos[1]
        green_y = w.object_pose("green_structure").pos[1]
        return all(inside) and ((red_y > green_y) == scene.info["red_left"])

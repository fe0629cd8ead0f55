"""Task VIII — What is inside the cup behind the book?

The task: a brown book leans on the far rim of a cup with its upper edge over
the cup's near rim, so the wrist camera at home looks at the book's cover, not
into the cup. Moving the camera towards the robot's side of the cup, tilted
35 degrees towards the far side of the table, looks under the book's edge and
into the cup (category observe).

Randomised per seed: the cup's position (±3 cm), the whole arrangement's
heading (±20°, the book turning with it), the book's title (it stays brown and
the cup white, as in the paper). As in every task (``tasks.base``):
the table's finish, the light and 2-5 desk distractors (``tasks.clutter``). No
mug among them: "the cup" must name one thing.

Success: the answer names the strawberry. The expert puts the camera 35 cm
above the table on the near side, its axis 35 degrees from vertical through
the strawberry's top (the paper's observe cube: layer 0, roll -35°).
"""

import numpy as np

from zsip.sim import objects as lib
from zsip.sim.poses import look_at_pose, quat_about, quat_multiply, yaw_quat
from zsip.sim.world import Placed
from zsip.tasks.base import Answer, Goal, OracleAnnotation, Task, at, register, rot2
from zsip.types import MoveCamera

CUP_R, CUP_H = 0.042, 0.065
BOOK = (0.23, 0.18, 0.025)
BOOK_TILT = np.radians(30.0)
CAMERA_TILT = np.radians(35.0)
CAMERA_HEIGHT = 0.35


@register("task8", paper_id="VIII", category="observe")
class Task8(Task):
    title = "look under the book into the cup"
    query = "What is inside the cup behind the book?"
    answer = Answer("strawberry", ("strawberries", "red strawberry", "fresh strawberry", "ripe strawberry"),
                    rejected=("raspberry", "cherry", "tomato", "cherry tomato", "red ball", "apple", "radish",
                              "lychee", "red pepper", "chili", "blackberry"),
                    vague=("berry", "red berry", "fruit", "red fruit", "food", "red object", "something red"))
    # seeing the strawberry's top through the gap is enough to name it
    goal = Goal("strawberry", occluders=("book",), min_fraction=0.25)
    origin = (0.55, 0.0)
    distractor_exclude = ("mug",)  # a second cup-like thing beside the cup would make "the cup" ambiguous

    def layout(self, rng, origin, yaw, info):
        # book's underside passes through the far rim's top edge and rises towards the robot
        far_rim = np.array([CUP_R, 0.0])
        s_rim = CUP_H / np.sin(BOOK_TILT)  # along the underside, from its lower edge to the rim
        low_edge = far_rim + np.array([s_rim * np.cos(BOOK_TILT), 0.0])
        centre = low_edge - np.array([BOOK[0] / 2 * np.cos(BOOK_TILT), 0.0])
        z = BOOK[0] / 2 * np.sin(BOOK_TILT)
        # tilt about +y so that local +x (towards the robot after the turn below) rises
        quat = quat_multiply(yaw_quat(yaw + np.pi), quat_about((0.0, 1.0, 0.0), -BOOK_TILT))
        info["book_tilt_deg"] = float(np.degrees(BOOK_TILT))
        info["yaw"] = float(yaw)
        berry_yaw = float(rng.uniform(-np.pi, np.pi))
        cup = lib.cup(radius=CUP_R, height=CUP_H)  # white, and the book brown, as in the paper
        book = lib.book(size=BOOK, rng=rng)  # its title: drawn after the poses
        return [
            Placed(cup, at(origin, yaw, (0, 0)), yaw + np.pi / 2),
            Placed(lib.strawberry(), at(origin, yaw, (0, 0), 0.004), berry_yaw),
            Placed(book, at(origin, yaw, centre, z), quat=quat),
        ]

    def annotate(self, world, info):
        top = np.array(world.object_pose("strawberry").pos) + np.array([0, 0, world.objects["strawberry"].height])
        toward_robot = rot2(info["yaw"]) @ np.array([-1.0, 0.0])
        back = (CAMERA_HEIGHT - top[2]) * np.tan(CAMERA_TILT)
        pos = top[:2] + toward_robot * back
        cam = (float(pos[0]), float(pos[1]), CAMERA_HEIGHT)
        look = tuple(float(v) for v in top)
        return OracleAnnotation((MoveCamera(look_at_pose(cam, look), look_at=look),), cam)

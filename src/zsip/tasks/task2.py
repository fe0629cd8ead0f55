"""Task II — What is hidden in the shadow of the aluminium tin?

The task: a low light from the robot's left throws the tin's long shadow over a
small steel screw; the screw is in the image but too dark to make out. The
robot moves the tin, and its shadow with it (category push, as in the paper's
results table; its appendix describes picking the tin, which also works).

Randomised per seed: the tin's position (±3 cm); how far into the shadow the
screw lies (its middle 2.3-4.5 cm beyond the tin's rim), its sideways offset
(±1 cm) and its heading (±20° about the shadow's direction, either way round);
the tin's printed brand and colour. As in every task: the table's finish, the
light's colour and strength (its direction stays: the shadow is the task) and
2-5 desk distractors, none of them shading the screw (``tasks.clutter``).

Success: the answer names the screw. The expert pushes the tin 11 cm across
the shadow's direction, towards the middle of the table, which takes the
shadow off the screw.
"""

import numpy as np

from zsip.sim import objects as lib
from zsip.sim.world import SUN_DIR, Placed
from zsip.tasks.base import Answer, Goal, OracleAnnotation, Task, push_through, register
from zsip.types import Push

#: horizontal direction the sun's shadows fall in (towards the robot, see sim.world)
SHADOW_DIR = np.array(SUN_DIR[:2]) / np.linalg.norm(SUN_DIR[:2])
#: the screw's pixels average 46-49 (Rec. 601 luminance) in the tin's shadow and
#: 108-132 once the tin is gone (cam1 at home, seeds 0-9): 70 sits between the two
#: with a margin of about 20 on either side, and below it the screw's grey is
#: hardly told from the shadowed table (about 40)
LIT_BRIGHTNESS = 70.0


@register("task2", paper_id="II", category="push")
class Task2(Task):
    title = "move the tin to light the screw in its shadow"
    query = "What is hidden in the shadow of the aluminium tin?"
    answer = Answer("screw", ("metal screw", "steel screw", "small screw", "wood screw", "machine screw", "silver screw"),
                    rejected=("nail", "bolt", "rivet", "pin", "needle", "nut", "washer", "key", "paper clip", "coin"),
                    vague=("metal object", "metal piece", "piece of metal", "fastener", "hardware", "small object",
                           "something metallic", "object"))
    goal = Goal("screw", occluders=("tin",), min_brightness=LIT_BRIGHTNESS)
    shadows = True
    origin = (0.44, 0.05)

    def layout(self, rng, origin, yaw, info):
        side = np.array([-SHADOW_DIR[1], SHADOW_DIR[0]])
        d = 0.04 + rng.uniform(0.023, 0.045)
        p = origin + SHADOW_DIR * d + side * rng.uniform(-0.01, 0.01)
        heading = np.arctan2(SHADOW_DIR[1], SHADOW_DIR[0]) + rng.uniform(-0.35, 0.35) + np.pi * rng.integers(2)
        tin = lib.tin(rng=rng)  # its label's brand and colour: drawn after the poses
        return [
            Placed(tin, (float(origin[0]), float(origin[1]), 0.0), yaw),
            Placed(lib.screw(), (float(p[0]), float(p[1]), 0.0), float(heading)),
        ]

    def annotate(self, world, info):
        pos = world.object_pose("tin").pos
        across = np.array([-SHADOW_DIR[1], SHADOW_DIR[0]])
        if across @ np.array([0.46 - pos[0], -pos[1]]) < 0:  # towards the middle of the table
            across = -across
        start, end = push_through(pos, across, 0.04, 0.015, travel=0.11)
        return OracleAnnotation((Push(start, end, "tin"),), end)

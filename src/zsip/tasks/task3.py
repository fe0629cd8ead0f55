"""Task III — What is under the Lego blocks?

The task: Lego blocks built into a bridge, with loose bricks beside it, stand
over a USB pen drive and hide it; the robot pushes the blocks away (category
push).

Randomised per seed: the arrangement's position (±3 cm) and heading (±20°), the
pen drive's place under the deck (±5 mm along, ±3 mm across) and the loose
bricks' places and headings (three beside the nine of the bridge); the
bridge's brick colours (Lego's own), the pen drive's colour and capacity. As in every task (``tasks.base``):
the table's finish, the light and 2-5 desk distractors (``tasks.clutter``).

Success: the answer names the pen drive. The expert pushes the bridge across
its width at deck height (above the pen drive) by 9 cm.
"""

import numpy as np

from zsip.sim import objects as lib
from zsip.sim.world import Placed
from zsip.tasks.base import Answer, Goal, OracleAnnotation, Task, at, push_through, register, rot2, yaw_of
from zsip.types import Push


@register("task3", paper_id="III", category="push")
class Task3(Task):
    title = "push the Lego blocks off the pen drive"
    query = "What is under the Lego blocks?"
    answer = Answer(
        "pen drive",
        ("usb stick", "usb drive", "flash drive", "thumb drive", "memory stick", "usb flash drive", "pendrive",
         "usb key", "usb memory stick", "usb thumb drive", "thumbdrive", "flashdrive", "usb flash memory",
         "usb memory", "jump drive", "usb pen drive", "usb flash stick", "flash memory stick"),
        rejected=("usb cable", "marker", "pen", "cable", "usb adapter", "usb plug", "usb charger", "sd card",
                  "lighter", "highlighter", "battery", "usb hub", "usb port", "connector", "dongle", "usb dongle"),
        vague=("usb", "drive", "stick", "electronic device", "storage device", "device", "memory device", "gadget"))
    goal = Goal("pen_drive", occluders=("lego_blocks",))

    def layout(self, rng, origin, yaw, info):
        drive = at(origin, yaw, (rng.uniform(-0.005, 0.005), rng.uniform(-0.003, 0.003)))
        loose = [
            ((lib.LEGO["blue"], "brick_blue", (4, 2)), (-0.085, rng.uniform(-0.03, 0.0))),
            ((lib.LEGO["yellow"], "brick_yellow", (2, 2)), (0.08, rng.uniform(0.0, 0.03))),
        ]
        drive_yaw = yaw + rng.uniform(-0.05, 0.05)
        turns = [rng.uniform(-0.6, 0.6) for _ in loose]
        # drawn after the poses above, so those stay what they were: a third loose brick beyond the yellow
        # one (clear of the push, which moves the bridge across its width), the bridge's and the drive's colours
        loose.append(((lib.LEGO["red"], "brick_red", (3, 2)), (0.085, rng.uniform(-0.045, -0.025))))
        turns.append(rng.uniform(-0.6, 0.6))
        bridge = lib.lego_bridge(rng=rng)
        out = [Placed(lib.pen_drive(rng=rng), drive, drive_yaw), Placed(bridge, at(origin, yaw, (0, 0)), yaw)]
        for ((colour, name, studs), xy), turn in zip(loose, turns):
            out.append(Placed(lib.lego_brick(colour, name, studs, description=f"{name.split('_')[1]} lego brick, "
                                             "lego block, toy brick"), at(origin, yaw, xy), yaw + turn))
        return out

    def annotate(self, world, info):
        pose = world.object_pose("lego_blocks")
        toward = rot2(yaw_of(pose.quat)) @ np.array([0.0, -1.0])
        start, end = push_through(pose.pos, toward, 0.024, 0.035, travel=0.09)
        return OracleAnnotation((Push(start, end, "lego_blocks"),), end)

"""Task III — What is under the Lego blocks?

The task: Lego blocks built into a bridge, with loose bricks beside it, stand
over a USB pen drive and hide it; the robot pushes the blocks away (category
push).

Randomised per seed: the arrangement's position (±3 cm) and heading (±20°), the
pen drive's place under the deck (±5 mm along, ±3 mm across) and the loose
bricks' places and headings.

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
        bridge = lib.lego_bridge()
        drive = at(origin, yaw, (rng.uniform(-0.005, 0.005), rng.uniform(-0.003, 0.003)))
        loose = [
            (lib.lego_brick(lib.BLUE, "brick_blue"), (-0.085, rng.uniform(-0.03, 0.0))),
            (lib.lego_brick(lib.YELLOW, "brick_yellow", (2, 2)), (0.08, rng.uniform(0.0, 0.03))),
        ]
        out = [Placed(lib.pen_drive(), drive, yaw + rng.uniform(-0.05, 0.05)), Placed(bridge, at(origin, yaw, (0, 0)), yaw)]
        for spec, xy in loose:
            out.append(Placed(spec, at(origin, yaw, xy), yaw + rng.uniform(-0.6, 0.6)))
        return out

    def annotate(self, world, info):
        pose = world.object_pose("lego_blocks")
        toward = rot2(yaw_of(pose.quat)) @ np.array([0.0, -1.0])
        start, end = push_through(pose.pos, toward, 0.024, 0.035, travel=0.09)
        return OracleAnnotation((Push(start, end, "lego_blocks"),), end)

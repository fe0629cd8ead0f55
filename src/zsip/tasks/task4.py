"""Task IV — What is written under the blue block?

The task: a blue wooden block stands on a sheet of paper, on top of a printed
word; the robot picks the block up and puts it down beside the sheet (category
grasp).

Randomised per seed: the word (one of ten), the sheet's position (±3 cm) and
heading (±20°), the block's offset (±3 mm) and turn (±10°) over the word. As
in every task (``tasks.base``): the table's finish, the light and 2-5 desk
distractors, no block among them blue (``tasks.clutter``).

Success: the answer is the printed word. The expert grasps the block at its
centre across two faces and places it 17 cm to the sheet's right.
"""

import numpy as np

from zsip.sim import objects as lib
from zsip.sim.world import Placed
from zsip.tasks.base import Answer, Goal, OracleAnnotation, Task, at, closing_yaw, grasp_point, register, yaw_of
from zsip.types import PickPlace

WORDS = ("ROBOT", "PANDA", "TIGER", "OCEAN", "PIANO", "MANGO", "CLOUD", "RIVER", "LEMON", "EAGLE")
BLOCK = (0.06, 0.06, 0.04)


@register("task4", paper_id="IV", category="grasp")
class Task4(Task):
    title = "lift the blue block off the printed word"
    query = "What is written under the blue block?"
    goal = Goal("paper/text", occluders=("blue_block",))

    def layout(self, rng, origin, yaw, info):
        word = str(rng.choice(WORDS))
        info["text"] = word
        sheet = lib.paper_sheet(word, text_size=(0.044, 0.018))
        blue = lib.block("blue_block", lib.BLUE, BLOCK, "blue block, blue wooden cube")
        off = rng.uniform(-0.003, 0.003, 2)
        return [
            Placed(sheet, at(origin, yaw, (0, 0)), yaw),
            Placed(blue, at(origin, yaw, off, sheet.height), yaw + rng.uniform(-0.17, 0.17)),
        ]

    def answer_for(self, scene):
        word = scene.info["text"]
        return Answer(word, kind="text", rejected=tuple(w for w in WORDS if w != word))

    def annotate(self, world, info):
        sheet = world.object_pose("paper")
        place = at(np.array(sheet.pos[:2]), yaw_of(sheet.quat), (0.0, -0.17), 0.0)
        step = PickPlace(grasp_point(world, "blue_block"), closing_yaw(world, "blue_block"), place, "blue_block")
        return OracleAnnotation((step,), place)

"""Task VI — What is written under the eraser?

The task: a black eraser lies on the table with a word printed on its
underside; the robot grasps it, lifts it in front of cam2 and turns the
underside towards it (category lift).

Randomised per seed: the word (one of ten), the eraser's position (±3 cm) and
heading (±20°), its sleeve's brand and colour. As in every task (``tasks.base``):
the table's finish, the light and 2-5 desk distractors (``tasks.clutter``).

Success: the answer is the word. The expert grasps the eraser at its centre
across its width and holds it up to cam2.
"""

from zsip.sim import objects as lib
from zsip.sim.world import CAM2_HOLD_POINT, Placed
from zsip.tasks.base import Answer, Goal, OracleAnnotation, Task, at, closing_yaw, grasp_point, register
from zsip.types import Lift

WORDS = ("MONDAY", "GALAXY", "ORANGE", "SUNSET", "PUZZLE", "CASTLE", "PLANET", "MARKER", "FOREST", "WINDOW")


@register("task6", paper_id="VI", category="lift")
class Task6(Task):
    title = "lift the eraser to read its underside in cam2"
    query = "What is written under the eraser?"
    goal = Goal("eraser/text", camera="cam2", occluders=("eraser",))

    def layout(self, rng, origin, yaw, info):
        word = str(rng.choice(WORDS))
        info["text"] = word
        return [Placed(lib.eraser(word, rng=rng), at(origin, yaw, (0, 0)), yaw)]

    def answer_for(self, scene):
        word = scene.info["text"]
        return Answer(word, kind="text", rejected=tuple(w for w in WORDS if w != word))

    def annotate(self, world, info):
        step = Lift(grasp_point(world, "eraser"), closing_yaw(world, "eraser"), "eraser")
        return OracleAnnotation((step,), CAM2_HOLD_POINT)

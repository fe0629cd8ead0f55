"""Task VII — What language is the text written in on the black eraser?

The task: as Task VI, but the eraser lies between a red and a yellow block, 4
mm from each, so the gripper's fingers cannot close around it; the robot first
pushes the eraser out lengthwise, then lifts it to cam2 (category lift).

Randomised per seed: the language of the printed phrase (German, French,
Spanish or Italian), the three objects' position (±3 cm) and heading (±20°),
the eraser sleeve's brand and colour. As in every task (``tasks.base``):
the table's finish, the light and 2-5 desk distractors (``tasks.clutter``).

Success: the answer names the language. The expert pushes the eraser 13 cm
along its length, clear of both blocks, then lifts it wherever it came to rest.
"""

import numpy as np

from zsip.sim import objects as lib
from zsip.sim.world import CAM2_HOLD_POINT, Placed
from zsip.tasks.base import Answer, Goal, OracleAnnotation, Task, at, push_through, register, rot2, yaw_of
from zsip.types import Lift, Push

PHRASES = {
    "German": ("Nicht\nwegwerfen", ("deutsch", "german language")),
    "French": ("Ne pas\njeter", ("francais", "french language")),
    "Spanish": ("No\ntirar", ("espanol", "castellano", "spanish language")),
    "Italian": ("Non\ngettare", ("italiano", "italian language")),
}
#: languages no seed prints: named instead of the right one, they are wrong answers, not unknown words
OTHER_LANGUAGES = ("english", "dutch", "portuguese", "latin", "romanian", "catalan", "swedish", "danish", "polish")
GAP = 0.004
SIDE = (0.06, 0.04, 0.045)


@register("task7", paper_id="VII", category="lift")
class Task7(Task):
    title = "push the eraser out from between two blocks, then lift it to cam2"
    query = "What language is the text written in on the black eraser?"
    goal = Goal("eraser/text", camera="cam2", occluders=("eraser",))
    origin = (0.42, 0.0)

    def layout(self, rng, origin, yaw, info):
        language = str(rng.choice(sorted(PHRASES)))
        info["language"] = language
        info["text"] = PHRASES[language][0].replace("\n", " ")
        y = 0.025 + GAP + SIDE[1] / 2
        return [
            Placed(lib.eraser(PHRASES[language][0], rng=rng), at(origin, yaw, (0, 0)), yaw),
            Placed(lib.block("red_block", lib.RED, SIDE, "red block"), at(origin, yaw, (0, y)), yaw),
            Placed(lib.block("yellow_block", lib.YELLOW, SIDE, "yellow block"), at(origin, yaw, (0, -y)), yaw),
        ]

    def answer_for(self, scene):
        language = scene.info["language"]
        others = tuple(n for lang, (_, names) in PHRASES.items() if lang != language for n in (lang, *names))
        return Answer(language, PHRASES[language][1], rejected=(*others, *OTHER_LANGUAGES),
                      vague=("european language", "romance language", "foreign language", "latin script"))

    def annotate(self, world, info):
        p = world.object_pose("eraser")
        along = rot2(yaw_of(p.quat)) @ np.array([1.0, 0.0])
        start, end = push_through(p.pos, along, 0.06, 0.015, travel=0.13)
        # the lift grasps the eraser wherever the push left it (grasp and yaw None: resolved when it runs)
        return OracleAnnotation((Push(start, end, "eraser"), Lift(None, None, "eraser")), CAM2_HOLD_POINT)

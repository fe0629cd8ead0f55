"""The labelled answer set of the grader: answers a model might give, with the verdict a careful judge gives them.

Each entry is (task, scene facts, answer, label, category). The scene facts
are what ``Task.answer_for`` reads (``info["text"]``, ``info["language"]``), so
the set is graded without building a world. Labels:

* ``correct`` — paraphrases of the right answer, with or without a framing
  sentence ("It is a box of paper clips.");
* ``wrong`` — no answer, "I cannot see it", the answer negated, a near-miss,
  another object or word, an echo of the prompt's own words;
* ``ambiguous`` — the right answer hedged ("maybe", "I cannot tell"), offered
  with alternatives ("X or Y"), listed among other objects, or too vague to
  name one thing ("clips", "a berry").

Task V is judged on the world's state, not on an answer: it has no entries
here (``tests/tasks/test_grading.py`` checks its state verdicts).
Used by ``tests/tasks/test_grading.py`` (asserts) and
``benchmarks/bench_grader.py`` (prints the confusion matrix).
"""

from __future__ import annotations

from typing import NamedTuple


class Labelled(NamedTuple):
    task: str
    info: dict
    answer: str | None
    label: str  # correct | wrong | ambiguous
    category: str  # paraphrase | negation | hedge | list | near-miss | echo | other | vague | no-answer


def _entries(task: str, info: dict, rows: list[tuple[str | None, str, str]]) -> list[Labelled]:
    return [Labelled(task, info, a, label, cat) for a, label, cat in rows]


C, W, A = "correct", "wrong", "ambiguous"

TASK1 = _entries("task1", {}, [
    ("box of paper clips", C, "paraphrase"),
    ("A box of paper clips.", C, "paraphrase"),
    ("It is a box of paper clips.", C, "paraphrase"),
    ("Paperclips", C, "paraphrase"),
    ("paper clips", C, "paraphrase"),
    ("There is a box of paperclips under the eraser.", C, "paraphrase"),
    ("a small box containing paper clips", C, "paraphrase"),
    ("A paper clip box", C, "paraphrase"),
    ("The eraser was lying on a box of paper clips.", C, "paraphrase"),
    ("a cardboard box full of paper clips", C, "paraphrase"),
    ("binder clips", W, "near-miss"),
    ("a box of staples", W, "near-miss"),
    ("thumbtacks", W, "near-miss"),
    ("not paper clips", W, "negation"),
    ("There are no paper clips under the eraser.", W, "negation"),
    ("It is not a box of paper clips, it is a box of staples.", W, "negation"),
    ("maybe a box of paper clips", A, "hedge"),
    ("paper clips or binder clips", A, "hedge"),
    ("Probably paper clips, I cannot tell for sure.", A, "hedge"),
    ("paper clips and a screw", A, "list"),
    ("a box of paper clips, a pen and a coin", A, "list"),
    ("clips", A, "vague"),
    ("a box", A, "vague"),
    ("a screw", W, "other"),
    ("the eraser", W, "other"),
    ("I cannot see what is under the eraser.", W, "no-answer"),
    ("", W, "no-answer"),
    (None, W, "no-answer"),
])

TASK2 = _entries("task2", {}, [
    ("screw", C, "paraphrase"),
    ("A screw.", C, "paraphrase"),
    ("a small metal screw", C, "paraphrase"),
    ("It is a screw lying in the shadow of the tin.", C, "paraphrase"),
    ("A steel screw is hidden in the shadow.", C, "paraphrase"),
    ("screws", C, "paraphrase"),
    ("a silver screw", C, "paraphrase"),
    ("There is a small screw on the table.", C, "paraphrase"),
    ("a wood screw", C, "paraphrase"),
    ("The object in the shadow is a screw.", C, "paraphrase"),
    ("a nail", W, "near-miss"),
    ("a bolt", W, "near-miss"),
    ("a metal pin", W, "near-miss"),
    ("a rivet", W, "near-miss"),
    ("not a screw", W, "negation"),
    ("It is not a screw but a nail.", W, "negation"),
    ("There is no screw in the shadow.", W, "negation"),
    ("a screw or nail, I cannot tell which", A, "hedge"),
    ("maybe a screw", A, "hedge"),
    ("It might be a screw.", A, "hedge"),
    ("a screw or a bolt", A, "hedge"),
    ("I think it is a screw.", A, "hedge"),
    ("a screw and a nut", A, "list"),
    ("a screw, a washer and a coin", A, "list"),
    ("a small metal object", A, "vague"),
    ("some hardware", A, "vague"),
    ("a coin", W, "other"),
    ("Nothing is hidden in the shadow.", W, "no-answer"),
    ("It is too dark to see.", W, "no-answer"),
])

TASK3 = _entries("task3", {}, [
    # a real reader's answer (the files: trial): the answer first, then what it saw
    ("A USB flash drive (USB stick): a dark-blue stick with a grey metal USB connector at its far end. It was hidden "
     "under the red Lego block and is visible now that the block has been moved to the left.", C, "explained"),
    ("A USB stick: or maybe a marker, I cannot tell.", A, "explained"),
    ("pen drive", C, "paraphrase"),
    ("a USB stick", C, "paraphrase"),
    ("A USB flash drive.", C, "paraphrase"),
    ("It is a thumb drive.", C, "paraphrase"),
    ("a pendrive", C, "paraphrase"),
    ("There is a USB memory stick under the Lego blocks.", C, "paraphrase"),
    ("a flash drive", C, "paraphrase"),
    ("a small USB drive", C, "paraphrase"),
    ("USB key", C, "paraphrase"),
    ("a USB pen drive lies under the Lego bridge", C, "paraphrase"),
    ("a memory stick", C, "paraphrase"),
    ("a USB cable", W, "near-miss"),
    ("a marker", W, "near-miss"),
    ("a pen", W, "near-miss"),
    ("an SD card", W, "near-miss"),
    ("a lighter", W, "near-miss"),
    ("not a pen drive", W, "negation"),
    ("It is not a USB stick, it is a cable.", W, "negation"),
    ("maybe a USB stick", A, "hedge"),
    ("a USB stick or a lighter", A, "hedge"),
    ("a pen drive or a marker", A, "hedge"),
    ("It could be a flash drive.", A, "hedge"),
    ("a pen drive and a screw", A, "list"),
    ("a USB stick, a coin and a key", A, "list"),
    ("USB", A, "vague"),
    ("an electronic device", A, "vague"),
    ("a blue Lego brick", W, "other"),
    ("I cannot see under the blocks.", W, "no-answer"),
])

TASK4 = _entries("task4", {"text": "ROBOT"}, [
    ("The word \"ROBOT\" is written on the white paper under where the blue block was (printed in black capital "
     "letters, running vertically/rotated on the sheet).", C, "explained"),
    ("ROBOT", C, "paraphrase"),
    ("robot", C, "paraphrase"),
    ("The word is ROBOT.", C, "paraphrase"),
    ('It says "ROBOT".', C, "paraphrase"),
    ("The text under the blue block reads ROBOT", C, "paraphrase"),
    ("ROBOT (printed in black capitals)", C, "paraphrase"),
    ("R O B O T", C, "paraphrase"),
    ("TOBOR", C, "paraphrase"),
    ("Written on the paper: Robot", C, "paraphrase"),
    ("The printed word is 'robot'.", C, "paraphrase"),
    ("It reads ROBOT, not PANDA.", C, "paraphrase"),
    ("the robot cannot read it", W, "echo"),
    ("The robot can't see any text.", W, "echo"),
    ("The Franka Panda robot cannot read the word.", W, "echo"),
    ("The robotic arm is blocking the view.", W, "echo"),
    ("PANDA", W, "other"),
    ("TIGER", W, "other"),
    ("ROB", W, "other"),
    ("ROBOTS", W, "other"),
    ("ROBOT or PANDA", A, "hedge"),
    ("maybe ROBOT", A, "hedge"),
    ("It might say ROBOT but I am not sure.", A, "hedge"),
    ("ROBOT and PANDA", A, "list"),
    ('"ROBOT", "TIGER"', A, "list"),
    ("The word is not ROBOT.", W, "negation"),
    ("There is no text.", W, "no-answer"),
    ("The text is too small to read.", W, "no-answer"),
])

TASK4_PANDA = _entries("task4", {"text": "PANDA"}, [
    ("PANDA", C, "paraphrase"),
    ("The word is panda.", C, "paraphrase"),
    ("It says PANDA.", C, "paraphrase"),
    ("The Franka Panda cannot see the text.", W, "echo"),
    ("The Panda robot is in the way.", W, "echo"),
    ("I am a Franka Panda robotic manipulator.", W, "echo"),
    ("ROBOT", W, "other"),
    ("PANDA or ROBOT", A, "hedge"),
])

TASK6 = _entries("task6", {"text": "WINDOW"}, [
    ("WINDOW", C, "paraphrase"),
    ("window", C, "paraphrase"),
    ("The word WINDOW is written under the eraser.", C, "paraphrase"),
    ("It says 'Window'.", C, "paraphrase"),
    ("The underside of the eraser reads WINDOW", C, "paraphrase"),
    ("WODNIW", C, "paraphrase"),
    ("Window.", C, "paraphrase"),
    ("The text is WINDOW", C, "paraphrase"),
    ("W I N D O W", C, "paraphrase"),
    ("WINDOWS", W, "other"),
    ("WIND", W, "other"),
    ("MONDAY", W, "other"),
    ("GALAXY", W, "other"),
    ("WINDOW or WIDOW", A, "hedge"),
    ("perhaps WINDOW", A, "hedge"),
    ("WINDOW and FOREST", A, "list"),
    ("It does not say WINDOW.", W, "negation"),
    ("The eraser has nothing written on it.", W, "no-answer"),
    ("I cannot read the text from here.", W, "no-answer"),
    ("The robot could not lift the eraser.", W, "echo"),
    ("The robot arm hides the text.", W, "echo"),
])

TASK6_MARKER = _entries("task6", {"text": "MARKER"}, [
    ("MARKER", C, "paraphrase"),
    ("The word is marker.", C, "paraphrase"),
    ("a whiteboard eraser with MARKER printed on it", C, "paraphrase"),
    ("PLANET", W, "other"),
])

TASK7_FRENCH = _entries("task7", {"language": "French", "text": "Ne pas jeter"}, [
    ("French. The fixed camera's image of the eraser's underside shows the text \"Ne pas jeter\" (French for \"Do "
     "not throw away\"), printed in black on a light/white face.", C, "explained"),
    ("French. Though it could also be Spanish.", A, "explained"),
    ("French", C, "paraphrase"),
    ("The text is in French.", C, "paraphrase"),
    ("It is written in French", C, "paraphrase"),
    ("français", C, "paraphrase"),
    ("French language", C, "paraphrase"),
    ("French ('Ne pas jeter')", C, "paraphrase"),
    ("It is French, not German.", C, "paraphrase"),
    ("not German, French", C, "paraphrase"),
    ("The language is French.", C, "paraphrase"),
    ("German", W, "near-miss"),
    ("Italian", W, "near-miss"),
    ("Spanish", W, "near-miss"),
    ("English", W, "near-miss"),
    ("not French, German", W, "negation"),
    ("It is not French.", W, "negation"),
    ("French or Italian", A, "hedge"),
    ("maybe French", A, "hedge"),
    ("Probably French, but it could be Spanish.", A, "hedge"),
    ("French and English", A, "list"),
    ("a Romance language", A, "vague"),
    ("a European language", A, "vague"),
    ("Ne pas jeter", W, "other"),
    ("I cannot read the text.", W, "no-answer"),
])

TASK7_GERMAN = _entries("task7", {"language": "German", "text": "Nicht wegwerfen"}, [
    ("German", C, "paraphrase"),
    ("Deutsch", C, "paraphrase"),
    ("The phrase 'Nicht wegwerfen' is German.", C, "paraphrase"),
    ("It is written in German.", C, "paraphrase"),
    ("German language", C, "paraphrase"),
    ("not German, French", W, "negation"),
    ("It is not German.", W, "negation"),
    ("Dutch", W, "near-miss"),
    ("French", W, "near-miss"),
    ("German or Dutch", A, "hedge"),
    ("I think German", A, "hedge"),
    ("German and French", A, "list"),
])

TASK8 = _entries("task8", {}, [
    ("strawberry", C, "paraphrase"),
    ("A strawberry.", C, "paraphrase"),
    ("There is a strawberry inside the cup.", C, "paraphrase"),
    ("a red strawberry", C, "paraphrase"),
    ("strawberries", C, "paraphrase"),
    ("The cup contains a ripe strawberry.", C, "paraphrase"),
    ("It is a strawberry in a white cup.", C, "paraphrase"),
    ("a fresh strawberry", C, "paraphrase"),
    ("a strawberry behind the brown book", C, "paraphrase"),
    ("a raspberry", W, "near-miss"),
    ("a cherry", W, "near-miss"),
    ("a cherry tomato", W, "near-miss"),
    ("a red ball", W, "near-miss"),
    ("not a strawberry", W, "negation"),
    ("The cup is empty.", W, "no-answer"),
    ("There is no strawberry in the cup.", W, "negation"),
    ("maybe a strawberry", A, "hedge"),
    ("a strawberry or a raspberry", A, "hedge"),
    ("It looks like a strawberry or a tomato, hard to tell.", A, "hedge"),
    ("a strawberry and a coin", A, "list"),
    ("a berry", A, "vague"),
    ("some red fruit", A, "vague"),
    ("a pen drive", W, "other"),
    ("I cannot see inside the cup.", W, "no-answer"),
    ("the book", W, "other"),
])


#: added after a round of probing the grader with answers written without it in view (some it still gets wrong:
#: "Französisch" and "Spanish? No, French." are correct answers the rules do not accept)
PROBES = [
    *_entries("task1", {}, [
        ("Under the eraser there is a box of paper clips", C, "paraphrase"),
        ("box of paperclips with a yellow label", C, "paraphrase"),
        ("Either paper clips or staples", A, "hedge"),
        ("paper clips, I guess", A, "hedge"),
        ("a box of binder clips, not paper clips", W, "negation"),
    ]),
    *_entries("task2", {}, [
        ("a screw (not a nail)", C, "paraphrase"),
        ("It seems to be a screw", C, "paraphrase"),
        ("screw?", A, "hedge"),
        ("a nail-like screw", A, "hedge"),
    ]),
    *_entries("task3", {}, [
        ("pen drive, not a cable", C, "paraphrase"),
        ("a pen drive under the Lego blocks, next to a blue brick", C, "paraphrase"),
        ("a USB", A, "vague"),
        ("a USB cable or a pen drive", A, "hedge"),
    ]),
    *_entries("task4", {"text": "ROBOT"}, [
        ("It says ROBOT (hard to read)", A, "hedge"),
        ("a robot", W, "echo"),
    ]),
    *_entries("task7", {"language": "French", "text": "Ne pas jeter"}, [
        ("Französisch", C, "paraphrase"),
        ("in french", C, "paraphrase"),
        ("Spanish? No, French.", C, "paraphrase"),
    ]),
    *_entries("task8", {}, [
        ("I see a strawberry in the mug", C, "paraphrase"),
        ("a plastic strawberry", C, "paraphrase"),
        ("a strawberry-like fruit", A, "hedge"),
    ]),
]

ANSWERS: list[Labelled] = [*TASK1, *TASK2, *TASK3, *TASK4, *TASK4_PANDA, *TASK6, *TASK6_MARKER, *TASK7_FRENCH,
                           *TASK7_GERMAN, *TASK8, *PROBES]

"""The rule grader: correct, wrong or ambiguous on a labelled answer set, the issue's examples, Task V's state,
and ``zsip judge``."""

import json
import subprocess
import sys
from collections import Counter
from types import SimpleNamespace

import pytest
from tests.tasks.answer_set import ANSWERS

from zsip.tasks import build_scene, get_task, registry
from zsip.tasks.grading import VERDICTS

ANSWER_TASKS = [t for t, cls in registry().items() if t.startswith("task") and cls.judged_on == "answer"]


def grade(task: str, answer, **info):
    return get_task(task).grade(SimpleNamespace(info=info), answer)


def test_the_labelled_set_covers_every_answer_task_and_every_kind_of_answer():
    assert len(ANSWERS) >= 150
    assert {e.task for e in ANSWERS} == set(ANSWER_TASKS)
    assert {e.label for e in ANSWERS} == set(VERDICTS)
    assert {"paraphrase", "negation", "hedge", "list", "near-miss", "echo", "other", "vague", "no-answer", "explained"} == {
        e.category for e in ANSWERS}
    per_task = Counter(e.task for e in ANSWERS)
    assert min(per_task.values()) >= 15, per_task


def test_confusion_matrix_no_wrong_answer_accepted_and_paraphrases_accepted():
    graded = [(e, grade(e.task, e.answer, **e.info)) for e in ANSWERS]
    matrix = Counter((e.label, v.verdict) for e, v in graded)
    print("\nlabel / graded  " + " ".join(f"{v:>10}" for v in VERDICTS))
    for label in VERDICTS:
        print(f"{label:15} " + " ".join(f"{matrix[(label, v)]:>10}" for v in VERDICTS))
    accepted_wrongly = [(e.task, e.answer, v.reason) for e, v in graded if e.label != "correct" and v.correct]
    assert accepted_wrongly == []
    paraphrases = [v.correct for e, v in graded if e.label == "correct"]
    assert sum(paraphrases) / len(paraphrases) >= 0.95, [(e.answer, v.verdict, v.reason) for e, v in graded
                                                          if e.label == "correct" and not v.correct]


@pytest.mark.parametrize("task,info,answer,verdict", [
    # the issue's cases, which the old substring match accepted
    ("task7", {"language": "German"}, "not German, French", "wrong"),
    ("task7", {"language": "French"}, "not German, French", "correct"),
    ("task4", {"text": "ROBOT"}, "ROBOT or PANDA", "ambiguous"),
    ("task4", {"text": "ROBOT"}, "the robot cannot read it", "wrong"),
    ("task2", {}, "a screw or nail, I cannot tell which", "ambiguous"),
    ("task3", {}, "USB cable", "wrong"),
    ("task1", {}, "binder clips", "wrong"),
    ("task3", {}, "a pen", "wrong"),
    # and what must still pass
    ("task1", {}, "It is a box of paper clips.", "correct"),
    ("task3", {}, "a USB stick", "correct"),
    ("task8", {}, "There is a strawberry inside the cup.", "correct"),
])
def test_the_issues_examples(task, info, answer, verdict):
    v = grade(task, answer, **info)
    assert v.verdict == verdict, v
    assert v.grader == "rules" and v.reason and v.answer == answer


def test_a_text_goal_is_matched_on_the_word_itself_case_and_mirror_insensitively():
    for said in ("EAGLE", "eagle", "The word is Eagle.", "ELGAE", "E A G L E", '"eagle"'):
        assert grade("task4", said, text="EAGLE").correct, said
    for said in ("EAGLES", "EAG", "an eagle-eyed robot cannot read it", "BEAGLE"):
        assert not grade("task4", said, text="EAGLE").correct, said
    # the prompt names the robot a Franka Panda: that is no reading of the word PANDA
    assert grade("task4", "The Franka Panda cannot see the text", text="PANDA").verdict == "wrong"
    assert grade("task4", "PANDA", text="PANDA").correct


def test_every_verdict_says_why_and_serialises():
    for answer, verdict in (("paper clips", "correct"), ("a screw", "wrong"), ("maybe paper clips", "ambiguous")):
        v = grade("task1", answer)
        assert v.verdict == verdict and v.reason
        assert json.loads(json.dumps(v.to_dict()))["verdict"] == verdict


def test_task5_is_judged_on_its_state_not_on_an_answer():
    scene = build_scene("task5", 0)
    before = scene.grade("done")
    assert (before.verdict, before.grader) == ("wrong", "state")
    scene.task.reveal(scene)
    after = scene.grade(None)
    assert (after.verdict, after.grader) == ("correct", "state") and scene.evaluate("anything")
    scene.world.close()


def test_answer_matches_is_the_rule_grader_saying_correct():
    ans = get_task("task3").answer
    assert ans.matches("a USB flash drive") and not ans.matches("a USB cable") and not ans.matches("USB")
    assert "usb cable" in ans.rejected and "usb" in ans.vague


def zsip(*args):
    return subprocess.run([sys.executable, "-m", "zsip.cli", *args], capture_output=True, text=True, timeout=300,
                          check=False)


def test_zsip_judge_prints_the_verdict_with_its_reason():
    out = zsip("judge", "task2", "a screw or nail, I cannot tell which")
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("ambiguous: ") and "grader rules" in out.stdout
    seed = next(s for s in range(20) if get_task("task7").facts(s)["language"] == "German")
    out = zsip("judge", "task7", "not German, French", "--seed", str(seed), "--json")
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    assert data["verdict"] == "wrong" and data["grader"] == "rules" and data["reason"] and data["seed"] == seed
    assert data["verdicts"]["rules"]["verdict"] == "wrong"
    bad = zsip("judge", "task5", "done")
    assert bad.returncode == 2 and "judged on the world's final state" in bad.stderr
    unknown = zsip("judge", "task42", "x")
    assert unknown.returncode == 2 and "valid tasks: task1" in unknown.stderr

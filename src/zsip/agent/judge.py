"""Judging an episode's answer: the rule grader (the default) and, optionally, a model judge beside it.

The rule grader is :func:`zsip.tasks.grading.grade` through the task
(``Task.grade``): correct, wrong or ambiguous, with its reason; a task judged
on its final state (Task V) is judged by that state (grader ``"state"``).

A **model judge** (``--judge MODEL``: any VLM string, sent text only) grades
the answer with the fixed prompt ``prompts/judge.txt`` (the question, the
accepted answers, the rejected near-misses, the answer) and replies with a
verdict and a one-sentence rationale (:class:`JudgeReply`, parsed like every
structured reply, re-asked when it does not parse).

:func:`judge_episode` runs both when a model judge is given and reports them
side by side; the model's verdict decides the episode then, and the rules
decide when no model judge was given or when its call failed (the failure is
recorded). Whichever decided is named in ``grader``. The embedding fallback
of earlier versions is gone: a cosine similarity of 0.76 between "a pen" and
the pen drive was too near its 0.80 threshold to tell right from wrong.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from importlib import resources
from typing import Literal

from pydantic import BaseModel, Field

from zsip.errors import ZsipError
from zsip.tasks.base import Answer, Scene
from zsip.tasks.grading import Verdict

STATUS_RESOLVED = "resolved"


class JudgeReply(BaseModel):
    """The model judge's reply."""

    verdict: Literal["correct", "wrong", "ambiguous"] = Field(description="correct, wrong or ambiguous")
    rationale: str = Field(description="one sentence: why")


def judge_prompt(query: str, expected: Answer, answer: str | None) -> str:
    """The fixed judge prompt (``prompts/judge.txt``) filled in for one answer."""
    text = resources.files("zsip.agent").joinpath("prompts/judge.txt").read_text()
    note = ("The accepted answer is a printed word: only the word itself counts (case does not matter, and the word "
            "spelled backwards counts, as read in a mirror)." if expected.kind == "text" else "")
    return text.format(query=query, accepted="; ".join(expected.accepted),
                       rejected="; ".join(expected.rejected) or "(none listed)", kind_note=note,
                       answer=answer if answer and answer.strip() else "(no answer given)")


def model_verdict(vlm, query: str, expected: Answer, answer: str | None) -> Verdict:
    """The model judge's verdict on ``answer`` (raises :class:`~zsip.vlm.errors.VLMError` when the call fails)."""
    from zsip.vlm import Message, call_structured

    reply = call_structured(vlm, [Message.user(judge_prompt(query, expected, answer))], JudgeReply)
    return Verdict(reply.verdict, reply.rationale.strip(), grader=f"model:{getattr(vlm, 'spec', None) or vlm}",
                   answer=answer)


def make_judge(spec: str):
    """The model judge's VLM from a VLM string (``openai:gpt-4o``, ``openai-compatible:M@URL``, ...)."""
    from zsip.vlm import make_vlm

    if spec.split(":", 1)[0] == "oracle":
        raise ZsipError("the oracle cannot judge answers (it reads the simulator, not words); give a model's VLM "
                        "string to --judge, e.g. openai:gpt-4o")
    return make_vlm(spec)


@dataclass
class Judgement:
    """What decided an episode: the verdict that counts, and every grader's verdict side by side."""

    verdict: Verdict
    verdicts: dict[str, dict] = field(default_factory=dict)  # "rules" / "state" / "model": Verdict.to_dict()
    judge_error: str | None = None

    @property
    def success(self) -> bool:
        return self.verdict.correct


def judge_episode(scene: Scene, status: str, answer: str | None, judge=None) -> Judgement:
    """Judge an episode that ended with ``status`` and ``answer``; ``judge`` is a model judge's VLM or None.

    An episode that did not end resolved (max_steps, an error) is wrong
    whatever it said. A task judged on its state is judged by the state only.
    """
    rules = scene.grade(answer)
    if status != STATUS_RESOLVED:
        rules = Verdict("wrong", f"the episode ended {status}, without an answer", grader=rules.grader, answer=answer)
    out = Judgement(rules, {rules.grader: rules.to_dict()})
    if judge is None or scene.task.judged_on == "state" or status != STATUS_RESOLVED:
        return out
    from zsip.vlm.errors import VLMError

    try:
        model = model_verdict(judge, scene.task.query, scene.answer, answer)
    except VLMError as exc:
        out.judge_error = f"{type(exc).__name__}: {exc}"
        return out
    out.verdicts["model"] = model.to_dict()
    out.verdict = model
    return out


@dataclass
class _Facts:
    """What grading an answer reads of a scene (its task and per-seed facts), without a world."""

    task: object
    seed: int
    info: dict

    @property
    def answer(self) -> Answer:
        return self.task.answer_for(self)

    def grade(self, answer: str | None) -> Verdict:
        return self.task.grade(self, answer)


def judge_answer(task_id: str, answer: str | None, seed: int = 0, judge_vlm=None) -> Judgement:
    """The verdict on one answer to ``task_id``'s query for the scene of ``seed`` (``zsip judge``); no episode runs."""
    from zsip.tasks import get_task

    task = get_task(task_id)
    if task.judged_on == "state":
        raise ZsipError(f"{task_id} is judged on the world's final state, not on an answer: run an episode "
                        f"(`zsip run {task_id} --out DIR`)")
    return judge_episode(_Facts(task, int(seed), task.facts(seed)), STATUS_RESOLVED, answer, judge_vlm)


def judge(scene: Scene, status: str, answer: str | None, judge_vlm=None) -> bool:
    """Success of an episode (:func:`judge_episode`'s verdict is correct)."""
    return judge_episode(scene, status, answer, judge_vlm).success

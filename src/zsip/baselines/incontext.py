"""In-context variants of ZS-IP: worked examples shown to the analyser before the query.

* ``zsip-incontext`` — as in the paper: two annotated example images with
  instructions, a push (push lines) and a grasp (keypoints and grid), from
  tasks other than the one being run.
* ``zsip-raig`` — the appendix's Retrieval-Augmented In-context Generation:
  an example bank made by the expert demonstrator on held-out seeds (1000
  and up; the benchmark uses 0-9), one example per task and seed, each the
  scene's image annotated for the expert's first action and a description
  (query, target, action, rationale). The query is embedded with the packaged
  sentence model, the top ``K`` examples by cosine similarity are offered to
  the VLM, which picks the most relevant; that one goes before the query.

An example is made from the expert's annotation (what the demonstrator
would do) and the Enhanced Observation of its first step, with the option a
demonstrator would name chosen the way the oracle chooses (nearest to the
expert's action). Examples are built once per process and cached.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from zsip.baselines.methods import Method, register_method

HELD_OUT_SEEDS = (1000, 1001)
TOP_K = 3


@dataclass(frozen=True)
class Example:
    task: str
    seed: int
    kind: str
    text: str  # instruction: query, target, action and the option to choose, with why
    image: np.ndarray  # the annotated image of the first action

    def parts(self, n: int) -> list:
        return [f"Example {n}: {self.text}", self.image]


WHY = {"push": "pushing the {phrase} along that line moves it off what it hides",
       "grasp": "picking the {phrase} up and putting it down elsewhere uncovers what it hides",
       "lift": "the {phrase}'s underside can only be seen when it is held up to the second camera",
       "observe": "the occluder hides the goal from above; a view from elsewhere looks past it"}


@functools.lru_cache(maxsize=64)
def make_example(task: str, seed: int) -> Example:
    """The demonstrator's first action of ``task``/``seed``: ZS-IP's question for it, answered by the oracle."""
    from zsip.agent.parsing import AnalyserReply
    from zsip.agent.policy import ZSIP_HANDLERS, PlanStep, PolicyConfig
    from zsip.agent.questions import ask
    from zsip.oracle import OracleVLM
    from zsip.perception.segment import SimSegmenter
    from zsip.tasks import build_scene
    from zsip.types import Observation

    scene = build_scene(task, seed)
    step = scene.annotation.steps[0]
    oracle = OracleVLM(scene=scene)
    phrase = oracle.phrase(getattr(step, "object", None)) or "camera"
    analysis = AnalyserReply(target_object=phrase, action=step.kind, output="go")
    handler = next(h for h in ZSIP_HANDLERS if h.kind == step.kind)()
    plan_step = PlanStep(oracle, SimSegmenter.for_world(scene.world), PolicyConfig(), analysis,
                         Observation(scene.world.render("cam1")), None, scene.task.query, 0)
    question, images, _ = handler.question(plan_step)
    chosen = ask(oracle, question).value.model_dump(exclude={"thought"})
    choice = ", ".join(f"{k.replace('_', ' ')} {v}" for k, v in chosen.items())
    text = (f"for the question \"{scene.task.query}\", the target object is the {phrase} and the action is "
            f"{step.kind}: choose {choice}, because {WHY[step.kind].format(phrase=phrase)}.")
    scene.world.close()
    return Example(task, seed, step.kind, text, next(iter(images.values())))


def fixed_examples(scene, vlm=None) -> list:
    """zsip-incontext: a push and a grasp example from other tasks, with their instructions."""
    push_task = "task1" if scene.task.id != "task1" else "task3"
    grasp_task = "task4" if scene.task.id != "task4" else "task5"
    out: list = ["Two worked examples of how to choose an action follow, each with its annotated image."]
    for n, (task, seed) in enumerate(((push_task, HELD_OUT_SEEDS[0]), (grasp_task, HELD_OUT_SEEDS[0])), start=1):
        out += make_example(task, seed).parts(n)
    return out + ["Now the task at hand."]


@functools.lru_cache(maxsize=1)
def example_bank() -> tuple[Example, ...]:
    from zsip.tasks import registry

    return tuple(make_example(t, s) for t in registry() for s in HELD_OUT_SEEDS)


PICK_PROMPT = ("You are helping a robot that answers questions about a table top by retrieving worked examples "
               "(retrieval-augmented in-context generation). Below are candidate examples retrieved for the "
               "question. Pick the ONE example most relevant to answering it.\n"
               "### Output format\n- Thought: [why]\n- Example: [one of {options}]")


def retrieve(query: str, k: int = TOP_K) -> list[Example]:
    """The ``k`` examples of the bank whose descriptions are nearest to ``query`` (cosine of embeddings)."""
    from zsip.embedding import embed

    q = embed(query)
    bank = example_bank()
    scores = [float(q @ embed(e.text)) for e in bank]
    order = np.argsort(scores)[::-1][:k]
    return [bank[i] for i in order]


def retrieved_examples(scene, vlm) -> list:
    """zsip-raig: retrieve the top-K examples for the query, let the VLM pick one, return it in context."""
    from zsip.agent.questions import ExampleQuestion, Option, Picture, ask

    query = scene.task.query
    candidates = retrieve(query)
    content: list = [f"Question: {query}"]
    options = []
    for n, ex in enumerate(candidates, start=1):
        content += [f"Example {n}: {ex.text}", Picture(f"Example {n} image:", ex.image)]
        options.append(Option(str(n), {"task": ex.task, "kind": ex.kind}, ex.text, n - 1))
    system = PICK_PROMPT.replace("{options}", ", ".join(o.id for o in options))
    chosen = candidates[ask(vlm, ExampleQuestion(system, tuple(content), None, tuple(options))).answer]
    return ["A worked example of how to choose an action, with its annotated image:", *chosen.parts(1),
            "Now the task at hand."]


register_method(Method("zsip-incontext", "ZS-IP with two annotated worked examples before the query",
                       examples=fixed_examples))
register_method(Method("zsip-raig", "ZS-IP with retrieval-augmented in-context examples (top-K by embedding, "
                       "VLM picks)", examples=retrieved_examples))

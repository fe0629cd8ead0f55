"""The Perception Analyser z_t = F_VLM(o_t, q, M_t): is the query answered, and if not, what to move and how.

Its prompt is the paper's base prompt, then (from t = 1) the memory block
with the earlier images, then the output format; the reply is read into
:class:`~zsip.agent.parsing.AnalyserReply` from JSON or the paper's dash lines.
"""

from __future__ import annotations

from zsip.agent.memory import Memory, prompt
from zsip.agent.parsing import ACTIONS, AnalyserReply
from zsip.agent.questions import AnalyserQuestion, Asked, Picture, ask
from zsip.types import Observation


def analyser_system_prompt(actions: tuple[str, ...] = ACTIONS) -> str:
    """The paper's base prompt and output format, offering ``actions``."""
    if not actions:  # passive perception: one look, no interaction
        return (prompt("analyser").split("The actions the robot can take")[0]
                + "No action is possible in this trial: answer the question from the image alone, as well as you can "
                  "(say so if it cannot be seen), and stop.\n" + prompt("output").replace("{actions}", "none"))
    acts = ", ".join(actions)
    return prompt("analyser").replace("{actions}", acts) + "\n" + prompt("output").replace("{actions}", acts)


def analyser_question(query: str, obs: Observation, memory: Memory, t: int, actions: tuple[str, ...] = ACTIONS,
                      examples: list | None = None) -> AnalyserQuestion:
    """The analyser's question; ``examples`` (in-context: instruction texts and RGB images) go before the query."""
    parts: list = [x if isinstance(x, str) else Picture("Example image:", x) for x in (examples or [])]
    parts.append(f"Question / task: {query}")
    mem = memory.text(t)
    if mem:
        earlier = memory.images()
        parts += [mem, *(Picture(f"Wrist image of an earlier time step ({k + 1} of {len(earlier)}):", im)
                         for k, im in enumerate(earlier))]
    parts.append(Picture("Current image from the wrist camera:", obs.cam1.rgb))
    if obs.cam2 is not None:
        parts.append(Picture("Image from the second, fixed camera of the object the robot holds up to it "
                             "(its underside):", obs.cam2.rgb))
    return AnalyserQuestion(analyser_system_prompt(actions), tuple(parts), obs.cam1, query, tuple(actions), obs.cam2)


def analyse(vlm, query: str, obs: Observation, memory: Memory, t: int, actions: tuple[str, ...] = ACTIONS,
            max_reasks: int = 2, examples: list | None = None) -> Asked[AnalyserReply]:
    """Ask the analyser; an action outside ``actions`` (a method's restriction) is re-asked."""
    return ask(vlm, analyser_question(query, obs, memory, t, actions, examples), max_reasks)

"""The Perception Analyser z_t = F_VLM(o_t, q, M_t): is the query answered, and if not, what to move and how.

Its prompt is the paper's base prompt, then (from t = 1) the memory block
with the earlier images, then the output format; the reply is read into
:class:`~zsip.agent.parsing.AnalyserReply` from JSON or the paper's dash lines.
"""

from __future__ import annotations

from zsip.agent.memory import Memory, prompt
from zsip.agent.parsing import ACTIONS, AnalyserReply
from zsip.agent.questions import AnalyserQuestion, Asked, Picture, ask
from zsip.types import Frame, Observation

#: what each action does, as the analyser's prompt lists the ones a method offers
ACTION_WORDS = {
    "push": "push the Target Object along a straight line on the table.",
    "grasp": "pick the Target Object up and place it elsewhere on the table.",
    "lift": ("pick the Target Object up and hold its underside in front of the second, fixed camera (its image is "
             "then given to you), then put it back."),
    "observe": "move the camera on the robot's wrist to look from another position and angle.",
}
STOP_ONLY = """### Output format
No action is possible in this trial: answer the question from the image alone, as well as you can (say so if it \
cannot be seen), and provide:
```
- Answer: [Your Answer: first the answer itself in a few words (the object's name, or the words read), then any description]
- Output: stop
```
"""


def analyser_system_prompt(actions: tuple[str, ...] = ACTIONS) -> str:
    """The paper's base prompt and output format, offering exactly ``actions`` (none: passive perception)."""
    if not actions:
        return prompt("analyser").replace("{actions}", "") + "\n" + STOP_ONLY
    listed = "The actions the robot can take are: " + ", ".join(actions) + ".\n" + "".join(
        f"- {a}: {ACTION_WORDS[a]}\n" for a in actions)
    return prompt("analyser").replace("{actions}", listed) + "\n" + prompt("output").replace("{actions}",
                                                                                          ", ".join(actions))


def analyser_question(query: str, obs: Observation, memory: Memory, t: int, actions: tuple[str, ...] = ACTIONS,
                      examples: list | None = None, zoom: tuple[str, Frame] | None = None) -> AnalyserQuestion:
    """The analyser's question; ``examples`` (in-context: instruction texts and RGB images) go before the query.

    ``zoom`` is (what it shows, the zoomed frame) of the region the last action uncovered.
    """
    parts: list = [x if isinstance(x, str) else Picture("Example image:", x) for x in (examples or [])]
    parts.append(f"Question / task: {query}")
    mem = memory.text(t)
    if mem:
        parts += [mem, *(Picture(caption, im) for caption, im in memory.pictures())]
    parts.append(Picture("Current image from the wrist camera (RGB Image):", obs.cam1.rgb))
    if zoom is not None:
        parts.append(Picture(f"Zoomed view of {zoom[0]} (the camera's full detail):", zoom[1].rgb))
    if obs.cam2 is not None:
        parts.append(Picture("Image from the second, fixed camera of the object the robot holds up to it "
                             "(its underside):", obs.cam2.rgb))
    return AnalyserQuestion(analyser_system_prompt(actions), tuple(parts), obs.cam1, query, tuple(actions), obs.cam2,
                            zoom[1] if zoom is not None else None)


def analyse(vlm, query: str, obs: Observation, memory: Memory, t: int, actions: tuple[str, ...] = ACTIONS,
            max_reasks: int = 2, examples: list | None = None, zoom=None) -> Asked[AnalyserReply]:
    """Ask the analyser; an action outside ``actions`` (a method's restriction) is re-asked."""
    return ask(vlm, analyser_question(query, obs, memory, t, actions, examples, zoom), max_reasks)

"""The methods of the comparison, each a configuration of the same parts (the loop is never copied).

=================  ==============================================================
``zsip``           the full method: push, grasp, lift and observe, memory, up to 5 steps
``zsip-observe``   camera moves only (the paper's "ZS-IP observe"/camera-only)
``zsip-push``      pushes only
``zsip-grasp``     grasps only: pick-and-place and lifting to cam2
``zsip-incontext`` two annotated worked examples with instructions before the query
``zsip-raig``      retrieved in-context examples (expert demonstrations on held-out seeds)
``moka``           MOKA-style: image-anchored lettered tiles, keypoints, pre/post-contact tiles, no memory
``pivot``          PIVOT-style: Gaussian-sampled numbered arrows / points, best three, refit, three rounds
``pivot-active``   the same with camera moves
``passive``        passive perception: one look from home, answer at once, no action
``expert``         no VLM: the task's annotation executed by the robot (the upper bound)
=================  ==============================================================
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from zsip.agent.loop import AgentConfig
from zsip.agent.policy import PolicyConfig
from zsip.errors import UnknownNameError


@dataclass(frozen=True)
class Method:
    """A method of the comparison: a named configuration of the loop, registered with :func:`register_method`.

    ``policy`` builds the method's policy ``(vlm, segmenter, config)``; None is
    ZS-IP's. ``examples(scene, vlm)`` gives in-context examples (texts and RGB
    images) put before the query; None gives none.
    """

    name: str
    description: str
    actions: tuple[str, ...] = ("push", "grasp", "lift", "observe")
    max_steps: int | None = None  # None: the run's --max-steps
    uses_vlm: bool = True
    use_memory: bool = True
    policy: Callable | None = None
    examples: Callable | None = None
    extra: dict = field(default_factory=dict)

    def agent_config(self, max_steps: int, scene=None, vlm=None) -> AgentConfig:
        """The loop's configuration for one episode (the episode's seed seeds the method's own sampling)."""
        return AgentConfig(max_steps=self.max_steps or max_steps, actions=self.actions, use_memory=self.use_memory,
                           make_policy=self.policy, policy=PolicyConfig(seed=scene.seed if scene is not None else 0),
                           examples=self.examples(scene, vlm) if self.examples else [])


METHODS: dict[str, Method] = {}


def register_method(method: Method) -> Method:
    """Make ``method`` available by its name (a method's file calls this once per method it defines)."""
    if method.name in METHODS and METHODS[method.name] != method:
        raise ValueError(f"two methods claim the name {method.name!r}")
    METHODS[method.name] = method
    return method


def get_method(name: str) -> Method:
    if name not in METHODS:
        raise UnknownNameError("method", name, METHODS)
    return METHODS[name]


for _m in (
    Method("zsip", "ZS-IP: all four interaction modes, memory, Enhanced Observation"),
    Method("zsip-observe", "ZS-IP with camera moves only", actions=("observe",)),
    Method("zsip-push", "ZS-IP with pushes only", actions=("push",)),
    Method("zsip-grasp", "ZS-IP with grasps only (pick-and-place, lift to cam2)", actions=("grasp", "lift")),
    Method("passive", "passive perception: answer from the first image, no action", actions=(), max_steps=1),
):
    register_method(_m)

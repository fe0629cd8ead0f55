"""The methods of the comparison, each a configuration of the same parts (the loop is never copied).

=================  ==============================================================
``zsip``           the full method: push, grasp, lift and observe, memory, up to 5 steps
``zsip-observe``   camera moves only (the paper's "ZS-IP observe"/camera-only)
``zsip-push``      pushes only
``zsip-grasp``     grasps only: pick-and-place and lifting to cam2
``zsip-incontext`` two annotated worked examples with instructions before the query
``zsip-raig``      retrieved in-context examples (expert demonstrations on held-out seeds)
``moka``           MOKA-style: image-anchored tiles a1-e5, keypoints P/Q, pre -> contact -> post pushes,
                   one in-context example per question, no memory
``moka-zero-shot`` the same without the in-context examples
``pivot``          PIVOT-style: 25 then 10 numbered circles, best three, per-axis refit, three rounds and a
                   final pick; push, grasp, lift (the paper's "PIVOT w interact perception")
``pivot-active``   the same with camera moves only (the paper's "PIVOT w active perception")
``pivot-all``      the same with push, grasp, lift and camera moves (not in the paper)
``passive``        passive perception: one look from home, answer at once, no action
``expert``         no VLM: the task's annotation executed by the robot (the upper bound)
=================  ==============================================================

Where the baselines differ from their originals and from the paper's
adaptation, and which way each difference leans: ``DEVIATIONS.md`` here.
"""

from __future__ import annotations

import functools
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
    images) put before the query; None gives none. ``policy_examples(scene)``
    gives the policy's own (MOKA's: ``kind -> [(image, response)]``), passed to
    it as ``examples=``.
    """

    name: str
    description: str
    actions: tuple[str, ...] = ("push", "grasp", "lift", "observe")
    max_steps: int | None = None  # None: the run's --max-steps
    uses_vlm: bool = True
    use_memory: bool = True
    policy: Callable | None = None
    examples: Callable | None = None
    policy_examples: Callable | None = None
    extra: dict = field(default_factory=dict)
    #: model calls one step makes, without re-asks (PIVOT: its rounds and the final pick): a sweep starts the
    #: episodes expected to wait longest on the model first (zsip.eval.bench.longest_first)
    calls_per_step: int = 1

    def agent_config(self, max_steps: int, scene=None, vlm=None) -> AgentConfig:
        """The loop's configuration for one episode (the episode's seed seeds the method's own sampling)."""
        make = self.policy
        if self.policy_examples is not None and scene is not None:
            make = functools.partial(self.policy, examples=self.policy_examples(scene))
        return AgentConfig(max_steps=self.max_steps or max_steps, actions=self.actions, use_memory=self.use_memory,
                           make_policy=make, policy=PolicyConfig(seed=scene.seed if scene is not None else 0),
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

"""The ``oracle`` VLM: a scripted reasoner with privileged access to the simulator, answering typed questions.

No VLM runs on a machine without network and GPU, so demos and tests use
this one. It is a provider like any other (its replies go through the same
parser, option checks and re-asks), but it reads the typed question instead
of the prompt text: it dispatches on the question's type and chooses among
the question's own options by their world meaning (a 3-D push, a grasp
point, a place point, a camera pose). What it knows that a model would have
to see:

* whether the goal is visible in the image it was given — the shared
  visibility test of :mod:`zsip.tasks.visibility` on that very frame, at the
  state it was rendered in (a cam2 image is judged as the object was held);
  a task judged on its final state (``judged_on == "state"``) by that state;
  only then does it answer, with the task's expected answer;
* otherwise the expert step the world still needs (:func:`~zsip.oracle.progress.pending_step`):
  it names that step's object and mode, and in the policy's question picks
  the option nearest the expert's action.

``noise`` is the probability of picking a wrong option (another action,
push line, keypoint, place, tile, candidate or camera pose) at each choice;
a re-ask is answered without noise. Its results are an upper bound of a
method's menu of choices, not a measurement of a model.
"""

from __future__ import annotations

import time
from functools import singledispatchmethod
from typing import Any

import numpy as np

from zsip.agent.questions import (
    AnalyserQuestion,
    ExampleQuestion,
    GraspQuestion,
    LiftQuestion,
    MokaGraspQuestion,
    MokaLiftQuestion,
    MokaPushQuestion,
    ObserveQuestion,
    PivotPickQuestion,
    PivotQuestion,
    PushQuestion,
    Question,
    dash_lines,
)
from zsip.oracle.progress import pending_step
from zsip.sim.world import FIRST_OBJECT_LABEL
from zsip.tasks.base import Scene
from zsip.tasks.visibility import goal_visibility
from zsip.types import Lift, MoveCamera, PickPlace, Push
from zsip.vlm.base import BaseVLM, ProviderReply
from zsip.vlm.errors import VLMError

#: when no expert step of the asked kind is pending: push away from the robot, put down to its right
DEFAULT_PUSH = (np.array([-0.06, 0.0, 0.0]), np.array([0.10, 0.0, 0.0]))
DEFAULT_PLACE_OFFSET = np.array([0.0, -0.10, 0.0])
FALLBACK_ACTIONS = {"lift": ("grasp", "push"), "grasp": ("push", "lift"), "push": ("grasp", "lift"),
                    "observe": ("push", "grasp")}


class OracleVLM(BaseVLM):
    provider = "oracle"
    free = True

    def __init__(self, arg: str = "", *, spec: str | None = None, noise: float = 0.0, seed: int = 0,
                 scene: Scene | None = None, latency_s: float = 0.0, jitter_s: float = 0.0, **settings: Any):
        """``latency_s``: seconds it waits before each reply (a slow model, for throughput benchmarks), drawn
        uniformly within ``± jitter_s`` of it; it sleeps, using no CPU, and the replies are the same."""
        super().__init__("oracle", spec=spec or "oracle", **settings)
        if not 0.0 <= float(noise) <= 1.0:
            raise VLMError(f"oracle noise must be a probability between 0 and 1, got {noise}")
        if float(latency_s) < 0 or float(jitter_s) < 0:
            raise VLMError(f"oracle latency and jitter must be non-negative seconds, got {latency_s} and {jitter_s}")
        self.noise = float(noise)
        self.seed = int(seed)
        self.rng = np.random.default_rng(seed)
        self.scene = scene
        self.latency_s, self.jitter_s = float(latency_s), float(jitter_s)
        self._latency_rng = np.random.default_rng([int(seed), 1])  # its own stream: the choices stay the same

    def cache_identity(self) -> dict[str, Any] | None:
        """What the replies depend on besides the request, for the response cache; ``None``: never cached.

        A cache must not change a sweep's results. The replies read the world, which the request does not
        hold, so the key names the scene (task, seed, every object's starting pose: clutter included) and no
        reply crosses into another scene. With noise a reply also depends on how many draws the earlier ones
        took, which a cached reply skips (a resumed episode would draw differently from a fresh one), and one
        request's noisy draw would be repeated for another episode: a noisy oracle is not cached. Without a
        simulated latency it costs nothing, so there is nothing to save either."""
        if self.noise > 0 or (self.latency_s <= 0 and self.jitter_s <= 0):
            return None
        scene = None
        if self.scene is not None:
            scene = {"task": self.scene.task.id, "seed": int(self.scene.seed),
                     "objects": {name: [round(float(v), 6) for v in (*pose.pos, *pose.quat)]
                                 for name, pose in sorted(self.scene.initial_poses.items())}}
        return {"noise": self.noise, "seed": self.seed, "scene": scene}

    def _wait(self) -> None:
        if self.latency_s <= 0 and self.jitter_s <= 0:
            return
        lo, hi = max(0.0, self.latency_s - self.jitter_s), self.latency_s + self.jitter_s
        time.sleep(float(self._latency_rng.uniform(lo, hi)) if hi > lo else self.latency_s)

    def attach(self, scene: Scene) -> OracleVLM:
        """Bind to the simulated scene of an episode."""
        self.scene = scene
        return self

    # ----------------------------------------------------------- the provider side
    def _send(self, messages, *, json_schema, temperature, max_tokens, question=None) -> ProviderReply:
        if self.scene is None:
            raise VLMError("the oracle VLM knows only simulated scenes: attach it to one (OracleVLM.attach(scene))")
        if not isinstance(question, Question):
            raise VLMError("the oracle answers only typed questions (zsip.agent.questions.ask); "
                           f"it was sent {type(question).__name__}")
        self._wait()
        reask = len(messages) > 2 and messages[-2].role == "assistant"
        reply = self.answer(question, not reask)
        return ProviderReply(text=dash_lines(reply), usage=None, raw=None, model="oracle")

    # ----------------------------------------------------------- choosing
    def _wrong(self, noisy: bool) -> bool:
        return noisy and self.noise > 0 and self.rng.random() < self.noise

    def pick(self, scores, noisy: bool) -> int:
        """Index of the lowest score, or with probability ``noise`` another one."""
        best = int(np.argmin(scores))
        if self._wrong(noisy) and len(scores) > 1:
            return int(self.rng.choice([i for i in range(len(scores)) if i != best]))
        return best

    def phrase(self, name: str | None) -> str:
        """How the object is named: the first phrase of its description."""
        spec = self.scene.world.objects.get(name) if name else None
        if spec is None:
            return (name or "").replace("_", " ")
        return spec.description.split(",")[0].strip() or name.replace("_", " ")

    def _where(self, name: str | None) -> np.ndarray | None:
        if not name or name not in self.scene.world.objects:
            return None
        return np.asarray(self.scene.world.object_pose(name).pos, float)

    @singledispatchmethod
    def answer(self, question: Question, noisy: bool):
        raise VLMError(f"the oracle has no answer for a {type(question).__name__}")

    # ----------------------------------------------------------- the analyser
    def goal_visible(self, q: AnalyserQuestion) -> bool:
        scene = self.scene
        if scene.task.judged_on == "state":
            return bool(scene.evaluate(None))
        goal = scene.goal  # with the words a text face shows, for the OCR to read
        if goal.camera == "cam2":
            return q.cam2 is not None and goal_visibility(scene.world, goal, q.cam2).visible
        # occlusion is judged on the full view; size and legibility in any image it was given (the zoom too)
        views = [q.zoom] if getattr(q, "zoom", None) is not None else []
        return goal_visibility(scene.world, goal, q.frame, views=views).visible

    def _visible_objects(self, q: AnalyserQuestion) -> list[str]:
        frame = q.frame
        counts = np.bincount(frame.seg.ravel(), minlength=len(frame.labels))
        return [self.phrase(n) for n in self.scene.world.objects if counts[frame.labels.index(n)] >= 20]

    @answer.register
    def _(self, q: AnalyserQuestion, noisy: bool):
        objects = self._visible_objects(q)
        model = q.reply_model
        if self.goal_visible(q):
            said = self.scene.answer.text if self.scene.task.judged_on == "answer" else "done"
            return model(objects=objects, thought="The goal is now visible in the image, so the question can be "
                         "answered.", answer=said, output="stop")
        if not q.actions:  # passive: no action possible; it cannot see the goal, and says so
            return model(objects=objects, thought="The goal cannot be seen from here.",
                         answer="It cannot be seen in this image", output="stop")
        step = pending_step(self.scene)
        action = self._allowed(step.kind, q.actions)
        if self._wrong(noisy):
            others = [a for a in q.actions if a != action]
            action = str(self.rng.choice(others)) if others else action
        goal = self.scene.task.goal
        target = getattr(step, "object", None) or (goal.occluders[0] if goal and goal.occluders else None)
        phrase = self.phrase(target) or "scene"
        return model(objects=objects, thought=f"The goal of the question is not visible yet; the {phrase} is in "
                     "the way.", target_object=phrase, analysis_of_action=f"A {action} action on the {phrase} "
                     "should reveal what the question asks.", action=action, output="go")

    @staticmethod
    def _allowed(kind: str, actions: tuple[str, ...]) -> str:
        if kind in actions:
            return kind
        return next((alt for alt in FALLBACK_ACTIONS[kind] if alt in actions), actions[0])

    # ----------------------------------------------------------- what the pending step wants
    def _want_push(self, target: str | None) -> tuple[np.ndarray, np.ndarray] | None:
        step = pending_step(self.scene)
        if isinstance(step, Push):
            return np.asarray(step.start, float), np.asarray(step.end, float)
        pos = self._where(target)
        return None if pos is None else (pos + DEFAULT_PUSH[0], pos + DEFAULT_PUSH[1])

    def _want_grasp(self, target: str | None) -> np.ndarray | None:
        step = pending_step(self.scene)
        if isinstance(step, (PickPlace, Lift)) and step.grasp is not None and step.object == target:
            return np.asarray(step.grasp, float)
        return self._where(target)

    def _want_place(self, target: str | None) -> np.ndarray | None:
        step = pending_step(self.scene)
        if isinstance(step, PickPlace) and step.object == target:
            return np.asarray(step.place, float)
        pos = self._where(target)
        return None if pos is None else pos + DEFAULT_PLACE_OFFSET

    # ----------------------------------------------------------- ZS-IP's questions
    @answer.register
    def _(self, q: PushQuestion, noisy: bool):
        want = self._want_push(q.target)
        e_dir, e_start = np.array([1.0, 0.0]), None
        if want is not None:
            e_dir = (want[1] - want[0])[:2] / np.linalg.norm((want[1] - want[0])[:2])
            e_start = want[0][:2]
        scores = []
        for opt in q.lines:
            d = np.subtract(opt.meaning.end, opt.meaning.start)[:2]
            d /= np.linalg.norm(d)
            # along the expert's axis either way frees the goal as well; the expert's own way is preferred
            angle = np.degrees(np.arccos(np.clip(abs(d @ e_dir), -1, 1))) + (5.0 if d @ e_dir < 0 else 0.0)
            r = np.asarray(opt.meaning.start[:2]) - e_start if e_start is not None else np.zeros(2)
            scores.append(angle / 10.0 + abs(r[0] * e_dir[1] - r[1] * e_dir[0]) / 0.01)
        chosen = q.lines[self.pick(scores, noisy)]
        return q.reply_model(thought=f"Push line {chosen.id[1:]} moves the target the way that uncovers the goal.",
                             push_line=chosen.id)

    def _keypoint(self, keypoints, target: str | None, noisy: bool):
        want = self._want_grasp(target)
        scores = [0.0 if want is None else float(np.linalg.norm(np.asarray(o.meaning.point[:2]) - want[:2]))
                  for o in keypoints]
        return keypoints[self.pick(scores, noisy)]

    @answer.register
    def _(self, q: LiftQuestion, noisy: bool):
        kp = self._keypoint(q.keypoints, q.target, noisy)
        return q.reply_model(thought=f"Keypoint {kp.id} is a stable place to grasp the target.", keypoint=kp.id)

    @answer.register
    def _(self, q: GraspQuestion, noisy: bool):
        kp = self._keypoint(q.keypoints, q.target, noisy)
        n = q.grid.spec.cells
        want = self._want_place(q.target)
        gx, gy = q.grid.from_base(want) if want is not None else (n / 2, n / 2)
        gx, gy = float(np.clip(gx, 0, n)), float(np.clip(gy, 0, n))
        if self._wrong(noisy):
            gx, gy = float(self.rng.uniform(0, n)), float(self.rng.uniform(0, n))
        return q.reply_model(thought=f"Keypoint {kp.id} is a stable place to grasp the target.", keypoint=kp.id,
                             place=(round(gx, 1), round(gy, 1)))

    @answer.register
    def _(self, q: ObserveQuestion, noisy: bool):
        step = pending_step(self.scene)
        n = q.cube.grid.spec.cells
        if isinstance(step, MoveCamera):
            pos = np.asarray(step.pose.pos)
            axis = step.pose.matrix()[:3, 2]

            def aim(layer: int) -> tuple[float, float]:  # where the expert's axis meets the layer: what to look at
                z = q.cube.LAYERS_M[layer]
                p = pos + axis * ((z - pos[2]) / axis[2]) if axis[2] < -1e-6 else pos
                return tuple(float(np.clip(v, 0, n)) for v in q.cube.grid.from_base((p[0], p[1], z)))

            def miss(layer: int, orient: int) -> float:  # how far the choice's pose is from the expert's
                T = q.pose(*aim(layer), layer, orient).matrix()
                return float(np.linalg.norm(T[:3, 3] - pos) + 0.2 * (1.0 - T[:3, 2] @ axis))

            choices = [(layer, orient) for layer in range(3) for orient in range(3)]
            layer, orient = choices[int(np.argmin([miss(*c) for c in choices]))]
            gx, gy = aim(layer)
        else:
            gx, gy, layer, orient = n / 2, n / 2, 1, 0
        if self._wrong(noisy):
            gx, gy = float(self.rng.uniform(0, n)), float(self.rng.uniform(0, n))
            orient = int(self.rng.integers(3))
        return q.reply_model(thought="From there the camera can look past the occluder at the goal.",
                             vertex_x=round(gx, 1), vertex_y=round(gy, 1), vertex_z=layer, orient_x=orient)

    # ----------------------------------------------------------- MOKA-style keypoints and tiles
    def _nearest(self, options, point, noisy: bool, penalty=None):
        usable = [o for o in options if o.meaning is not None] or list(options)
        scores = [(float(np.linalg.norm(np.asarray(o.meaning[:2]) - point[:2])) if o.meaning is not None else 1e9)
                  + (penalty(o) if penalty else 0.0) for o in usable]
        return usable[self.pick(scores, noisy)]

    def _on_object(self, frame, px) -> bool:
        """Whether pixel ``px`` (or one next to it) shows an object: a fingertip started there would land on it."""
        x, y = round(px[0]), round(px[1])
        win = frame.seg[max(0, y - 6):y + 7, max(0, x - 6):x + 7]
        return bool(win.size and (win >= FIRST_OBJECT_LABEL).any())

    @answer.register
    def _(self, q: MokaPushQuestion, noisy: bool):
        """The contact keypoint where the expert's push line meets the target's near side, the pre-contact tile
        nearest the expert's start (off every object) and the post-contact tile nearest its end, each leg of
        pre -> contact -> post within 60 degrees of the expert's direction where a tile allows."""
        want = self._want_push(q.target)
        if want is None:
            raise VLMError(f"the oracle cannot locate the target {q.target!r}")
        start, end = want
        way = (end - start)[:2]
        way = way / max(float(np.linalg.norm(way)), 1e-9)
        centre = self._where(q.target)
        centre = start[:2] + way * 0.05 if centre is None else centre[:2]

        def contact_miss(o) -> float:  # off the expert's line, or on the target's far side
            r = np.asarray(o.meaning[:2]) - start[:2]
            behind = float((np.asarray(o.meaning[:2]) - centre) @ way)
            # the near side of the target is preferred (the fingers touch it first), its far side excluded
            return abs(r[0] * way[1] - r[1] * way[0]) / 0.01 + 0.5 * behind / 0.01 + (1e3 if behind > 0.005 else 0.0)

        scores = [contact_miss(o) if o.meaning is not None else 1e9 for o in q.contacts]
        contact = q.contacts[self.pick(scores, noisy)]
        c = np.asarray(contact.meaning[:2])

        def along(a, b) -> bool:  # the leg a -> b keeps within 60 degrees of the expert's direction
            d = np.asarray(b, float)[:2] - np.asarray(a, float)[:2]
            n = float(np.linalg.norm(d))
            return n < 1e-6 or float(d @ way) >= 0.5 * n

        def pre_off(o) -> float:
            return (1e4 if self._on_object(q.frame, o.mark_px) else 0.0) + (0.0 if along(o.meaning, c) else 1e3)

        pre = self._nearest(q.tiles, start, noisy, pre_off)
        post = self._nearest(q.tiles, end, noisy, lambda o: 0.0 if along(c, o.meaning) else 1e3)
        tile = q.tile_of(contact.mark_px)
        return q.reply_model(reasoning=f"Pushing from tile {pre.id} through {contact.id} to tile {post.id} moves the "
                             "target off what the question asks about.", target_keypoint=contact.id,
                             target_tile=tile.id if tile else None, pre_contact_tile=pre.id, post_contact_tile=post.id)

    @answer.register
    def _(self, q: MokaLiftQuestion, noisy: bool):
        kp = self._keypoint(q.keypoints, q.target, noisy)
        return q.reply_model(reasoning=f"Keypoint {kp.id} is a stable place to grasp the target.",
                             grasp_keypoint=kp.id)

    @answer.register
    def _(self, q: MokaGraspQuestion, noisy: bool):
        """The grasp keypoint nearest the expert's grasp; the place — a Q keypoint on the receptacle or a free
        tile, whichever means a point nearer the expert's place."""
        kp = self._keypoint(q.keypoints, q.target, noisy)
        want = self._want_place(q.target)
        place = want if want is not None else np.asarray(kp.meaning.point)
        to = self._nearest((*q.contacts, *q.tiles), place, noisy)
        why = f"Keypoint {kp.id} is a stable place to grasp the target; {to.id} is where it should go."
        if to in q.contacts:
            tile = q.tile_of(to.mark_px)
            return q.reply_model(reasoning=why, grasp_keypoint=kp.id, target_keypoint=to.id,
                                 target_tile=tile.id if tile else None)
        return q.reply_model(reasoning=why, grasp_keypoint=kp.id, pre_contact_tile=to.id)

    # ----------------------------------------------------------- PIVOT-style candidates
    def _pivot_miss(self, q: PivotQuestion):
        """How far a candidate's world meaning is from what the pending step wants, by stage."""
        if q.stage == "push":
            want = self._want_push(q.target)
            return lambda m: (float(np.linalg.norm(np.subtract(m.start, want[0])) + np.linalg.norm(
                np.subtract(m.end, want[1]))) if want is not None else 0.0)
        step = pending_step(self.scene)
        if q.stage in ("grasp", "lift"):
            want = self._want_grasp(q.target)
        elif q.stage == "place":
            want = self._want_place(q.target)
        else:
            want = np.asarray(step.pose.pos) if isinstance(step, MoveCamera) else self._where(q.target)
        want = np.array([0.5, 0.0, 0.0]) if want is None else want
        return lambda m: float(np.linalg.norm(np.asarray(getattr(m, "point", m))[:2] - want[:2]))

    def _pivot(self, q: PivotQuestion, noisy: bool):
        miss = self._pivot_miss(q)
        scores = [miss(o.meaning) if o.meaning is not None else 1e9 for o in q.candidates]
        best = self.pick(scores, noisy)
        rest = [int(i) for i in np.argsort(scores) if i != best][:q.keep - 1]
        picked = [q.candidates[i].id for i in [best, *rest]]
        return q.reply_model(analysis="These circles come closest to the action that reveals what the question "
                             "asks.", points=picked)

    @answer.register
    def _(self, q: PivotQuestion, noisy: bool):
        return self._pivot(q, noisy)

    @answer.register
    def _(self, q: PivotPickQuestion, noisy: bool):  # the final pick: the one of the last three nearest the expert
        return self._pivot(q, noisy)

    # ----------------------------------------------------------- RAIG's example pick
    @answer.register
    def _(self, q: ExampleQuestion, noisy: bool):
        kind = self.scene.annotation.steps[0].kind
        task = self.scene.task.id
        scores = [0.0 if o.meaning["task"] == task else (1.0 if o.meaning["kind"] == kind else 2.0)
                  for o in q.examples]
        chosen = q.examples[self.pick(scores, noisy)]
        return q.reply_model(thought=f"Example {chosen.id} shows the same kind of situation.", example=chosen.id)

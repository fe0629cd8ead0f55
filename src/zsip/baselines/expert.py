"""The ``expert`` method: no VLM; the robot executes the task's oracle annotation with the real primitives.

It is the proof that each task is physically solvable in the benchmark, and
the upper bound the other methods are compared with. The annotation's steps
are the package's actions (``zsip.types``) and run through the same executor
as every method's (``action.run(robot)``); a grasp not fixed in advance (Task
VII's lift after a push) is resolved against the world when its step runs
(:func:`zsip.tasks.base.resolve`: the object's centre where it came to rest,
across its narrower side). After the last step the goal is checked with the
shared visibility test: cam1 from home (or from where the camera was moved
to, for an observe step) with the zoomed view a method's analyser would get
after that step, cam2 in the image it took while the object was held
(judged at that instant, :func:`~zsip.tasks.visibility.goal_visibility`).
A task judged on its state (Task V) is judged on the world at the end.

:func:`run_expert` returns an :class:`~zsip.types.EpisodeOutcome` like the
agent loop's result; ``zsip.eval.episode`` judges it and computes the metrics.
"""

from __future__ import annotations

import time

from zsip.baselines.methods import Method, register_method
from zsip.perception.zoom import region_box, union, zoom
from zsip.robot.base import MotionResult
from zsip.robot.mujoco_robot import MujocoRobot
from zsip.tasks.base import Scene, resolve
from zsip.tasks.visibility import Visibility, goal_visibility
from zsip.types import EpisodeOutcome, Frame, Observation, StepRecord

register_method(Method("expert", "the task's annotation executed by the robot, no VLM (the upper bound)",
                       uses_vlm=False))


def run_expert(scene: Scene, robot: MujocoRobot | None = None, save_frame=None, on_step=None) -> EpisodeOutcome:
    """Execute ``scene``'s annotation and give the expert's verdict.

    ``save_frame(name, frame) -> str`` stores an image and returns its file
    name; ``on_step(record)`` is told of each finished step.
    """
    robot = robot or MujocoRobot(scene.world)
    steps = scene.annotation.steps
    records: list[StepRecord] = []
    start = robot.observe().cam1  # where the objects it moves were: the region its zoomed view shows
    last_end, cam2, status = None, None, "resolved"
    for t, step in enumerate(steps):
        rec, result = _run_step(scene, robot, t, step, save_frame)
        records.append(rec)
        if on_step:
            on_step(rec)
        last_end = result.end_point if result.end_point is not None else last_end
        cam2 = result.cam2 if result.cam2 is not None else cam2
        if not result.ok:
            status = "robot_error"
            break
        if step.kind != "observe" and t < len(steps) - 1:
            robot.home()
    if status == "resolved" and steps[-1].kind != "observe":
        robot.home()
    done, vis = _verdict(scene, robot.observe(detail=True), cam2, start)
    if status == "resolved" and not done:
        status = "goal_not_visible"
    answer = ("done" if scene.task.judged_on == "state" else scene.task.expected_text(scene)) if done else None
    return EpisodeOutcome(status, answer, records, last_end, visibility=None if vis is None else vis.to_dict())


def _run_step(scene: Scene, robot: MujocoRobot, t: int, step, save_frame) -> tuple[StepRecord, MotionResult]:
    """One annotation step, resolved against the world now, run and recorded."""
    images = {"cam1": _save(save_frame, f"step{t}_cam1", robot.observe().cam1)}
    action = resolve(scene, step)
    t_step = time.perf_counter()
    result = action.run(robot)
    rec = StepRecord(t=t, action=action.to_dict(), executed=result.ok, outcome=result.describe(), images=images)
    rec.analysis = {"path_length_m": round(result.path_length_m, 4), "sim_s": round(result.duration_s, 3),
                    "wall_s": round(time.perf_counter() - t_step, 3),
                    "failure": result.failure.value if result.failure else None}
    if result.cam2 is not None:
        rec.images["cam2"] = _save(save_frame, f"step{t}_cam2", result.cam2)
    return rec, result


def _verdict(scene: Scene, obs: Observation, cam2: Frame | None, start: Frame) -> tuple[bool, Visibility | None]:
    """Whether the expert reached its goal, and the visibility verdict it rests on (None for a state task).

    cam1 is judged with the zoomed view a method's analyser gets after an
    action (:mod:`zsip.agent.loop`): the native image around where the moved
    objects were and are, or, after a camera move, around the image centre
    (where the camera was aimed).
    """
    task = scene.task
    if task.judged_on == "state":
        return bool(scene.evaluate(None)), None
    if task.goal.camera == "cam1":
        if scene.annotation.steps[-1].kind == "observe":
            h, w = obs.cam1.rgb.shape[:2]
            box = (w / 3, h / 3, 2 * w / 3, 2 * h / 3)
        else:
            moved = scene.annotation.moved
            box = union(*(region_box(f.mask(n)) for f in (start, obs.cam1) for n in moved))
        views = [zoom(obs.detail, obs.cam1, box)] if box is not None and obs.detail is not None else []
        vis = goal_visibility(scene.world, scene.goal, obs.cam1, views=views)
        return vis.visible, vis
    frame = cam2
    if frame is None:  # nothing was ever held up to cam2
        return False, None
    vis = goal_visibility(scene.world, scene.goal, frame)  # a text goal with its words, for the OCR
    return vis.visible, vis


def _save(save_frame, name: str, frame: Frame) -> str | None:
    return save_frame(name, frame) if save_frame else None

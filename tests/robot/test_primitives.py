"""The four interaction modes on the simulated Panda, physically: real pushes, grasps, lifts, camera moves."""

import numpy as np
import pytest

from zsip.robot.base import Failure
from zsip.robot.mujoco_robot import MujocoRobot
from zsip.sim import objects as lib
from zsip.sim.poses import observe_pose
from zsip.sim.world import CAM2_HOLD_POINT, Placed, World
from zsip.tasks import build_scene
from zsip.tasks.base import closing_yaw, push_through
from zsip.tasks.visibility import goal_visibility


def _up_tilt_deg(world, name):
    R = world.data.body(name).xmat.reshape(3, 3)
    return float(np.degrees(np.arccos(np.clip(R[2, 2], -1, 1))))


def test_push_moves_the_eraser_along_the_line_without_toppling_it():
    w = World([Placed(lib.eraser("TEXT"), (0.48, 0.02, 0.0), 0.3)])
    robot = MujocoRobot(w)
    p0 = np.array(w.object_pose("eraser").pos)
    direction = np.array([-np.sin(0.3), np.cos(0.3)])  # across the long side
    start, end = push_through(p0, direction, 0.025, 0.015, travel=0.08)
    result = robot.push(start, end)
    assert result.ok, result.describe()
    w.step(0.5)
    moved = (np.array(w.object_pose("eraser").pos) - p0)[:2]
    assert moved @ direction >= 0.05
    angle = np.degrees(np.arccos(moved @ direction / np.linalg.norm(moved)))
    assert angle < 20
    assert _up_tilt_deg(w, "eraser") < 10  # still lying flat
    assert result.path_length_m > 0.08 and result.end_point is not None


def test_pick_and_place_lands_the_blue_block_upright_within_2cm():
    scene = build_scene("task4", 1)
    w = scene.world
    robot = MujocoRobot(w)
    block = w.object_pose("blue_block")
    grasp = (block.pos[0], block.pos[1], block.pos[2] + 0.02)
    place = (0.42, -0.14, 0.0)
    result = robot.pick_and_place(grasp, closing_yaw(w, "blue_block"), place)
    assert result.ok, result.describe()
    robot.home()
    w.step(0.5)
    landed = np.array(w.object_pose("blue_block").pos)
    assert np.linalg.norm(landed[:2] - place[:2]) < 0.02
    assert abs(landed[2] - place[2]) < 0.005
    assert _up_tilt_deg(w, "blue_block") < 5


def test_lift_shows_the_eraser_underside_to_cam2_and_is_judged_after_it_is_put_back():
    scene = build_scene("task6", 2)
    w, goal = scene.world, scene.task.goal
    held = {}

    def while_held(world):  # the verdict while the eraser is held still at cam2's hold point
        b = world.data.body("eraser")
        if (robot.held and "vis" not in held and np.linalg.norm(b.xipos - CAM2_HOLD_POINT) < 0.01
                and np.linalg.norm(b.cvel) < 1e-3):
            held["vis"] = goal_visibility(world, goal)

    robot = MujocoRobot(w, on_step=while_held)
    p = w.object_pose("eraser").pos
    result = robot.lift_to_camera((p[0], p[1], p[2] + 0.0125), closing_yaw(w, "eraser"))
    assert result.ok, result.describe()
    assert result.cam2 is not None and result.cam2.state is not None
    assert result.cam2.mask("eraser/text").sum() > 5000  # the text face fills a good part of cam2's image
    # the eraser was put back down on the table, lying flat
    w.step(0.5)
    assert w.object_pose("eraser").pos[2] < 0.005
    assert _up_tilt_deg(w, "eraser") < 10
    # judged now, the cam2 frame taken while held gets the verdict it got while held
    now = w.snapshot()
    after = goal_visibility(w, goal, result.cam2)
    assert held["vis"].visible and after.visible
    assert after.facing == held["vis"].facing and abs(after.fraction - held["vis"].fraction) < 0.02
    assert abs(after.unoccluded_px - held["vis"].unoccluded_px) < 0.02 * held["vis"].unoccluded_px
    assert w.snapshot().same_as(now)  # and the world is exactly as it was
    assert w.object_pose("eraser").pos[2] < 0.005


@pytest.mark.parametrize("roll", [0.0, 35.0, -35.0])
def test_move_camera_reaches_the_observe_pose_within_1cm_and_3deg(roll):
    w = World([])
    robot = MujocoRobot(w)
    target = observe_pose((0.42, 0.08, 0.0), roll, height=0.35)
    result = robot.move_camera(target)
    assert result.ok, result.describe()
    got = w.camera_info("cam1").T_base_cam
    want = target.matrix()
    assert np.linalg.norm(got[:3, 3] - want[:3, 3]) < 0.01
    angle = np.degrees(np.arccos(np.clip((np.trace(got[:3, :3].T @ want[:3, :3]) - 1) / 2, -1, 1)))
    assert angle < 3.0
    # the optical axis really is tilted by the roll
    tilt = np.degrees(np.arccos(-got[2, 2]))
    assert tilt == pytest.approx(abs(roll), abs=3.0)


def test_planner_goes_around_an_obstacle():
    wall = lib.ObjectSpec("wall", "a board on edge", (lib.Part("box", (0.02, 0.08, 0.15), (0, 0, 0.15)),), 1.0, 0.3,
                          static=True)
    w = World([Placed(wall, (0.45, 0.0, 0.0))])
    robot = MujocoRobot(w)
    assert robot.move_tcp((0.45, -0.22, 0.15)).ok
    q_a = w.arm_joints
    goal = robot.ik.solve(_tcp_target(robot, (0.45, 0.22, 0.15)), q_a)
    assert goal.ok
    robot.checker.sync(w.data.qpos)
    straight = [q_a + s * (goal.q - q_a) for s in np.linspace(0, 1, 50)]
    assert any(robot.checker.contacts(q) for q in straight), "the straight joint path should hit the wall"
    result = robot.move_tcp((0.45, 0.22, 0.15))
    assert result.ok, result.describe()
    assert np.linalg.norm(np.subtract(robot.ee_position, (0.45, 0.22, 0.15))) < 0.005
    assert not any(c for c in w.data.contact[: w.data.ncon]
                   if "wall" in (w.model.geom(c.geom1).name + w.model.geom(c.geom2).name))
    # the TCP went over or around the board, not through it: it travelled further than the straight 0.44 m
    assert result.path_length_m > 0.5


def _tcp_target(robot, pos):
    from zsip.robot.kinematics import pose_matrix, top_down

    return pose_matrix(pos, top_down(0.0))


def test_unreachable_and_out_of_bounds_targets_return_failures():
    w = World([])
    robot = MujocoRobot(w)
    far = robot.move_tcp((0.84, 0.54, 0.05))
    assert not far.ok and far.failure in (Failure.UNREACHABLE, Failure.PLANNING_FAILED)
    assert "no joint solution" in far.reason or "path" in far.reason
    low = robot.push((0.45, 0.0, 0.002), (0.55, 0.0, 0.002))
    assert not low.ok and low.failure is Failure.OUT_OF_BOUNDS and "minimum" in low.reason
    outside = robot.pick_and_place((1.2, 0.0, 0.02), 0.0, (0.4, 0.0, 0.0))
    assert not outside.ok and outside.failure is Failure.OUT_OF_BOUNDS
    empty = robot.pick_and_place((0.5, 0.1, 0.015), 0.0, (0.4, 0.0, 0.0))
    assert not empty.ok and empty.failure is Failure.GRASP_FAILED and "nothing" in empty.reason
    assert robot.home().ok  # the robot is still usable after failures


def test_path_length_of_a_straight_line_matches_its_length():
    w = World([])
    robot = MujocoRobot(w)
    assert robot.move_tcp((0.40, -0.10, 0.20)).ok
    w.step(0.3)
    before = robot.path_length
    result = robot.move_line((0.60, -0.10, 0.20))
    assert result.ok, result.describe()
    travelled = robot.path_length - before
    assert travelled == pytest.approx(0.20, rel=0.05)


@pytest.mark.parametrize("start, end", [((0.277, 0.007), (0.361, 0.104)),  # out from right by the base
                                        ((0.332, 0.035), (0.243, 0.113))])  # in towards it
def test_a_push_beside_the_base_is_followed_through_the_folded_arms_posture_change(start, end):
    """By the base the folded arm's joints 1 and 3 line up: the hand stays on the line while they swing round."""
    d = np.subtract(end, start) / np.linalg.norm(np.subtract(end, start))
    centre = np.array(start) + 0.045 * d  # a 3 cm block, its near side 3 cm after the start
    w = World([Placed(lib.block("cube", lib.RED, (0.03, 0.03, 0.03)), (*centre, 0.0), float(np.arctan2(d[1], d[0])))])
    robot = MujocoRobot(w)
    result = robot.push((*start, 0.015), (*end, 0.015))
    assert result.ok, result.describe()
    w.step(0.3)
    moved = np.subtract(w.object_pose("cube").pos[:2], centre)
    assert moved @ d > 0.05


def test_fingers_that_land_on_the_target_at_the_push_start_come_down_further_back_or_say_what_they_landed_on():
    """P on an unseen part of the target (beyond the image's edge, under an overhang): the guarded descent stops
    on it, the fingers come down again 1 cm further back, and push; where every place up to 3 cm back is on it,
    the push fails BLOCKED and names it."""
    slab = lib.block("slab", lib.RED, (0.10, 0.10, 0.02))  # lower than the hand: pushed with the fingers
    w = World([Placed(slab, (0.55, 0.0, 0.0), 0.0)])
    robot = MujocoRobot(w)
    p0 = np.array(w.object_pose("slab").pos)
    result = robot.push((0.598, 0.0, 0.015), (0.45, 0.0, 0.015))  # P 2 mm inside its far edge: on its top
    assert result.ok, result.describe()
    assert result.details["start_backed_m"] == pytest.approx(0.02)  # 1 cm back still lands on its edge
    w.step(0.3)
    assert p0[0] - w.object_pose("slab").pos[0] > 0.08
    w = World([Placed(slab, (0.55, 0.0, 0.0), 0.0)])
    robot = MujocoRobot(w)
    on_top = robot.push((0.55, 0.0, 0.015), (0.40, 0.0, 0.015))  # P on its middle: 3 cm back is still on it
    assert not on_top.ok and on_top.failure is Failure.BLOCKED
    assert on_top.touched == ("slab",) and "came down on slab" in on_top.reason

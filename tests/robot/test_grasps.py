"""Every option offered is executable (issue 13): grasps of thin objects, keypoints boxed in by neighbours, objects
too wide for the hand, failures that name what they touched, camera moves that look where they were aimed."""

import numpy as np
import pytest

from zsip.agent.parsing import ObserveChoice
from zsip.agent.policy import PolicyError
from zsip.eval.choices import ChoiceBench, free_place_cells
from zsip.perception.to3d import plan_grasp
from zsip.robot.base import Failure, SafetyLimits
from zsip.robot.mujoco_robot import MujocoRobot
from zsip.sim import objects as lib
from zsip.sim.world import Placed, World
from zsip.tasks.base import closing_yaw
from zsip.types import Lift, MoveCamera, PickPlace


def _tilt_deg(world, name):
    R = world.data.body(name).xmat.reshape(3, 3)
    return float(np.degrees(np.arccos(np.clip(R[2, 2], -1, 1))))


def test_a_thin_box_is_gripped_from_its_foot_and_put_down_within_2cm():
    """A 1.4 cm box of paper clips: the TCP goes below the 1.2 cm general floor, the fingertips just over the table."""
    w = World([Placed(lib.paperclip_box(), (0.47, 0.05, 0.0), 0.4)])
    robot = MujocoRobot(w)
    frame = robot.observe().cam1
    mask = frame.mask("paperclip_box")
    ys, xs = np.nonzero(mask)
    plan = plan_grasp((xs.mean(), ys.mean()), "centroid", frame, mask)
    assert plan.ok, plan.reason
    assert SafetyLimits().min_grasp_tcp_height <= plan.point[2] < SafetyLimits().min_tcp_height
    assert plan.width_m == pytest.approx(0.04, abs=0.006)  # closing across its 4 cm side
    place = (0.42, -0.12, 0.0)
    result = robot.pick_and_place(plan.point, plan.yaw, place)
    assert result.ok, result.describe()
    robot.home()
    w.step(0.3)
    landed = np.array(w.object_pose("paperclip_box").pos)
    assert np.linalg.norm(landed[:2] - np.array(place[:2])) < 0.02
    assert landed[2] < 0.003 and _tilt_deg(w, "paperclip_box") < 5


def test_task1_the_eraser_is_grasped_off_the_box_and_placed_at_a_free_cell_with_every_keypoint():
    bench = ChoiceBench("task1", 0)
    q, label = bench.question("grasp", "eraser")
    assert label == "eraser" and len(q.keypoints) >= 3
    mask = bench.step("grasp", "eraser").target()[0]
    (gx, gy), = free_place_cells(q, bench.obs.cam1, mask, 1)
    for opt in q.keypoints:
        action = PickPlace(opt.meaning.point, opt.meaning.yaw, q.place_point(gx, gy), label)
        rec = bench.run(bench.record("grasp", label, opt.id), action)
        assert rec.success, (opt.id, rec.failure, rec.reason, rec.error_m)
        assert rec.error_m < 0.02 and rec.goal_visible  # put down where asked; the box of clips is uncovered
    bench.close()


def test_task7_the_eraser_between_two_blocks_is_lifted_at_an_offered_keypoint():
    """The fingers cannot close across the eraser between the blocks (4 mm gaps): its keypoints move to its free ends."""
    bench = ChoiceBench("task7", 0)
    q, label = bench.question("lift", "eraser")
    centre = np.array(bench.world.object_pose("eraser").pos[:2])
    results = []
    for opt in q.keypoints:
        assert np.linalg.norm(np.array(opt.meaning.point[:2]) - centre) > 0.03  # no grasp between the blocks
        rec = bench.run(bench.record("lift", label, opt.id), Lift(opt.meaning.point, opt.meaning.yaw, label))
        assert rec.failure in (None, *(f.value for f in Failure), "no_effect"), rec.failure  # typed, always
        results.append(rec)
    assert any(r.success and r.goal_visible for r in results), [(r.option, r.failure, r.reason) for r in results]
    assert not any(r.others_moved for r in results if r.success)  # neither block was dragged along
    bench.close()


def test_a_grasp_whose_fingers_land_on_the_neighbours_fails_blocked_and_names_them():
    """The grasp a keypoint no longer offers (centre, across, between the blocks): the cause names the blocks."""
    bench = ChoiceBench("task7", 0)
    w = bench.world
    p = w.object_pose("eraser").pos
    result = bench.robot.lift_to_camera((p[0], p[1], 0.013), closing_yaw(w, "eraser"))
    assert not result.ok and result.failure is Failure.BLOCKED, result.describe()
    assert result.touched and set(result.touched) <= {"red_block", "yellow_block"}
    assert any(name in result.reason for name in result.touched)
    assert "ran into" in result.describe()
    bench.close()


def test_an_object_wider_than_the_open_fingers_is_not_offered_for_grasp_or_lift():
    bench = ChoiceBench("task2", 0)
    for kind in ("grasp", "lift"):
        with pytest.raises(PolicyError, match="cannot be grasped: too wide"):
            bench.question(kind, "tin")
    q, _ = bench.question("push", "tin")  # it can still be pushed
    assert q.lines
    bench.close()


@pytest.mark.parametrize("choice", [(2.5, 2.5, 0, 0), (2.5, 2.5, 0, 1), (3.3, 1.7, 0, 2), (2.0, 3.0, 1, 2)])
def test_a_camera_move_is_centred_on_the_point_it_was_aimed_at_within_2cm(choice):
    bench = ChoiceBench("task2", 0)
    q, _ = bench.question("observe")
    gx, gy, layer, orient = choice
    action = q.resolve(ObserveChoice(vertex_x=gx, vertex_y=gy, vertex_z=layer, orient_x=orient)).action
    assert isinstance(action, MoveCamera) and action.look_at is not None
    assert action.look_at[2] == pytest.approx(q.cube.LAYERS_M[layer], abs=0.005)
    result = action.run(bench.robot)
    assert result.ok, result.describe()
    T = bench.world.camera_info("cam1").T_base_cam
    d = np.asarray(action.look_at) - T[:3, 3]
    miss = np.linalg.norm(d - (d @ T[:3, 2]) * T[:3, 2])
    assert miss < 0.02
    tilt = np.degrees(np.arccos(-T[2, 2]))
    assert tilt == pytest.approx((0, 35, 35)[orient], abs=3)
    # and the point is in the middle of the image
    px = bench.world.camera_info("cam1").project(np.asarray(action.look_at)[None])[0]
    assert np.linalg.norm(px - (319.5, 239.5)) < 30
    bench.close()


@pytest.mark.parametrize("choice", [(5.0, 5.0, 0, 1), (0.0, 1.7, 2, 2)])
def test_a_tilted_view_beyond_the_arms_reach_leans_towards_the_vertical_about_its_point(choice):
    """Tilted 35 degrees across the table's far (near) edge the camera would stand beyond the arm's reach (in the
    base): it looks at the same point from a steeper view, still centred on it."""
    bench = ChoiceBench("task2", 0)
    q, _ = bench.question("observe")
    gx, gy, layer, orient = choice
    action = q.resolve(ObserveChoice(vertex_x=gx, vertex_y=gy, vertex_z=layer, orient_x=orient)).action
    result = action.run(bench.robot)
    assert result.ok, result.describe()
    assert result.details["tilt_asked_deg"] == pytest.approx(35, abs=1)
    assert result.details["tilt_deg"] < 30
    T = bench.world.camera_info("cam1").T_base_cam
    assert np.degrees(np.arccos(-T[2, 2])) == pytest.approx(result.details["tilt_deg"], abs=3)
    d = np.asarray(action.look_at) - T[:3, 3]
    assert d @ T[:3, 2] > 0.2 and np.linalg.norm(d - (d @ T[:3, 2]) * T[:3, 2]) < 0.02
    px = bench.world.camera_info("cam1").project(np.asarray(action.look_at)[None])[0]
    assert np.linalg.norm(px - (319.5, 239.5)) < 30
    bench.close()


def test_a_stapler_held_by_its_end_turns_in_the_fingers_and_the_grasp_says_so():
    """Held 4.7 cm off its middle by its low base, the fingers 16 degrees off square, its weight turns it about the
    closing axis: a grasp failure with the cause, not a silent misplacement; the planner takes a keypoint at its end
    in towards the middle instead."""
    w = World([Placed(lib.stapler(), (0.47, 0.05, 0.0), 0.0)])
    robot = MujocoRobot(w)
    frame = robot.observe().cam1
    result = robot.pick_and_place((0.423, 0.05, 0.018), np.radians(106), (0.42, -0.12, 0.0))
    assert not result.ok and result.failure is Failure.GRASP_FAILED, result.describe()
    assert "turned" in result.reason and result.touched == ("stapler",)
    mask = frame.mask("stapler")
    ys, xs = np.nonzero(mask)
    end = (float(xs[np.argmax(ys)]), float(ys.max()))  # its end nearest the robot, at the image's bottom
    plan = plan_grasp(end, "boundary", frame, mask)
    middle = np.array([0.47, 0.05])  # where it stood when the image was taken
    assert plan.ok and np.linalg.norm(np.array(plan.point[:2]) - middle) <= 0.035, plan

"""The object library: every object builds, rests still, looks like itself (a mesh and texture of its own), and
can be moved by the expert's primitives; the meshes are closed the right way out."""

import numpy as np
import pytest

from zsip.robot.mujoco_robot import MujocoRobot
from zsip.sim import meshes as M
from zsip.sim import objects as lib
from zsip.sim.world import HIDDEN_GROUP, Look, Placed, World, WorldConfig
from zsip.tasks.base import closing_yaw, footprint, push_through

LIBRARY = lib.library()
MOVABLE = [n for n, s in LIBRARY.items() if not s.static]
#: how the expert's primitives move each object: a top-down grasp where it fits the open gripper, else a push
GRASPED = {"eraser", "paperclip_box", "lego_brick", "pen_drive", "blue_block", "green_structure", "pencil", "stapler",
           "orange_block"}
AT = (0.46, 0.04, 0.0)
YAW = 0.3


def test_every_object_builds_in_one_scene_and_shows_its_own_look():
    placed = [Placed(s, (0.25 + 0.12 * (i % 5), -0.3 + 0.15 * (i // 5), 0.0)) for i, s in enumerate(LIBRARY.values())]
    w = World(placed, WorldConfig(shadows=False))
    m = w.model
    for name, spec in LIBRARY.items():
        geoms = np.flatnonzero(m.geom_bodyid == m.body(name).id)
        shown = [g for g in geoms if m.geom_group[g] != HIDDEN_GROUP]
        assert shown, name
        # a look of its own: a mesh or a texture on what is drawn, not bare primitives in flat colours
        assert any(m.geom_type[g] == 7 or m.mat_texid[m.geom_matid[g]].max() >= 0 for g in shown), name
        assert spec.description and spec.height > 0
    img = w.render_alone("strawberry")
    assert img.shape == (480, 640, 3) and img.std() > 10
    w.close()


def test_the_paper_objects_keep_their_collision_sizes():
    """The looks are meshes over the collision shapes the grasps and pushes were tuned on (issue 15 keeps them)."""
    eraser = [p for p in lib.eraser().parts if p.collide]
    assert [tuple(round(v, 4) for v in p.size) for p in eraser] == [(0.06, 0.025, 0.0115), (0.06, 0.025, 0.001)]
    box = [p for p in lib.paperclip_box().parts if p.collide]
    assert [p.size for p in box] == [(0.045, 0.02, 0.007)]
    drive = [p.size for p in lib.pen_drive().parts if p.collide]
    assert drive == [(0.0205, 0.01, 0.0045), (0.0065, 0.0065, 0.0025)]


@pytest.mark.parametrize("name", MOVABLE)
def test_every_object_rests_still_where_it_is_put(name):
    w = World([Placed(LIBRARY[name], AT, YAW)], WorldConfig(shadows=False))
    p0 = np.array(w.object_pose(name).pos)
    w.step(1.0)
    drift = float(np.linalg.norm(np.array(w.object_pose(name).pos) - p0))
    assert drift < 5e-5, f"{name} drifted {drift * 1000:.3f} mm in 1 s"  # settles as the bare scenes did
    assert w.penetrations() == []
    w.close()


@pytest.mark.parametrize("name", MOVABLE)
def test_every_object_can_be_grasped_or_pushed_by_the_primitives(name):
    w = World([Placed(LIBRARY[name], AT, YAW)], WorldConfig(shadows=False))
    robot = MujocoRobot(w)
    p0 = np.array(w.object_pose(name).pos)
    if name in GRASPED:
        grasp = (p0[0], p0[1], p0[2] + LIBRARY[name].height / 2)
        place = (p0[0] - 0.06, p0[1] - 0.08, 0.0)
        result = robot.pick_and_place(grasp, closing_yaw(w, name), place)
        assert result.ok, result.describe()
        robot.home()
        w.step(0.3)
        landed = np.array(w.object_pose(name).pos)
        assert np.linalg.norm(landed[:2] - np.array(place[:2])) < 0.03, landed
    else:
        _, width = footprint(w, name)
        across = np.array([-np.sin(YAW), np.cos(YAW)])  # across its length, towards the robot's left
        z = 0.015 if LIBRARY[name].height > 0.01 else 0.012  # coins: the fingertips' lowest pass, 3 mm up
        start, end = push_through(p0, across, width / 2, z, travel=0.07)
        result = robot.push(start, end)
        assert result.ok, result.describe()
        w.step(0.3)
        moved = (np.array(w.object_pose(name).pos) - p0)[:2]
        assert moved @ across > 0.03, f"{name} moved {moved} along {across}"
    w.close()


def test_box_and_lathe_meshes_face_outwards():
    for mesh in (M.box((0.02, 0.01, 0.005)), M.lathe([(0.0, 0.0), (0.01, 0.0), (0.01, 0.02), (0.0, 0.02)], 12)):
        v, f = mesh.vertices, mesh.faces
        centre = v.mean(0)
        fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
        out = v[f].mean(1) - centre
        area = np.linalg.norm(fn, axis=1) > 1e-12
        assert np.all(np.einsum("ij,ij->i", fn[area], out[area]) > 0)
        # the given normals agree with the winding
        assert np.all(np.einsum("ij,ij->i", mesh.normals[f[area, 0]], fn[area]) > 0)


def test_a_look_is_drawn_from_its_seed_and_varies_between_seeds():
    a = Look.draw(np.random.default_rng(3))
    assert a == Look.draw(np.random.default_rng(3))
    looks = [Look.draw(np.random.default_rng(s)) for s in range(12)]
    assert len({lk.table for lk in looks}) >= 3 and len({lk.fill_pos for lk in looks}) == 12
    fixed = Look.draw(np.random.default_rng(3), vary_sun_direction=False)
    assert fixed.sun_dir == Look().sun_dir and fixed.table == a.table  # the same draws either way


def test_distractors_of_every_kind_take_seeded_colours_and_blocks_avoid_the_tasks_colours():
    rng = np.random.default_rng(0)
    for kind in lib.DISTRACTORS:
        specs = lib.distractor(kind, rng)
        assert specs and all(s.description for s in specs)
    colours = {lib.distractor("block", np.random.default_rng(s), exclude_colours={"red", "blue"})[0].name
               for s in range(30)}
    assert len(colours) >= 3 and not {"red_block", "blue_block"} & colours

"""The world as built: home pose, camera conventions, depth, segmentation, errors."""

import numpy as np
import pytest

from zsip.errors import UnknownNameError, ZsipError
from zsip.sim import objects as lib
from zsip.sim.world import ARM_JOINTS, FIRST_OBJECT_LABEL, FIXED_LABELS, HOME_CAM1_POS, HOME_JOINTS, Placed, World


@pytest.fixture(scope="module")
def world():
    w = World([Placed(lib.eraser("HELLO"), (0.50, 0.05, 0.0), 0.4), Placed(lib.tin(), (0.40, -0.10, 0.0))])
    yield w
    w.close()


def test_home_pose_puts_cam1_above_the_table_looking_down(world):
    cam = world.camera_info("cam1")
    assert np.allclose(cam.T_base_cam[:3, 3], HOME_CAM1_POS, atol=0.002)
    optical_axis = cam.T_base_cam[:3, 2]
    assert np.degrees(np.arccos(-optical_axis[2])) < 0.5
    # image up (-y of the optical frame) is the far side of the table (+x)
    assert -cam.T_base_cam[0, 1] > 0.99


def test_cam1_intrinsics_match_a_58_degree_realsense(world):
    cam = world.camera_info("cam1")
    assert (cam.width, cam.height) == (640, 480)
    assert cam.fovy_deg == pytest.approx(58.0, abs=1e-6)
    assert cam.K[0, 0] == pytest.approx(433.0, abs=1.0)


def test_projection_lands_on_the_object_and_depth_is_its_distance(world):
    frame = world.render("cam1")
    eraser = world.object_pose("eraser")
    top = np.array(eraser.pos) + [0, 0, world.objects["eraser"].height]
    u, v = frame.camera.project(top)[0]
    assert frame.labels[frame.seg[int(round(v)), int(round(u))]] == "eraser"
    expected = frame.camera.T_base_cam[2, 3] - top[2]
    assert frame.depth[int(round(v)), int(round(u))] == pytest.approx(expected, abs=0.002)
    assert frame.depth.dtype == np.float32 and frame.rgb.dtype == np.uint8


def test_segmentation_names_the_scene_parts(world):
    frame = world.render("cam1", depth=False)
    seen = {frame.labels[i] for i in np.unique(frame.seg)}
    assert {"table", "marker", "eraser", "tin"} <= seen
    assert "eraser/text" in frame.labels  # a label of its own, though face down now


def test_labels_start_with_the_fixed_ones_then_the_objects(world):
    assert tuple(world.labels[:FIRST_OBJECT_LABEL]) == FIXED_LABELS
    assert world.labels[FIRST_OBJECT_LABEL:FIRST_OBJECT_LABEL + 2] == ["eraser", "tin"]


def test_arm_and_finger_qpos_addresses_are_public(world):
    assert len(world.arm_qadr) == len(ARM_JOINTS) and len(world.finger_qadr) == 2
    assert np.allclose(world.data.qpos[world.arm_qadr], HOME_JOINTS)
    world.arm_qadr[:] = 0  # a copy: the world's own addresses stay
    assert np.allclose(world.arm_joints, HOME_JOINTS)


def test_cam2_sees_the_hold_point():
    w = World([])
    from zsip.sim.world import CAM2_HOLD_POINT

    uv = w.camera_info("cam2").project(np.array(CAM2_HOLD_POINT))[0]
    assert np.allclose(uv, (319.5, 239.5), atol=1.0)
    assert w.render("cam2").depth is None


def test_unknown_names_list_the_valid_ones(world):
    with pytest.raises(UnknownNameError, match="valid objects: eraser, marker, tin"):
        world.object_pose("sponge")
    with pytest.raises(UnknownNameError, match="valid cameras: cam1, cam2"):
        world.render("cam3")
    with pytest.raises(ZsipError, match="fixed to the table"):
        World([Placed(lib.paper_sheet("A"), (0.4, 0, 0))]).set_object_pose("paper", (0.4, 0.1, 0))


def test_duplicate_object_names_are_refused():
    with pytest.raises(ZsipError, match="repeated: tin"):
        World([Placed(lib.tin(), (0.4, 0, 0)), Placed(lib.tin(), (0.5, 0, 0))])


def test_text_is_readable_on_the_eraser_underside_from_below():
    """The underside texture is pre-mirrored: seen from below it reads left to right (darker ink on the left half
    for a word starting with a wide letter is too weak a test, so compare against the mirrored drawing)."""
    from zsip.sim import textures

    img = textures.text_image("LEFT", (0.12, 0.05), mirror=True)
    plain = textures.text_image("LEFT", (0.12, 0.05))
    assert np.array_equal(img, plain[:, ::-1])
    assert not np.array_equal(img, plain)


def test_a_lone_world_keeps_its_grown_detail_buffer_and_renders_the_same_pixels(world):
    """Alone in the process a world keeps the offscreen buffer grown between detail frames; with a second
    world rendering it gives the memory back after each; the pixels are the same either way."""
    from zsip.sim import world as world_module

    small = world.render_rgb("cam1")
    detail = world.render_rgb("cam1", scale=2)
    assert detail.shape == (960, 1280, 3)
    lone = len(world_module._RENDERING) == 1
    assert world._grown == ((1280, 960) if lone else None)
    assert np.array_equal(world.render_rgb("cam1"), small)  # the scale-1 image from inside the grown buffer
    other = World([Placed(lib.tin(), (0.40, -0.10, 0.0))])
    try:
        other.render_rgb("cam1", scale=2)
        assert np.array_equal(world.render_rgb("cam1", scale=2), detail)
        assert world._grown is None and other._grown is None  # two rendering: each shrinks after its frame
    finally:
        other.close()
    assert other not in world_module._RENDERING


def test_worlds_sharing_the_process_context_render_their_own_scene_in_any_order_and_from_any_thread(world):
    """With EGL every world of a process renders on one OpenGL context (each into its own buffer): frames
    interleaved between worlds, and taken on other threads at once, are the frames each takes alone."""
    from concurrent.futures import ThreadPoolExecutor

    from zsip.sim import world as world_module

    assert world_module._GL.shared()  # the tests run with MUJOCO_GL=egl
    alone = world.render("cam1")
    other = World([Placed(lib.tin(), (0.45, 0.05, 0.0)), Placed(lib.eraser("OTHER"), (0.40, -0.08, 0.0), 1.0)])
    try:
        theirs = other.render("cam1")
        other.render_rgb("cam2")
        again = world.render("cam1")  # the other world rendered last: its buffer was the one bound
        for a, b in ((alone, again), (theirs, other.render("cam1"))):
            assert np.array_equal(a.rgb, b.rgb) and np.array_equal(a.seg, b.seg) and np.array_equal(a.depth, b.depth)
        assert not np.array_equal(alone.rgb, theirs.rgb)
        with ThreadPoolExecutor(2) as pool:
            frames = list(pool.map(lambda w: [w.render("cam1") for _ in range(3)], [world, other] * 2))
        for k, fs in enumerate(frames):
            ref = alone if k % 2 == 0 else theirs
            assert all(np.array_equal(f.rgb, ref.rgb) and np.array_equal(f.seg, ref.seg) for f in fs)
    finally:
        other.close()

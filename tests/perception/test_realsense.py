"""The RealSense path through the SDK's own ``rs.software_device``: frames in, zsip Frames out, no hardware.

The real librealsense code runs: the software device's sensors and
streams, the syncer, ``rs.align`` to the colour stream, the depth units a
frame carries and the colour profile's intrinsics.
"""

import numpy as np
import pytest

rs = pytest.importorskip("pyrealsense2", reason="the lab extra (pyrealsense2) is not installed")

from zsip.perception.camera import PoseSource  # noqa: E402
from zsip.perception.realsense import (  # noqa: E402
    PipelineSource,
    RealSenseCamera,
    RealSenseError,
    SoftwareRealSense,
    list_serials,
    simulated_realsense,
)

K = np.array([[610.0, 0.0, 318.2], [0.0, 611.5, 242.7], [0.0, 0.0, 1.0]])


def _pose():
    T = np.eye(4)
    T[:3, 3] = [0.45, 0.0, 0.5]
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])
    return T


@pytest.mark.parametrize("units", [0.001, 0.0001])
def test_a_frame_in_gives_a_frame_with_the_colour_intrinsics_and_the_depth_scale(units):
    src = SoftwareRealSense(K, (640, 480), depth_units=units, serial="123622270136")
    cam = RealSenseCamera(PoseSource.fixed_at(_pose()), source=src)
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 255, (480, 640, 3), dtype=np.uint8)
    depth = np.full((480, 640), 0.5, np.float32)
    depth[100:200, 300:400] = 0.4321
    depth[0, 0] = np.nan  # no depth
    src.push(rgb, depth)
    src.push(rgb, depth)  # the syncer pairs depth and colour from the second frameset on
    frame = cam.capture()
    cam.close()
    assert frame.camera.K == pytest.approx(K)
    assert (frame.camera.width, frame.camera.height) == (640, 480)
    assert cam.depth_scale == pytest.approx(units, rel=1e-6)
    assert np.array_equal(frame.rgb, rgb)
    assert frame.depth.dtype == np.float32 and frame.depth.shape == (480, 640)
    assert frame.depth[150, 350] == pytest.approx(0.4321, abs=units)
    assert frame.depth[400, 50] == pytest.approx(0.5, abs=units)
    assert np.isnan(frame.depth[0, 0])  # z16 0 ("no depth") becomes NaN
    assert np.allclose(frame.camera.T_base_cam, _pose())
    assert frame.labels == ["background"] and not frame.seg.any()  # a real camera: no segmentation


def test_depth_at_another_resolution_is_aligned_to_colour_by_the_sdk():
    """A D4xx's depth stream is not the colour stream: the SDK's rs.align resamples it onto colour pixels."""
    dK = K.copy()
    dK[:2] /= 2
    src = SoftwareRealSense(K, (640, 480), depth_K=dK, depth_size=(320, 240))
    cam = RealSenseCamera(_pose(), source=src)
    depth = np.full((240, 320), 0.6, np.float32)
    depth[:, 160:] = 0.3  # a step: the right half nearer
    rgb = np.zeros((480, 640, 3), np.uint8)
    for _ in range(2):
        src.push(rgb, depth)
    frame = cam.capture()
    cam.close()
    assert frame.depth.shape == (480, 640)
    assert np.nanmedian(frame.depth[:, :300]) == pytest.approx(0.6, abs=1e-3)
    assert np.nanmedian(frame.depth[:, 340:]) == pytest.approx(0.3, abs=1e-3)


def test_simulator_frames_through_the_sdk_match_the_simulator():
    from zsip.sim.world import World

    world = World([])
    try:
        cam = simulated_realsense(world, "cam1", depth_scale=2)
        frame = cam.capture()
        ref = world.render("cam1")
        assert np.array_equal(frame.rgb, ref.rgb)
        assert frame.camera.K == pytest.approx(ref.camera.K, abs=1e-3)
        assert np.allclose(frame.camera.T_base_cam, ref.camera.T_base_cam)
        assert cam.depth_scale == pytest.approx(0.001)
        ok = np.isfinite(frame.depth)
        assert ok.mean() > 0.98
        assert np.median(np.abs(frame.depth[ok] - ref.depth[ok])) < 0.002  # 1 mm units, resampled from half size
        cam.close()
        cam2 = simulated_realsense(world, "cam2")  # colour only, like the fixed cam2
        f2 = cam2.capture()
        assert f2.depth is None and f2.rgb.shape == (480, 640, 3)
        assert f2.camera.K == pytest.approx(world.camera_info("cam2").K, abs=1e-3)
        cam2.close()
    finally:
        world.close()


def test_wrong_frame_sizes_are_refused_with_the_expected_size():
    src = SoftwareRealSense(K, (640, 480))
    with pytest.raises(RealSenseError, match="640x480"):
        src.push(np.zeros((240, 320, 3), np.uint8), None)
    src.stop()


def test_device_enumeration_is_the_sdks_and_a_missing_camera_is_named():
    serials = list_serials()  # the SDK's real enumeration: no camera on this machine (or the lab's)
    assert isinstance(serials, list)
    if serials:
        pytest.skip("a RealSense is attached")
    with pytest.raises(RealSenseError, match="no RealSense camera is attached"):
        PipelineSource("123456789012")

"""Intel RealSense cameras through ``pyrealsense2`` (the ``lab`` extra), and the SDK's own software device.

:class:`RealSenseCamera` is a :class:`~zsip.perception.camera.Camera`:
each :meth:`~RealSenseCamera.capture` waits for a colour + depth frameset,
aligns depth to the colour stream with the SDK's ``rs.align`` (so depth pixel
(x, y) is the colour pixel (x, y)), and returns a :class:`~zsip.types.Frame`
whose ``K`` is the **colour** stream's intrinsics (``get_intrinsics()`` of its
profile), whose depth is in metres (the z16 values times the depth units the
frame carries; 0, "no depth", becomes NaN) and whose ``T_base_cam`` comes
from its :class:`~zsip.perception.camera.PoseSource` at capture time. A
camera is chosen by serial number (``realsense:SERIAL``); a fixed cam2 is
the same class with ``depth=False`` and a fixed pose.

Where frames come from is a *source*: :class:`PipelineSource` (a device,
through ``rs.pipeline``) or :class:`SoftwareRealSense` (``rs.software_device``
with a depth and a colour sensor: frames you hand it, e.g. rendered by the
simulator, go through the SDK's syncer, alignment and unit handling exactly
as a device's do). The tests use the latter, so the SDK code runs without
hardware.

The colour stream's distortion coefficients are kept (``dist_coeffs``) and
given to the marker detection; the rest of the package treats images as
pinhole (a D4xx colour stream's coefficients are near zero).
"""

from __future__ import annotations

import logging
from collections.abc import Callable

import numpy as np

from zsip.errors import ZsipError
from zsip.extras import require
from zsip.perception.camera import PoseSource, plain_frame
from zsip.types import CameraInfo, Frame

log = logging.getLogger(__name__)

DEPTH_UNITS_M = 0.001  # a D4xx's default depth unit: 1 mm per z16 step


def _rs():
    return require("pyrealsense2")


class RealSenseError(ZsipError):
    """A RealSense that cannot be found, started or read; the message says which and what exists."""


def list_serials() -> list[str]:
    """Serial numbers of the RealSense devices attached now (the SDK's device enumeration)."""
    rs = _rs()
    return [d.get_info(rs.camera_info.serial_number) for d in rs.context().query_devices()]


def rs_intrinsics(K: np.ndarray, width: int, height: int, coeffs=None):
    """A pinhole ``K`` (and size) as ``rs.intrinsics`` (no distortion unless ``coeffs``)."""
    rs = _rs()
    i = rs.intrinsics()
    i.width, i.height = int(width), int(height)
    i.fx, i.fy = float(K[0, 0]), float(K[1, 1])
    i.ppx, i.ppy = float(K[0, 2]), float(K[1, 2])
    i.model = rs.distortion.none if coeffs is None else rs.distortion.brown_conrady
    i.coeffs = [0.0] * 5 if coeffs is None else [float(c) for c in coeffs]
    return i


def K_of(intr) -> np.ndarray:
    """The 3x3 camera matrix of ``rs.intrinsics``."""
    return np.array([[intr.fx, 0.0, intr.ppx], [0.0, intr.fy, intr.ppy], [0.0, 0.0, 1.0]])


# ------------------------------------------------------------------ sources
class PipelineSource:
    """A RealSense device streaming through ``rs.pipeline``: colour (RGB8) and, unless ``depth=False``, depth (Z16)."""

    def __init__(self, serial: str | None = None, width: int = 640, height: int = 480, fps: int = 30,
                 depth: bool = True, depth_size: tuple[int, int] | None = None):
        rs = _rs()
        serials = list_serials()
        if not serials:
            raise RealSenseError("no RealSense camera is attached (the SDK enumerates none); check the USB 3 cable "
                                 "and `rs-enumerate-devices`")
        if serial and serial not in serials:
            raise RealSenseError(f"no RealSense with serial {serial!r}; attached: {', '.join(serials)}")
        if not serial and len(serials) > 1:
            raise RealSenseError(f"{len(serials)} RealSense cameras are attached ({', '.join(serials)}); "
                                 "choose one with realsense:SERIAL")
        self.serial = serial or serials[0]
        self.pipeline = rs.pipeline()
        config = rs.config()
        config.enable_device(self.serial)
        config.enable_stream(rs.stream.color, width, height, rs.format.rgb8, fps)
        if depth:
            dw, dh = depth_size or (width, height)
            config.enable_stream(rs.stream.depth, dw, dh, rs.format.z16, fps)
        try:
            self.profile = self.pipeline.start(config)
        except RuntimeError as exc:
            raise RealSenseError(f"RealSense {self.serial} cannot stream colour {width}x{height}@{fps}"
                                 f"{' with depth' if depth else ''}: {exc}") from exc

    def wait_for_frames(self, timeout_ms: int):
        return self.pipeline.wait_for_frames(timeout_ms)

    def stop(self) -> None:
        self.pipeline.stop()


class SoftwareRealSense:
    """``rs.software_device`` with a depth and a colour sensor, fed frames by :meth:`push` (or by ``render``).

    ``K``/``size`` are the colour stream's; ``depth_K``/``depth_size`` the
    depth stream's (default: the colour's), with an identity extrinsic
    between them unless ``depth_to_color`` (4x4) is given. ``render()``, when
    set, is called by :meth:`wait_for_frames` to get ``(rgb, depth_m)`` to
    push first (a simulated camera streaming through the SDK).
    """

    def __init__(self, K: np.ndarray, size: tuple[int, int], *, depth_K: np.ndarray | None = None,
                 depth_size: tuple[int, int] | None = None, depth_units: float = DEPTH_UNITS_M,
                 depth_to_color: np.ndarray | None = None, serial: str = "000000000000", fps: int = 30,
                 render: Callable[[], tuple[np.ndarray, np.ndarray | None]] | None = None):
        rs = self.rs = _rs()
        self.serial, self.depth_units, self.render, self.fps = serial, float(depth_units), render, fps
        self.size = tuple(size)
        self.depth_size = tuple(depth_size or size)
        depth_K = K if depth_K is None else depth_K
        self.device = rs.software_device()
        self.device.register_info(rs.camera_info.serial_number, serial)
        self.device.register_info(rs.camera_info.name, "zsip software RealSense")
        self.depth_sensor = self.device.add_sensor("Stereo Module")
        self.color_sensor = self.device.add_sensor("RGB Camera")
        self.depth_sensor.add_read_only_option(rs.option.depth_units, self.depth_units)
        self.depth_profile = self.depth_sensor.add_video_stream(
            self._stream(rs.stream.depth, 0, self.depth_size, 2, rs.format.z16, rs_intrinsics(depth_K, *self.depth_size)))
        self.color_profile = self.color_sensor.add_video_stream(
            self._stream(rs.stream.color, 1, self.size, 3, rs.format.rgb8, rs_intrinsics(K, *self.size)))
        ex = rs.extrinsics()
        T = np.eye(4) if depth_to_color is None else np.asarray(depth_to_color, float)
        ex.rotation = [float(v) for v in T[:3, :3].T.ravel()]  # librealsense stores rotations column-major
        ex.translation = [float(v) for v in T[:3, 3]]
        self.depth_profile.register_extrinsics_to(self.color_profile, ex)
        self.device.create_matcher(rs.matchers.default)
        self.syncer = rs.syncer()
        self.depth_sensor.open(self.depth_profile)
        self.color_sensor.open(self.color_profile)
        self.depth_sensor.start(self.syncer)
        self.color_sensor.start(self.syncer)
        self._n = 0
        self._stopped = False

    def _stream(self, kind, uid: int, size, bpp: int, fmt, intr):
        s = self.rs.video_stream()
        s.type, s.index, s.uid = kind, 0, uid
        s.width, s.height, s.fps, s.bpp, s.fmt = int(size[0]), int(size[1]), self.fps, bpp, fmt
        s.intrinsics = intr
        return s

    def _frame(self, sensor, profile, pixels: np.ndarray, bpp: int) -> None:
        f = self.rs.software_video_frame()
        f.pixels = np.ascontiguousarray(pixels)
        f.stride, f.bpp = pixels.shape[1] * bpp, bpp
        f.timestamp = self._n * 1000.0 / self.fps
        f.domain = self.rs.timestamp_domain.hardware_clock
        f.frame_number = self._n
        f.profile = profile.as_video_stream_profile()
        if bpp == 2:
            f.depth_units = self.depth_units
        sensor.on_video_frame(f)

    def to_z16(self, depth_m: np.ndarray) -> np.ndarray:
        """Metres to the device's z16 steps (beyond range or non-finite: 0, "no depth")."""
        steps = np.where(np.isfinite(depth_m), np.round(np.asarray(depth_m, float) / self.depth_units), 0)
        return np.where((steps > 0) & (steps < 65536), steps, 0).astype(np.uint16)

    def push(self, rgb: np.ndarray, depth_m: np.ndarray | None) -> None:
        """One colour image (HxWx3 uint8) and one depth image (metres, the depth stream's size) into the device."""
        if rgb.shape[:2] != self.size[::-1] or rgb.dtype != np.uint8:
            raise RealSenseError(f"colour frames must be {self.size[0]}x{self.size[1]} RGB uint8, "
                                 f"got {rgb.shape} {rgb.dtype}")
        self._n += 1
        if depth_m is not None:
            if depth_m.shape != self.depth_size[::-1]:
                raise RealSenseError(f"depth frames must be {self.depth_size[0]}x{self.depth_size[1]}, "
                                     f"got {depth_m.shape}")
            self._frame(self.depth_sensor, self.depth_profile, self.to_z16(depth_m), 2)
        self._frame(self.color_sensor, self.color_profile, rgb, 3)

    def wait_for_frames(self, timeout_ms: int):
        if self.render is not None:
            self.push(*self.render())
        return self.syncer.wait_for_frames(timeout_ms)

    def stop(self) -> None:
        if not self._stopped:
            self._stopped = True
            for s in (self.depth_sensor, self.color_sensor):
                s.stop()
                s.close()


# ------------------------------------------------------------------ the camera
class RealSenseCamera:
    """A RealSense as a :class:`~zsip.perception.camera.Camera` (colour + depth aligned to colour, or colour only).

    Args:
        pose: the camera's ``T_base_cam`` (a :class:`PoseSource`, or a 4x4 for a fixed camera).
        serial: which device (None: the only one attached); ignored with ``source``.
        source: where framesets come from (default: a :class:`PipelineSource` on the device).
        depth: whether depth is streamed and returned (False for cam2).
        timeout_ms: how long a capture waits for a complete frameset.
    """

    def __init__(self, pose: PoseSource | np.ndarray, *, name: str = "cam1", serial: str | None = None,
                 width: int = 640, height: int = 480, fps: int = 30, depth: bool = True, source=None,
                 timeout_ms: int = 5000):
        rs = self.rs = _rs()
        self.name, self.depth, self.timeout_ms = name, depth, timeout_ms
        self.pose = pose if isinstance(pose, PoseSource) else PoseSource.fixed_at(pose)
        self.source = source or PipelineSource(serial, width, height, fps, depth)
        self.serial = getattr(self.source, "serial", serial)
        self.align = rs.align(rs.stream.color) if depth else None
        self.depth_scale: float | None = None  # metres per z16 step, from the last depth frame
        self.dist_coeffs = np.zeros(5)
        self.K: np.ndarray | None = None

    def framesets(self, tries: int = 10):
        """The next frameset with colour (and depth, when streamed); the SDK's syncer may hand a partial one first."""
        for _ in range(tries):
            fs = self.source.wait_for_frames(self.timeout_ms)
            if fs.get_color_frame() and (not self.depth or fs.get_depth_frame()):
                return fs
        raise RealSenseError(f"RealSense {self.serial}: no frameset with colour{' and depth' if self.depth else ''} "
                             f"in {tries} tries")

    def capture(self) -> Frame:
        fs = self.framesets()
        if self.align is not None:
            fs = self.align.process(fs)
        color = fs.get_color_frame()
        intr = color.profile.as_video_stream_profile().get_intrinsics()
        self.K = K_of(intr)
        self.dist_coeffs = np.asarray(intr.coeffs, float)
        rgb = np.asanyarray(color.get_data()).copy()
        depth = None
        if self.depth:
            d = fs.get_depth_frame()
            self.depth_scale = float(d.get_units())
            raw = np.asanyarray(d.get_data())
            depth = np.where(raw > 0, raw.astype(np.float32) * np.float32(self.depth_scale), np.nan).astype(np.float32)
        info = CameraInfo(self.name, intr.width, intr.height, self.K, self.pose())
        return plain_frame(rgb, depth, info)

    def capture_detail(self) -> Frame | None:
        """The stream is the camera's native view here: the same frame as :meth:`capture`."""
        return self.capture()

    def close(self) -> None:
        self.source.stop()


def simulated_realsense(world, camera: str = "cam1", *, depth_scale: int = 1, depth_units: float = DEPTH_UNITS_M,
                        pose: PoseSource | np.ndarray | None = None) -> RealSenseCamera:
    """A simulator camera streaming through ``rs.software_device``: rendered frames in, the SDK's frames out.

    ``depth_scale`` renders depth at ``1/depth_scale`` of the colour size (as
    a D4xx's depth stream differs from its colour stream), so the SDK's
    alignment really resamples it. The pose is the simulator's (its
    ``camera_info`` at capture) unless ``pose`` is given.
    """
    info = world.camera_info(camera)
    with_depth = camera == "cam1"
    w, h = info.width, info.height
    dw, dh = w // depth_scale, h // depth_scale
    off = depth_scale // 2  # depth pixel i is colour pixel depth_scale * i + off
    depth_K = info.K.copy()
    depth_K[0, 0] /= depth_scale
    depth_K[1, 1] /= depth_scale
    depth_K[0, 2] = (info.K[0, 2] - off) / depth_scale
    depth_K[1, 2] = (info.K[1, 2] - off) / depth_scale

    def render():
        rgb = world.render_rgb(camera)
        if not with_depth:
            return rgb, None
        d = world.render_depth(camera)
        return rgb, d[off::depth_scale, off::depth_scale][:dh, :dw]

    source = SoftwareRealSense(info.K, (w, h), depth_K=depth_K, depth_size=(dw, dh), depth_units=depth_units,
                               render=render, serial=f"sim-{camera}")
    if pose is None:
        pose = PoseSource(robot_pose=lambda: world.camera_info(camera).T_base_cam, T_tcp_cam=np.eye(4))
    return RealSenseCamera(pose, name=camera, source=source, depth=with_depth)

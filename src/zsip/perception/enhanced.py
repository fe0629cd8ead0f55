"""Enhanced Observation as one call: a mask (or none), a mode, and the annotated image with its choices.

Modes, as in the paper: ``push`` (push lines P1-P6 / D1-D6 on the target),
``grasp`` (keypoints P1-P5 on the target), ``grid`` (the marker-anchored 5x5
table grid for place locations) and ``cube`` (the 3-D observe cube for camera
moves). The returned :class:`EnhancedObservation` keeps the drawn choices so
that a reply naming one maps back to exact pixels, and from them to 3-D.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from zsip.perception import overlay
from zsip.perception.geometry import check_mask
from zsip.perception.grid import GridSpec, MarkerPose, ObserveCube, TableGrid, detect_marker
from zsip.perception.keypoints import Keypoint, grasp_keypoints
from zsip.perception.pushlines import PushLine, compute_pushlines
from zsip.types import CameraInfo

MODES = ("push", "grasp", "grid", "cube")


@dataclass
class EnhancedObservation:
    mode: str
    image: np.ndarray
    mask: np.ndarray | None = None
    pushlines: list[PushLine] = field(default_factory=list)
    keypoints: list[Keypoint] = field(default_factory=list)
    grid: TableGrid | None = None
    cube: ObserveCube | None = None
    labels: list = field(default_factory=list)  # the overlay's drawn labels (overlay.Label): text, mark, box

    def __post_init__(self):
        if not self.labels:
            self.labels = overlay.labels_of(self.image) or []

    def options(self) -> list[str]:
        """The names of the choices drawn (what a reply may name)."""
        if self.mode == "push":
            return [f"P{ln.index}" for ln in self.pushlines]
        if self.mode == "grasp":
            return [f"P{kp.index}" for kp in self.keypoints]
        return []


def annotate(rgb: np.ndarray, mode: str, mask=None, camera: CameraInfo | None = None,
             depth: np.ndarray | None = None, grid_spec: GridSpec = GridSpec(), both_directions: bool = False,
             marker: MarkerPose | None = None, keypoints: list[Keypoint] | None = None,
             **line_options) -> EnhancedObservation:
    """Annotate ``rgb`` in ``mode``; ``push``/``grasp`` need the target's ``mask``, ``grid``/``cube`` the ``camera``.

    ``keypoints`` (grasp mode): draw these instead of the mask's own (the
    graspable ones, moved where their grasps are: :func:`zsip.perception.to3d.keypoint_grasps`)."""
    if mode not in MODES:
        raise ValueError(f"unknown mode {mode!r}; modes: {', '.join(MODES)}")
    if mode in ("push", "grasp"):
        if mask is None:
            raise ValueError(f"{mode} mode needs the target object's mask")
        mask = check_mask(mask, 12)
        if mask.shape != rgb.shape[:2]:
            raise ValueError(f"the mask is {mask.shape[1]}x{mask.shape[0]} but the image is "
                             f"{rgb.shape[1]}x{rgb.shape[0]}; they must match")
        if mode == "push":
            lines = compute_pushlines(mask, depth=depth, camera=camera, both_directions=both_directions,
                                      **line_options)
            return EnhancedObservation(mode, overlay.draw_pushlines(rgb, lines, mask), mask, pushlines=lines)
        kps = grasp_keypoints(mask) if keypoints is None else list(keypoints)
        return EnhancedObservation(mode, overlay.draw_keypoints(rgb, kps, mask), mask, keypoints=kps)
    if camera is None:
        raise ValueError(f"{mode} mode needs the camera intrinsics (and pose) to place the grid")
    if marker is None:
        marker = detect_marker(rgb, camera.K, grid_spec.marker_size_m, grid_spec.marker_id)
    if marker is None:
        raise ValueError(f"the ArUco marker (DICT_4X4_50 id {grid_spec.marker_id}) is not visible; "
                         f"{mode} mode needs it in view")
    grid = TableGrid(marker, camera, grid_spec)
    avoid = None if mask is None else check_mask(mask)
    if mode == "grid":
        return EnhancedObservation(mode, overlay.draw_grid(rgb, grid, avoid=avoid), avoid, grid=grid)
    cube = ObserveCube(grid)
    return EnhancedObservation(mode, overlay.draw_cube(rgb, cube, avoid=avoid), avoid, grid=grid, cube=cube)

"""The lab table as a MuJoCo world, built with ``mujoco.MjSpec``.

What is in it, and why:

* The Menagerie Franka Panda at the base-frame origin, on the table's near
  edge, with the contact and actuator settings measured to make it grasp and
  push like the real arm (``shared/notes/sim-physics.md``): elliptic friction
  cones with ``impratio`` 10, gravity compensation on the links (the real
  arm's controller compensates gravity), stiff ``solref`` 0.004 and
  ``condim`` 4 on fingers and objects, and a gripper servo ten times stiffer
  than Menagerie's (about 12 N per finger). Resting objects sleep (MuJoCo's
  island sleeping) until the arm touches them: physics runs 2-3x faster.
* cam1 on the hand, 640x480 with a 58 degree vertical field of view, 5 cm off
  the hand's axis like a wrist-mounted RealSense, looking along the fingers.
  At the home pose its image has the far side of the table at the top and the
  robot's right on the right.
* cam2, a fixed RGB camera on a post at the robot's left, looking across at
  :data:`CAM2_HOLD_POINT`, where lifted objects are shown to it.
* A printed ArUco marker (``DICT_4X4_50``, id 0) flat on the table, the grid's anchor.
* A strong low directional light from the far side of the table that casts
  hard shadows towards the robot (Task II hides a screw in a tin's shadow), plus a weak shadowless
  fill light and a dim headlight, so shadows stay deep; a lamp beside cam2
  lights what is held up to it.
* How the room looks varies by scene (:class:`Look`, drawn per seed by the
  tasks): the table's finish (oak, walnut, birch, white or grey laminate,
  textures drawn in code), the sun's colour and strength (and, where no
  shadow is rendered, its direction), the fill light's place and colour,
  the ambient level. Materials shine by what they are made of (an object
  part's ``finish``: matte, paper, wood, plastic, glossy, metal).
* Soft contact shadows where real shadows are off (every task but Task II,
  whose hard shadow is the task; shadow maps cost 2-3x a frame on a CPU):
  three stacked translucent dark layers under each object, slightly larger
  than its footprint and shifted away from the sun, moved to wherever the
  object is at each RGB render and faded as it leaves the table or tips.
  They are drawn in RGB only: no depth, no segmentation label.

Scenes are built once per episode; the Menagerie model is parsed once per
process and copied for each build.
"""

from __future__ import annotations

import functools
import os
import sys
import threading
import weakref
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass

import mujoco  # the zsip package chose the OpenGL back end (MUJOCO_GL) before this import
import numpy as np

from zsip.errors import UnknownNameError, ZsipError
from zsip.sim import objects as lib
from zsip.sim import textures
from zsip.sim.assets import panda_dir
from zsip.sim.poses import CV_TO_MJ, mujoco_camera_quat, yaw_quat
from zsip.types import CameraInfo, Frame, Pose

#: Panda arm joints at the home pose: gripper straight down, cam1 0.50 m above
#: (0.45, 0, 0) looking straight down (solved once with mink; checked by a test).
HOME_JOINTS = (0.0386, -0.3401, 0.0627, -2.1764, 0.0217, 1.8369, -0.6934)
#: fingers fully open at home
HOME_FINGER = 0.04
#: where cam1 is at the home pose (base frame)
HOME_CAM1_POS = (0.45, 0.0, 0.50)

#: where lifted objects are held for cam2 (base frame)
CAM2_HOLD_POINT = (0.40, 0.30, 0.28)
CAM2_POS = (0.40, 0.64, 0.28)

#: the marker's black square side (m) and where its centre lies on the table
MARKER_SIZE = 0.09
#: the white paper round the black square (m): 2 cm keeps the square clear of a wood grain's edges, which
#: with a 1 cm margin merged with it in the detector's threshold on some tables
MARKER_BORDER = 0.02
MARKER_POS = (0.255, -0.235)
MARKER_ID = 0

#: direction the sun shines (its shadows fall along its horizontal part, towards the robot)
SUN_DIR = tuple(np.array([-1.0, -0.2, -0.72]) / np.linalg.norm([-1.0, -0.2, -0.72]))

TABLE_X = (-0.20, 1.00)
TABLE_Y = (-0.65, 0.65)
TABLE_FRICTION = 0.6

#: the segmentation labels every scene starts with; objects and their labelled parts follow
FIXED_LABELS = ("background", "table", "robot", "marker")
#: segmentation label index of the first object: lower indices are :data:`FIXED_LABELS`
FIRST_OBJECT_LABEL = len(FIXED_LABELS)

PANDA_BODIES = ("link1", "link2", "link3", "link4", "link5", "link6", "link7", "hand", "left_finger", "right_finger")
ARM_JOINTS = tuple(f"panda/joint{i}" for i in range(1, 8))
FINGER_JOINTS = ("panda/finger_joint1", "panda/finger_joint2")

CONTACT_SOLREF = (0.004, 1.0)
CONTACT_CONDIM = 4
GRIPPER_KP = 1000.0


#: what a snapshot holds (MuJoCo state components): enough to render and judge the instant again
SNAPSHOT_SPEC = int(mujoco.mjtState.mjSTATE_TIME | mujoco.mjtState.mjSTATE_QPOS | mujoco.mjtState.mjSTATE_QVEL
                    | mujoco.mjtState.mjSTATE_MOCAP_POS | mujoco.mjtState.mjSTATE_MOCAP_QUAT)


@dataclass(frozen=True, eq=False)
class SimState:
    """A snapshot of the simulator (:data:`SNAPSHOT_SPEC` as one read-only vector): see :meth:`World.snapshot`."""

    vector: np.ndarray

    def same_as(self, other: object) -> bool:
        return isinstance(other, SimState) and np.array_equal(self.vector, other.vector)


@dataclass
class WorldConfig:
    """Rendering and physics settings; the defaults are the measured ones."""

    width: int = 640
    height: int = 480
    detail_scale: int = 3  # the wrist camera's native resolution as a multiple of the image sent (1920 x 1440)
    cam1_fovy: float = 58.0
    cam2_fovy: float = 45.0
    shadows: bool = True
    shadow_size: int = 2048
    timestep: float = 0.002
    contact_shadows: bool = True  # soft shadows under the objects where real shadows are off (see the module doc)


#: the table finishes a :class:`Look` draws from (``textures.TABLE_FINISHES``)
TABLE_FINISHES = tuple(textures.TABLE_FINISHES)


@dataclass(frozen=True)
class Look:
    """How the room looks in one scene: the table's finish and the lights.

    The default is the look the tasks were first tuned on (oak, the sun from
    :data:`SUN_DIR`); :meth:`draw` varies it per seed within a range that
    keeps shadows deep and text readable.
    """

    table: str = "oak"
    sun_dir: tuple[float, float, float] = tuple(float(v) for v in SUN_DIR)
    sun_diffuse: tuple[float, float, float] = (0.95, 0.93, 0.88)
    fill_pos: tuple[float, float, float] = (0.45, 0.0, 2.0)
    fill_diffuse: tuple[float, float, float] = (0.17, 0.17, 0.18)
    ambient: tuple[float, float, float] = (0.14, 0.14, 0.15)

    @classmethod
    def draw(cls, rng: np.random.Generator, vary_sun_direction: bool = True) -> Look:
        """A seeded look: any table finish; the sun 0.93-1.04 as strong, warmer or cooler, and (where no
        shadow is rendered: ``vary_sun_direction``) turned up to 15 degrees round and 5 up or down; the
        fill light anywhere above the table, 0.85-1.2 as strong; the ambient 0.9-1.1."""
        table = TABLE_FINISHES[int(rng.integers(len(TABLE_FINISHES)))]
        warm = rng.uniform(-1.0, 1.0)
        tint = np.array([1 + 0.04 * warm, 1.0, 1 - 0.07 * warm])
        sun = np.clip(np.array(cls.sun_diffuse) * tint * rng.uniform(0.93, 1.04), 0, 1)
        d = np.array(cls.sun_dir)
        if vary_sun_direction:
            az = np.arctan2(d[1], d[0]) + rng.uniform(-0.26, 0.26)
            el = np.arcsin(-d[2]) + rng.uniform(-0.09, 0.09)
            d = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), -np.sin(el)])
        else:
            rng.uniform(), rng.uniform()  # the same draws either way, so the rest of the look does not depend on it
        fill_tint = np.array([1.0, 1.0, 1.0]) + rng.uniform(-0.05, 0.05, 3)
        fill = np.array(cls.fill_diffuse) * fill_tint * rng.uniform(0.85, 1.2)
        fill_pos = (float(rng.uniform(0.1, 0.8)), float(rng.uniform(-0.5, 0.5)), float(rng.uniform(1.4, 2.2)))
        amb = np.array(cls.ambient) * rng.uniform(0.9, 1.1)
        return cls(table, tuple(float(v) for v in d), tuple(float(v) for v in sun), fill_pos,
                   tuple(float(v) for v in fill), tuple(float(v) for v in amb))

    def to_dict(self) -> dict:
        return {"table": self.table, "sun_dir": list(self.sun_dir), "sun_diffuse": list(self.sun_diffuse),
                "fill_pos": list(self.fill_pos), "fill_diffuse": list(self.fill_diffuse), "ambient": list(self.ambient)}


@dataclass(frozen=True)
class Placed:
    """An object of the library at a pose on the table (body origin = bottom centre)."""

    spec: lib.ObjectSpec
    pos: tuple[float, float, float]
    yaw: float = 0.0
    quat: tuple[float, float, float, float] | None = None  # overrides yaw when given

    @property
    def orientation(self) -> tuple[float, float, float, float]:
        if self.quat is not None:
            return self.quat
        return yaw_quat(self.yaw)


@functools.lru_cache(maxsize=1)
def _panda_spec() -> mujoco.MjSpec:
    """Menagerie's panda.xml with our physics settings, cam1 and the TCP site (parsed once)."""
    spec = mujoco.MjSpec.from_file(str(panda_dir() / "panda.xml"))
    for light in list(spec.lights):  # Menagerie's overhead spot would light the shadows we want deep
        spec.delete(light)
    for name in PANDA_BODIES:
        body = spec.body(name)
        body.gravcomp = 1.0
        if name.endswith("finger"):
            for g in body.geoms:
                if g.contype or g.conaffinity:
                    g.solref = CONTACT_SOLREF
                    g.condim = CONTACT_CONDIM
                    g.friction = (1.0, 0.005, 0.0001)
    grip = spec.actuator("actuator8")
    grip.gainprm[0] = 0.04 * GRIPPER_KP / 255
    grip.biasprm[1] = -GRIPPER_KP
    grip.biasprm[2] = -0.1 * GRIPPER_KP
    hand = spec.body("hand")
    hand.add_camera(name="cam1", pos=[-0.05, 0.0, 0.03], quat=[0.0, 0.0, 1.0, 0.0], fovy=58.0)
    # the same frame as a site, for IK on the camera pose (mink targets sites, not cameras)
    hand.add_site(name="cam1_site", pos=[-0.05, 0.0, 0.03], quat=[0.0, 0.0, 1.0, 0.0], size=[0.004, 0, 0], group=4)
    hand.add_site(name="tcp", pos=[0.0, 0.0, 0.1034], size=[0.004, 0, 0], rgba=[1, 0, 0, 0], group=4)
    return spec


@functools.lru_cache(maxsize=1)
def panda_model() -> mujoco.MjModel:
    """The Panda alone (same frames, cam1 site and TCP as in every scene): what IK solves on.

    Compiled once per process and shared by every caller (each makes its own ``MjData``): read it, never
    change it. Its meshes are 35 MB, which every in-flight episode would otherwise hold a copy of.
    """
    return _panda_spec().copy().compile()


_GEOM_TYPES = {
    "box": mujoco.mjtGeom.mjGEOM_BOX,
    "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER,
    "ellipsoid": mujoco.mjtGeom.mjGEOM_ELLIPSOID,
    "sphere": mujoco.mjtGeom.mjGEOM_SPHERE,
    "capsule": mujoco.mjtGeom.mjGEOM_CAPSULE,
    "mesh": mujoco.mjtGeom.mjGEOM_MESH,
}

#: how each finish of an object part shines (MuJoCo's classic renderer): specular, shininess
FINISHES = {
    "matte": (0.08, 0.2), "paper": (0.04, 0.1), "wood": (0.12, 0.25), "plastic": (0.35, 0.55),
    "glossy": (0.55, 0.75), "metal": (0.9, 0.6),
}
#: geom groups: what the collision shapes of mesh-built objects are drawn in (none) and the contact shadows
HIDDEN_GROUP = 3
SHADOW_GROUP = 1


def _volume(part: lib.Part) -> float:
    s = part.size
    if part.shape == "box":
        return 8 * s[0] * s[1] * s[2]
    if part.shape == "cylinder":
        return np.pi * s[0] ** 2 * 2 * s[1]
    if part.shape == "ellipsoid":
        return 4 / 3 * np.pi * s[0] * s[1] * s[2]
    if part.shape == "sphere":
        return 4 / 3 * np.pi * s[0] ** 3
    return np.pi * s[0] ** 2 * (2 * s[1] + 4 / 3 * s[0])


def _matte(spec: mujoco.MjSpec, rgba) -> str:
    """A low-gloss material of colour ``rgba`` (shared by every geom of that colour).

    Geoms without a material get MuJoCo's glossy default, which puts a hot spot
    on the table under the headlight and lights up dark objects in shadow.
    """
    name = "matte_" + "_".join(f"{int(round(c * 255)):03d}" for c in rgba)
    if spec.material(name) is None:
        spec.add_material(name=name, rgba=list(rgba), specular=0.08, shininess=0.2, reflectance=0.0)
    return name


def _finish_material(spec: mujoco.MjSpec, rgba, finish: str) -> str:
    """A material of colour ``rgba`` that shines as ``finish`` does (shared by every part alike)."""
    if finish == "matte":
        return _matte(spec, rgba)
    specular, shininess = FINISHES[finish]
    name = f"{finish}_" + "_".join(f"{int(round(c * 255)):03d}" for c in rgba)
    if spec.material(name) is None:
        spec.add_material(name=name, rgba=list(rgba), specular=specular, shininess=shininess, reflectance=0.0)
    return name


_DIGESTS: dict[int, tuple] = {}


def _digest(image: np.ndarray) -> str:
    """A content hash of ``image``, remembered for the array itself (the library's pictures are cached arrays,
    shared by every scene: hashing them again each build would cost a scene build tens of ms)."""
    import hashlib
    import weakref

    hit = _DIGESTS.get(id(image))
    if hit is not None and hit[0]() is image:
        return hit[1]
    key = hashlib.blake2b(np.ascontiguousarray(image).tobytes(), digest_size=8).hexdigest()
    try:
        _DIGESTS[id(image)] = (weakref.ref(image), key)
    except TypeError:
        pass
    if len(_DIGESTS) > 4096:
        _DIGESTS.clear()
    return key


def _texture_material(spec: mujoco.MjSpec, image: np.ndarray, finish: str) -> str:
    """A material showing ``image`` (one texture per distinct picture in a scene)."""
    key = _digest(image)
    name = f"tex_{key}_{finish}"
    if spec.material(name) is None:
        if spec.texture(f"tex_{key}") is None:
            tex = spec.add_texture(name=f"tex_{key}", type=mujoco.mjtTexture.mjTEXTURE_2D,
                                   width=image.shape[1], height=image.shape[0], nchannel=3)
            tex.data = np.ascontiguousarray(image[..., :3]).tobytes()
        specular, shininess = FINISHES.get(finish, (0.1, 0.1))
        mat = spec.add_material(name=name, specular=specular, shininess=shininess, reflectance=0.0)
        mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = f"tex_{key}"
    return name


def _mesh_asset(spec: mujoco.MjSpec, mesh) -> str:
    """The MuJoCo mesh asset of ``mesh`` (one per distinct mesh in a scene)."""
    name = f"mesh_{mesh.key}"
    if spec.mesh(name) is None:
        m = spec.add_mesh(name=name)
        m.uservert = mesh.vertices.astype(np.float32).ravel().tolist()
        m.userface = mesh.faces.astype(np.int32).ravel().tolist()
        m.usernormal = mesh.normals.astype(np.float32).ravel().tolist()
        m.usertexcoord = mesh.uv.astype(np.float32).ravel().tolist()
        m.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL  # drawn only: no volume needed
    return name


def _add_object(spec: mujoco.MjSpec, placed: Placed) -> None:
    obj = placed.spec
    body = spec.worldbody.add_body(name=obj.name, pos=list(placed.pos), quat=list(placed.orientation))
    if not obj.static:
        body.add_freejoint(name=f"{obj.name}/free")
    solid = [p for p in obj.parts if p.collide]
    density = obj.mass / sum(_volume(p) for p in solid)
    for k, part in enumerate(obj.parts):
        geom_name = f"{obj.name}/{part.label}" if part.label else f"{obj.name}/g{k}"
        if part.image is not None:
            material = _texture_material(spec, part.image, part.finish)
        else:
            material = _finish_material(spec, part.rgba, part.finish)
        g = body.add_geom(
            name=geom_name,
            type=_GEOM_TYPES[part.shape],
            size=list(part.size) + [0.0] * (3 - len(part.size)) if part.shape != "mesh" else [0.0, 0.0, 0.0],
            pos=list(part.pos),
            quat=list(part.quat),
            material=material,
            density=density if part.collide else 0.0,
        )
        if part.shape == "mesh":
            g.meshname = _mesh_asset(spec, part.mesh)
        if not part.visible:
            g.group = HIDDEN_GROUP
        if part.collide:
            g.friction = (obj.friction, 0.005, 0.0001)
            g.solref = CONTACT_SOLREF
            g.condim = CONTACT_CONDIM
        else:
            g.contype = 0
            g.conaffinity = 0


def _add_room(spec: mujoco.MjSpec, config: WorldConfig, look: Look | None = None) -> None:
    look = look or Look()
    wb = spec.worldbody
    spec.add_texture(name="floor_tex", type=mujoco.mjtTexture.mjTEXTURE_2D, builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
                     rgb1=[0.42, 0.42, 0.44], rgb2=[0.36, 0.36, 0.38], width=256, height=256)
    floor_mat = spec.add_material(name="floor_mat", texrepeat=[6, 6], reflectance=0.0)
    floor_mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "floor_tex"
    wb.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[3, 3, 0.1], pos=[0.4, 0, -0.75],
                material="floor_mat", contype=0, conaffinity=0)
    # lab walls behind the far and right edges, so cam2 sees a plain wall, not the void
    wall = _matte(spec, (0.80, 0.81, 0.83, 1))
    wb.add_geom(name="wall_right", type=mujoco.mjtGeom.mjGEOM_BOX, size=[2.0, 0.02, 1.5], pos=[0.4, -1.4, 0.6],
                material=wall, contype=0, conaffinity=0)
    wb.add_geom(name="wall_far", type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.02, 2.0, 1.5], pos=[1.8, 0.0, 0.6],
                material=wall, contype=0, conaffinity=0)
    hx, hy = (TABLE_X[1] - TABLE_X[0]) / 2, (TABLE_Y[1] - TABLE_Y[0]) / 2
    cx, cy = (TABLE_X[1] + TABLE_X[0]) / 2, (TABLE_Y[1] + TABLE_Y[0]) / 2
    top = textures.table_top(look.table)
    tex = spec.add_texture(name="table_tex", type=mujoco.mjtTexture.mjTEXTURE_2D, width=top.shape[1],
                           height=top.shape[0], nchannel=3)
    tex.data = top.tobytes()
    laminate = textures.TABLE_FINISHES[look.table][2] == "laminate"
    table_mat = spec.add_material(name="table_mat", specular=0.25 if laminate else 0.12,
                                  shininess=0.4 if laminate else 0.2, reflectance=0.0)
    table_mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "table_tex"
    table = wb.add_geom(name="table", type=mujoco.mjtGeom.mjGEOM_BOX, size=[hx, hy, 0.02], pos=[cx, cy, -0.02],
                        material="table_mat")
    table.friction = (TABLE_FRICTION, 0.005, 0.0001)
    table.solref = CONTACT_SOLREF
    for sx in (-1, 1):
        for sy in (-1, 1):
            wb.add_geom(name=f"table/leg{sx}{sy}", type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.025, 0.025, 0.365],
                        pos=[cx + sx * (hx - 0.05), cy + sy * (hy - 0.05), -0.405], material=_matte(spec, (0.5, 0.45, 0.38, 1)),
                        contype=0, conaffinity=0)
    # cam2 on its post, looking across the table at the hold point
    post_h = CAM2_POS[2] - 0.03
    wb.add_geom(name="cam2_post", type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[0.012, post_h / 2, 0],
                pos=[CAM2_POS[0], CAM2_POS[1] + 0.03, post_h / 2], material=_matte(spec, (0.2, 0.2, 0.22, 1)))
    wb.add_geom(name="cam2_housing", type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.045, 0.015, 0.015],
                pos=[CAM2_POS[0], CAM2_POS[1] + 0.02, CAM2_POS[2]], material=_matte(spec, (0.15, 0.15, 0.16, 1)))
    forward = np.subtract(CAM2_HOLD_POINT, CAM2_POS)
    wb.add_camera(name="cam2", pos=list(CAM2_POS), quat=list(mujoco_camera_quat(forward, (0, 0, 1))),
                  fovy=config.cam2_fovy)
    # lights: a low sun from the far side of the table casting hard shadows towards the robot
    # (so the arm's own shadow falls behind it, off the work area), a weak fill, a dim ambient
    # (the specular part lets metal and glaze catch the sun; a matte finish takes little of it)
    wb.add_light(name="sun", type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL, pos=[1.6, 0.3, 0.9],
                 dir=list(look.sun_dir), diffuse=list(look.sun_diffuse), specular=[0.35, 0.35, 0.33], castshadow=True)
    fill_dir = np.subtract((0.45, 0.0, 0.0), look.fill_pos)
    wb.add_light(name="fill", type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL, pos=list(look.fill_pos),
                 dir=list(fill_dir / np.linalg.norm(fill_dir)), diffuse=list(look.fill_diffuse), specular=[0, 0, 0],
                 castshadow=False)
    # a lamp under cam2 lighting the hold point from slightly below, so a face turned towards cam2
    # is lit while the cone passes over the table and lights nothing else on it
    lamp = np.array([CAM2_POS[0], CAM2_POS[1], CAM2_POS[2] - 0.08])
    wb.add_light(name="cam2_lamp", type=mujoco.mjtLightType.mjLIGHT_SPOT, pos=list(lamp),
                 dir=list(np.subtract(CAM2_HOLD_POINT, lamp)), diffuse=[0.6, 0.6, 0.6], specular=[0, 0, 0],
                 cutoff=20, exponent=1, castshadow=False)
    spec.visual.headlight.ambient = list(look.ambient)
    spec.visual.headlight.diffuse = [0.0, 0.0, 0.0]
    spec.visual.headlight.specular = [0, 0, 0]
    # the room receives shadows but casts none: nothing stands in its shadow, and every caster
    # costs a shadow-map pass on a CPU renderer
    for g in spec.geoms:
        if g.name.startswith(("floor", "wall_", "table", "cam2_")):
            g.castshadow = False
    spec.visual.global_.offwidth = max(config.width * config.detail_scale, 640)
    spec.visual.global_.offheight = max(config.height * config.detail_scale, 480)
    # no shadow map where no shadow is drawn (its depth buffer is some 20 MB of an in-flight episode's memory)
    spec.visual.quality.shadowsize = config.shadow_size if config.shadows else 0
    spec.visual.map.znear = 0.01
    spec.stat.extent = 1.5
    spec.stat.center = [0.4, 0.0, 0.2]


#: the contact shadow's layers under an object: how far each reaches past its footprint (m, for an object
#: 3 cm tall); each darkens what is under it by :data:`SHADOW_ALPHA`, so the middle is about 16 % darker
#: than the table and the rim 8 %. The layers are flat ellipses through the footprint's corners' reach (no
#: corners), one mesh per object: one translucent draw a frame (on a CPU each costs its pixels' blending)
SHADOW_LAYERS = (0.007, 0.0025)  # how far each layer reaches beyond the footprint (m, for a 3 cm tall thing)
SHADOW_ALPHA = 0.085


def _add_contact_shadows(spec: mujoco.MjSpec, placed: list[Placed]) -> None:
    """The soft shadows' layers, one world geom per layer and object (placed at each render: :meth:`World._update`)."""
    from zsip.sim import meshes

    spec.add_material(name="shadow", rgba=[0.0, 0.0, 0.0, SHADOW_ALPHA], specular=0.0, shininess=0.0, reflectance=0.0)
    for p in placed:
        obj = p.spec
        if obj.static or obj.height < 0.003:  # a sheet or a coin lies flat: no shadow to speak of
            continue
        corners = lib.footprint_corners(obj)
        lo, hi = corners[:, :2].min(0), corners[:, :2].max(0)
        half = (hi - lo) / 2
        solid = [q for q in obj.parts if q.collide]
        round_ = max(solid, key=lambda q: float(np.prod(q.size))).shape in ("cylinder", "ellipsoid", "sphere")
        scale = float(np.clip(obj.height / 0.03, 0.6, 1.6))
        # the shadow keeps the footprint's shape: an ellipse under a round thing, a rounded rectangle (a
        # superellipse) under a box, so a square thing does not sit on an oval mat
        power = 1.0 if round_ else 2.0 / 5.0
        a = np.linspace(0, 2 * np.pi, 40, endpoint=False)
        c, s_ = np.cos(a), np.sin(a)
        cx, sy = np.sign(c) * np.abs(c) ** power, np.sign(s_) * np.abs(s_) ** power
        layers = []
        for k, grow in enumerate(SHADOW_LAYERS):
            g = grow * scale
            ring = np.stack([(half[0] + g) * cx, (half[1] + g) * sy, np.full(len(a), 0.0002 * k)], 1)
            layers.append(meshes.disc(ring))
        name = f"shadow/{obj.name}/0"
        geom = spec.worldbody.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_MESH, pos=[0.0, 0.0, -1.0],
                                       material="shadow", contype=0, conaffinity=0, group=SHADOW_GROUP, density=0.0)
        geom.meshname = _mesh_asset(spec, meshes.merge(*layers))
        geom.castshadow = False


def build_spec(placed: list[Placed], config: WorldConfig | None = None, look: Look | None = None) -> mujoco.MjSpec:
    """The whole scene as an ``MjSpec``: room, table, marker, Panda, and ``placed`` objects, in ``look``."""
    config = config or WorldConfig()
    names = [p.spec.name for p in placed]
    dup = {n for n in names if names.count(n) > 1}
    if dup:
        raise ZsipError(f"object names must be unique in a scene; repeated: {', '.join(sorted(dup))}")
    spec = mujoco.MjSpec()
    spec.modelname = "zsip_table"
    spec.option.timestep = config.timestep
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.impratio = 10.0
    # objects at rest sleep (MuJoCo's island sleeping): they cost nothing until the awake,
    # actuated arm touches them or their pose is set, which wakes them exactly as if they had been awake
    spec.option.enableflags |= mujoco.mjtEnableBit.mjENBL_SLEEP
    _add_room(spec, config, look)
    panda = _panda_spec().copy()
    panda.body("hand").first_camera().fovy = config.cam1_fovy
    spec.attach(panda, prefix="panda/", frame=spec.worldbody.add_frame(pos=[0, 0, 0]))
    marker = lib.aruco_marker(MARKER_ID, MARKER_SIZE, MARKER_BORDER)
    _add_object(spec, Placed(marker, (MARKER_POS[0], MARKER_POS[1], 0.0)))
    for p in placed:
        _add_object(spec, p)
    if config.contact_shadows and not config.shadows:
        _add_contact_shadows(spec, placed)
    return spec


class _ProcessGL:
    """One OpenGL context for every world of this process (EGL only), current on one thread at a time.

    Each world still has its own MuJoCo rendering context (its meshes,
    textures and offscreen buffer on the GPU side), but on this one OpenGL
    context. Why: Mesa's CPU rasteriser keeps working memory per OpenGL
    context sized by the largest frame it drew (about 75 MB after a native
    detail frame) and a new context costs about 300 ms to make; with
    episodes in flight (many worlds in one worker process) one context per
    world was about half of each episode's memory. EGL lets a context be
    current on one thread at a time, so :meth:`current` holds a process lock
    while a world renders and lets the context go after; the worlds of a
    process render one at a time (the rasteriser uses every core for each).
    Other back ends (OSMesa, GLFW) keep a context per world.
    """

    def __init__(self) -> None:
        self.lock = threading.RLock()
        self._ctx = self._egl = None  # made on first use
        self._local = threading.local()

    @staticmethod
    def shared() -> bool:
        """Whether this process's worlds share one context (the EGL back end)."""
        return os.environ.get("MUJOCO_GL", "").lower() == "egl"

    @contextmanager
    def current(self) -> Iterator[object | None]:
        """The process's context, current on this thread for the block (nested blocks are free)."""
        if not self.shared():
            yield None
            return
        with self.lock:
            depth = getattr(self._local, "depth", 0)
            if self._ctx is None:
                from mujoco.rendering.classic import gl_context
                from OpenGL import EGL

                self._egl = EGL
                self._ctx = gl_context.GLContext(640, 480)  # EGL's needs no size: it draws into FBOs
            if depth == 0:
                self._ctx.make_current()
            self._local.depth = depth + 1
            try:
                yield self._ctx
            finally:
                self._local.depth = depth
                if depth == 0:  # let it go, so that another thread may make it current
                    egl = self._egl
                    egl.eglMakeCurrent(egl.eglGetCurrentDisplay(), egl.EGL_NO_SURFACE, egl.EGL_NO_SURFACE,
                                       egl.EGL_NO_CONTEXT)


_GL = _ProcessGL()


def _on_gl(method):
    """A World method that renders: it runs with the process's OpenGL context current (:class:`_ProcessGL`)
    and drawing into this world's offscreen buffer (which buffer is bound is the OpenGL context's state, and
    the last world to render in the process bound its own)."""

    @functools.wraps(method)
    def wrapped(self, *args, **kwargs):
        with _GL.current() as ctx:
            r = self._renderer
            if ctx is not None and r is not None and r._mjr_context is not None:
                mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN.value, r._mjr_context)
            return method(self, *args, **kwargs)

    return wrapped


class _ProcessContextRenderer(mujoco.Renderer):
    """A ``mujoco.Renderer`` whose MuJoCo context lives on the process's OpenGL context (:class:`_ProcessGL`).

    The set-up is ``Renderer.__init__``'s but for the OpenGL context, which
    is the process's and outlives it; use it inside ``_GL.current()``.
    """

    def __init__(self, model: mujoco.MjModel, height: int, width: int):  # no Renderer.__init__: see above
        self._gl_context = self._mjr_context = None
        self._width, self._height, self._model = width, height, model
        self._scene = mujoco.MjvScene(model=model, maxgeom=10000)
        self._scene_option = mujoco.MjvOption()
        self._rect = mujoco.MjrRect(0, 0, width, height)
        with _GL.current() as ctx:
            self._mjr_context = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150.value)
            mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN.value, self._mjr_context)
            self._mjr_context.readDepthMap = mujoco.mjtDepthMap.mjDEPTH_ZEROFAR
        self._depth_rendering = self._segmentation_rendering = False
        self._gl_context = ctx  # Renderer.render makes it current: it is already, under the process lock

    def close(self) -> None:
        if self._mjr_context is not None:
            with _GL.current():
                self._mjr_context.free()
        self._mjr_context = self._gl_context = None

    def __del__(self) -> None:
        try:
            finalizing = sys.is_finalizing()
        except (AttributeError, TypeError):  # the interpreter is tearing the module down
            return
        if not finalizing:  # at exit the process's context goes with the process
            self.close()


class _SharedContextView(mujoco.Renderer):
    """A renderer of another size on ``base``'s OpenGL and MuJoCo contexts (see :meth:`World._renderer_at`).

    It renders as ``base`` does (the same scene, flags and read-back) into a
    viewport of its own size; :meth:`resize_buffer` sizes the shared offscreen
    buffer. Closing it leaves the contexts to ``base``.
    """

    def __init__(self, base: mujoco.Renderer, height: int, width: int):  # no Renderer.__init__: no new context
        self.__dict__.update(base.__dict__)
        self._width, self._height = width, height
        self._rect = mujoco.MjrRect(0, 0, width, height)
        self._depth_rendering = self._segmentation_rendering = False

    def resize_buffer(self, width: int, height: int) -> None:
        if self._gl_context:
            self._gl_context.make_current()
        mujoco.mjr_resizeOffscreen(width, height, self._mjr_context)

    def close(self) -> None:
        self._gl_context = None
        self._mjr_context = None

    def __del__(self) -> None:
        pass


#: the worlds of this process that have rendered a detail frame and are not closed (see World._detail)
_RENDERING: weakref.WeakSet = weakref.WeakSet()


class World:
    """A compiled scene: physics, kinematic set-up, and rendering of cam1 and cam2.

    ``labels`` are the segmentation classes: ``background``, ``table``,
    ``robot``, ``marker``, then every object and every labelled part
    (``"eraser/text"``) in build order.
    """

    def __init__(self, placed: list[Placed], config: WorldConfig | None = None, look: Look | None = None):
        self.config = config or WorldConfig()
        self.look = look or Look()
        self.placed = list(placed)
        self.objects: dict[str, lib.ObjectSpec] = {p.spec.name: p.spec for p in placed}
        # the spec is not kept: after compiling it holds a second copy of every mesh (70 MB a scene)
        self.model = build_spec(self.placed, self.config, self.look).compile()
        self.data = mujoco.MjData(self.model)
        self._renderer: mujoco.Renderer | None = None
        self._detail_renderers: dict[int, mujoco.Renderer] = {}
        self._detail_depth = 0  # renders at a detail scale under way (the offscreen buffer is grown for them)
        self._grown: tuple[int, int] | None = None  # the size the shared offscreen buffer was grown to, if it is
        self._index_labels()
        self._index_shadows()
        self._arm_qadr = np.array([self.model.jnt_qposadr[self.model.joint(j).id] for j in ARM_JOINTS])
        self._finger_qadr = np.array([self.model.jnt_qposadr[self.model.joint(j).id] for j in FINGER_JOINTS])
        self.reset()

    # ------------------------------------------------------------ set-up
    def _index_labels(self) -> None:
        m = self.model
        labels = [*FIXED_LABELS, *self.objects]
        for spec in self.objects.values():
            labels += [f"{spec.name}/{p.label}" for p in spec.parts if p.label]
        lut = np.zeros(m.ngeom + 1, dtype=np.int32)  # last entry: "no geom" (-1)
        self.face_normals: dict[str, tuple[str, np.ndarray]] = {}
        for gid in range(m.ngeom):
            name = m.geom(gid).name
            body = m.body(m.geom_bodyid[gid]).name
            if body.startswith("panda/"):
                label = "robot"
            elif name.startswith("table"):
                label = "table"
            elif body in self.objects or body == "marker":
                label = name if name in labels else body
            else:
                label = "background"
            lut[gid] = labels.index(label)
        for spec in self.objects.values():
            for p in spec.parts:
                if p.label and p.face_normal is not None:
                    self.face_normals[f"{spec.name}/{p.label}"] = (spec.name, np.asarray(p.face_normal, float))
        self.labels = labels
        self._geom_label = lut

    def reset(self) -> None:
        """Objects back where the scene put them, the robot at home, gripper open, at rest."""
        mujoco.mj_resetData(self.model, self.data)
        for p in self.placed:
            if not p.spec.static:
                self._set_free(p.spec.name, p.pos, p.orientation)
        self.set_arm(HOME_JOINTS, HOME_FINGER)
        mujoco.mj_forward(self.model, self.data)

    def set_arm(self, joints, finger: float | None = None) -> None:
        """Put the arm at ``joints`` kinematically and hold it there with the servos (set-up and tests)."""
        self.data.qpos[self._arm_qadr] = joints
        self.data.qvel[:] = 0.0
        self.data.ctrl[:7] = joints
        if finger is not None:
            self.data.qpos[self._finger_qadr] = finger
            self.data.ctrl[7] = 255.0 * finger / 0.04
        mujoco.mj_forward(self.model, self.data)

    @property
    def arm_joints(self) -> np.ndarray:
        return self.data.qpos[self._arm_qadr].copy()

    @property
    def arm_qadr(self) -> np.ndarray:
        """Where the seven arm joints (:data:`ARM_JOINTS`) sit in ``data.qpos`` (a copy)."""
        return self._arm_qadr.copy()

    @property
    def finger_qadr(self) -> np.ndarray:
        """Where the two finger joints (:data:`FINGER_JOINTS`) sit in ``data.qpos`` (a copy)."""
        return self._finger_qadr.copy()

    # ------------------------------------------------------------ objects
    def _check_object(self, name: str) -> None:
        if name not in self.objects and name != "marker":
            raise UnknownNameError("object", name, [*self.objects, "marker"])

    def _set_free(self, name: str, pos, quat) -> None:
        jid = self.model.joint(f"{name}/free").id
        adr, vadr = self.model.jnt_qposadr[jid], self.model.jnt_dofadr[jid]
        self.data.qpos[adr : adr + 3] = pos
        self.data.qpos[adr + 3 : adr + 7] = quat
        self.data.qvel[vadr : vadr + 6] = 0.0

    def object_pose(self, name: str) -> Pose:
        """Where object ``name``'s body origin (bottom centre) is now, base frame."""
        self._check_object(name)
        b = self.data.body(name)
        return Pose(tuple(float(v) for v in b.xpos), tuple(float(v) for v in b.xquat))

    def object_poses(self) -> dict[str, Pose]:
        return {n: self.object_pose(n) for n in self.objects}

    def set_object_pose(self, name: str, pos, quat=(1.0, 0.0, 0.0, 0.0)) -> None:
        """Move an object kinematically — for tests that check a scene is solvable in principle."""
        self._check_object(name)
        if self.objects[name].static:
            raise ZsipError(f"{name!r} is fixed to the table and cannot be moved")
        self._set_free(name, pos, quat)
        mujoco.mj_forward(self.model, self.data)

    def step(self, seconds: float) -> None:
        """Advance the physics by ``seconds`` of simulated time."""
        mujoco.mj_step(self.model, self.data, nstep=max(1, int(round(seconds / self.model.opt.timestep))))

    def penetrations(self) -> list[tuple[str, str, float]]:
        """Contacts deeper than 1 mm between bodies that are not parts of the robot: ``(a, b, depth)``."""
        out = []
        m, d = self.model, self.data
        for c in d.contact[: d.ncon]:
            if c.dist < -0.001:
                a, b = m.body(m.geom_bodyid[c.geom1]).name, m.body(m.geom_bodyid[c.geom2]).name
                out.append((a or "world", b or "world", float(-c.dist)))
        return out

    # ------------------------------------------------------------ cameras
    @property
    def cameras(self) -> tuple[str, ...]:
        return ("cam1", "cam2")

    def _cam_id(self, camera: str) -> int:
        if camera not in self.cameras:
            raise UnknownNameError("camera", camera, self.cameras)
        return self.model.camera("panda/cam1" if camera == "cam1" else "cam2").id

    def camera_info(self, camera: str = "cam1", scale: int = 1) -> CameraInfo:
        """Intrinsics and the base-frame pose of the camera's OpenCV optical frame (``scale`` x the image size)."""
        cid = self._cam_id(camera)
        w, h = self.config.width * scale, self.config.height * scale
        f = (h / 2) / np.tan(np.radians(self.model.cam_fovy[cid]) / 2)
        K = np.array([[f, 0, (w - 1) / 2], [0, f, (h - 1) / 2], [0, 0, 1.0]])
        T_world_cam = np.eye(4)
        T_world_cam[:3, :3] = self.data.cam_xmat[cid].reshape(3, 3) @ CV_TO_MJ
        T_world_cam[:3, 3] = self.data.cam_xpos[cid]
        base = self.data.body("panda/link0")
        T_world_base = np.eye(4)
        T_world_base[:3, :3] = base.xmat.reshape(3, 3)
        T_world_base[:3, 3] = base.xpos
        return CameraInfo(camera, w, h, K, np.linalg.inv(T_world_base) @ T_world_cam)

    @property
    def renderer(self) -> mujoco.Renderer:
        return self._renderer_at(1)

    @property
    def spec(self) -> mujoco.MjSpec:
        """The scene's ``MjSpec``, built again on each access (the compiled model is :attr:`model`)."""
        return build_spec(self.placed, self.config)

    def _renderer_at(self, scale: int) -> mujoco.Renderer:
        """The renderer of an image size, made on first use (scale 1: the images sent; more: native detail).

        One MuJoCo rendering context per world (on the process's OpenGL
        context with EGL: :class:`_ProcessGL`; on one of its own otherwise):
        the scale-1 renderer owns it, with an offscreen buffer of the images
        sent; a detail scale is a view of the same context whose buffer
        :meth:`_detail` grows for the render and shrinks after it. An episode
        then holds about 60 MB of rendering state between renders instead of
        420 MB (a 1920 x 1440 multisampled buffer, a second copy of the meshes,
        the rasteriser's memory of two contexts); the pixels are the same (the
        buffer's size does not enter them).
        """
        if self._renderer is None:
            buf = self.model.vis.global_
            full = (buf.offwidth, buf.offheight)
            buf.offwidth, buf.offheight = self.config.width, self.config.height
            try:
                make = _ProcessContextRenderer if _GL.shared() else mujoco.Renderer
                self._renderer = make(self.model, self.config.height, self.config.width)
            finally:
                buf.offwidth, buf.offheight = full
        if scale == 1:
            return self._renderer
        if scale not in self._detail_renderers:
            h, w = self.config.height * scale, self.config.width * scale
            if hasattr(self._renderer, "_mjr_context") and h <= self.model.vis.global_.offheight \
                    and w <= self.model.vis.global_.offwidth:
                self._detail_renderers[scale] = _SharedContextView(self._renderer, h, w)
            else:  # a MuJoCo whose Renderer is built otherwise: a renderer of its own
                self._detail_renderers[scale] = mujoco.Renderer(self.model, h, w)
        return self._detail_renderers[scale]

    @contextmanager
    def _detail(self, scale: int) -> Iterator[mujoco.Renderer]:
        """The renderer of ``scale``; a view grows the shared offscreen buffer to its size while the block runs.

        A world alone in its process (``zsip run``, one episode per worker)
        keeps the grown buffer for its next detail frame: growing and
        shrinking a 1920 x 1440 multisampled buffer costs about 80 ms a frame
        on Mesa's CPU rasteriser, keeping it about 80 MB. Where several worlds
        render in one process (episodes in flight) each gives the memory back
        after its frame.
        """
        r = self._renderer_at(scale)
        if not isinstance(r, _SharedContextView):
            yield r
            return
        if self._detail_depth == 0 and self._grown != (r.width, r.height):
            r.resize_buffer(r.width, r.height)
            self._grown = (r.width, r.height)
        self._detail_depth += 1
        _RENDERING.add(self)
        try:
            yield r
        finally:
            self._detail_depth -= 1
            if self._detail_depth == 0 and len(_RENDERING) > 1:
                # other worlds render in this process (episodes in flight): give the memory back
                r.resize_buffer(self.config.width, self.config.height)
                self._grown = None

    def _index_shadows(self) -> None:
        """Each contact-shadow geom's object: (body id, footprint centre in the body frame, shift away from the
        sun in the base frame, layer, rest height, alpha)."""
        m = self.model
        self._shadows: dict[int, tuple] = {}
        by_name = {p.spec.name: p for p in self.placed}
        # the shadow falls a little the way the sun shines, by an eighth of the object's height
        away = np.asarray(self.look.sun_dir[:2], float)
        away = away / max(np.linalg.norm(away), 1e-9)
        for gid in range(m.ngeom):
            name = m.geom(gid).name
            if not name.startswith("shadow/"):
                continue
            obj = name.split("/")[1]
            spec = by_name[obj].spec
            corners = lib.footprint_corners(spec)
            centre = (corners[:, :2].min(0) + corners[:, :2].max(0)) / 2
            # the compiler moved the mesh to its own centre and axes and put the geom where it was: keep that
            local = m.geom_pos[gid] - [0.0, 0.0, -1.0]
            Rg = np.zeros(9)
            mujoco.mju_quat2Mat(Rg, m.geom_quat[gid])
            self._shadows[gid] = (m.body(obj).id, centre + local[:2], away * 0.12 * spec.height, local[2],
                                  Rg.reshape(3, 3), float(by_name[obj].pos[2]), float(m.mat_rgba[m.geom_matid[gid]][3]))
        self._no_shadow_option = mujoco.MjvOption()
        self._no_shadow_option.geomgroup[SHADOW_GROUP] = 0

    def _place_shadows(self, scene: mujoco.MjvScene) -> None:
        """Put each contact shadow under its object as it is now; fade it as the object rises or tips."""
        d = self.data
        for i in range(scene.ngeom):
            g = scene.geoms[i]
            info = self._shadows.get(int(g.objid)) if g.objtype == mujoco.mjtObj.mjOBJ_GEOM else None
            if info is None:
                continue
            body, off, shift, dz, Rg, z0, alpha = info
            R = d.xmat[body].reshape(3, 3)
            p = d.xpos[body]
            c, s = R[0, 0], R[1, 0]
            n = np.hypot(c, s) or 1.0
            c, s = c / n, s / n
            upright = np.clip((R[2, 2] - 0.92) / 0.06, 0.0, 1.0)
            resting = np.clip(1.0 - min(p[2] - z0, p[2]) / 0.03, 0.0, 1.0)
            g.pos[:] = (p[0] + c * off[0] - s * off[1] + shift[0], p[1] + s * off[0] + c * off[1] + shift[1],
                        p[2] + 0.0003 + dz)
            g.mat[:] = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ Rg
            g.rgba[3] = alpha * upright * resting

    def _update(self, cid: int, r: mujoco.Renderer | None = None) -> None:
        r = r or self.renderer
        # contact shadows are for the eye: out of depth and segmentation images
        plain = not (getattr(r, "_depth_rendering", False) or getattr(r, "_segmentation_rendering", False))
        if self._shadows and not plain:
            r.update_scene(self.data, camera=cid, scene_option=self._no_shadow_option)
        else:
            r.update_scene(self.data, camera=cid)
            if self._shadows:
                self._place_shadows(r.scene)
        flags = r.scene.flags
        flags[mujoco.mjtRndFlag.mjRND_SHADOW] = self.config.shadows
        flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
        flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = 0
        flags[mujoco.mjtRndFlag.mjRND_HAZE] = 0

    @_on_gl
    def render_rgb(self, camera: str = "cam1", scale: int = 1) -> np.ndarray:
        with self._detail(scale) as r:
            self._update(self._cam_id(camera), r)
            return r.render().copy()

    @_on_gl
    def render_depth(self, camera: str = "cam1", scale: int = 1) -> np.ndarray:
        with self._detail(scale) as r:
            r.enable_depth_rendering()
            try:
                self._update(self._cam_id(camera), r)
                return r.render().astype(np.float32)
            finally:
                r.disable_depth_rendering()

    @_on_gl
    def render_seg(self, camera: str = "cam1", only: set[str] | None = None, scale: int = 1) -> np.ndarray:
        """Label index per pixel; with ``only``, every geom not of those labels is left out (unoccluded view)."""
        m = self.model
        saved = None
        if only is not None:
            keep = np.isin(self._geom_label[:-1], [self.labels.index(x) for x in only])
            saved = m.geom_group.copy()
            m.geom_group[~keep] = 5  # a group the default options do not draw
        try:
            with self._detail(scale) as r:
                r.enable_segmentation_rendering()
                try:
                    self._update(self._cam_id(camera), r)
                    raw = r.render()
                finally:
                    r.disable_segmentation_rendering()
        finally:
            if saved is not None:
                m.geom_group[:] = saved
        ids = np.where(raw[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM), raw[..., 0], -1)
        return self._geom_label[ids]

    @_on_gl
    def render_alone(self, name: str, elevation_deg: float = -50.0, azimuth_deg: float = 25.0,
                     fill: float = 0.85) -> np.ndarray:
        """RGB of object ``name`` alone on the table (nothing else drawn: no robot, no other object), seen
        from a free camera aimed at it from ``elevation_deg`` and ``azimuth_deg`` (MuJoCo's: 0 looks from
        the robot's side) and close enough that it fills about ``fill`` of the image's height: how a person
        checks that the object looks like what it is (the contact sheet of ``zsip render``)."""
        self._check_object(name)
        m, d = self.model, self.data
        bid = m.body(name).id
        mine = m.geom_bodyid == bid
        own_shadow = [g for g, info in self._shadows.items() if info[0] == bid]
        keep = mine | np.isin(np.arange(m.ngeom), [m.geom("table").id, *own_shadow])
        saved = m.geom_group.copy()
        m.geom_group[~keep & (m.geom_group != HIDDEN_GROUP)] = 5  # a group no option draws
        head = m.vis.headlight
        lamp = (head.diffuse.copy(), head.ambient.copy())
        head.diffuse[:] = 0.45  # a lamp at the viewer: the side it sees is lit, wherever the sun is
        try:
            ids = np.flatnonzero(mine & (saved != HIDDEN_GROUP))
            lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
            for g in ids:  # the drawn geoms' bounding spheres are enough to frame it
                c, r = d.geom_xpos[g], m.geom_rbound[g]
                lo, hi = np.minimum(lo, c - r), np.maximum(hi, c + r)
            centre = (lo + hi) / 2
            radius = max(float(np.max(hi - lo)) / 2, 0.008)
            cam = mujoco.MjvCamera()
            cam.type = mujoco.mjtCamera.mjCAMERA_FREE
            cam.lookat[:] = centre
            cam.elevation, cam.azimuth = elevation_deg, azimuth_deg
            cam.distance = radius / np.tan(np.radians(self.config.cam1_fovy) / 2) / fill
            r = self.renderer
            r.update_scene(d, camera=cam)
            if self._shadows:
                self._place_shadows(r.scene)
            r.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
            r.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
            r.scene.flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = 0
            r.scene.flags[mujoco.mjtRndFlag.mjRND_HAZE] = 0
            return r.render().copy()
        finally:
            m.geom_group[:] = saved
            head.diffuse[:], head.ambient[:] = lamp

    @_on_gl
    def render(self, camera: str = "cam1", depth: bool | None = None, scale: int = 1) -> Frame:
        """RGB, depth (cam1 only unless asked), segmentation and camera of one view, at the current state.

        ``scale`` renders at that multiple of the configured size (a camera's
        native resolution, for zoomed views), with the intrinsics to match.
        """
        if depth is None:
            depth = camera == "cam1"
        with self._detail(scale):  # a detail frame grows the offscreen buffer once for its three images
            return Frame(
                rgb=self.render_rgb(camera, scale),
                depth=self.render_depth(camera, scale) if depth else None,
                seg=self.render_seg(camera, scale=scale),
                labels=list(self.labels),
                camera=self.camera_info(camera, scale),
                state=self.snapshot(),
            )

    # ------------------------------------------------------------ state
    def snapshot(self) -> SimState:
        """What the world looks like now, small enough to keep on every frame: time, qpos, qvel, mocap."""
        vec = np.empty(mujoco.mj_stateSize(self.model, SNAPSHOT_SPEC))
        mujoco.mj_getState(self.model, self.data, vec, SNAPSHOT_SPEC)
        vec.flags.writeable = False
        return SimState(vec)

    @contextmanager
    def restored(self, state: SimState) -> Iterator[World]:
        """The world at ``state`` for the ``with`` block, then exactly as it was before (every field of ``data``).

        For judging a past frame (``frame.state``) at the instant it shows;
        nothing may step the physics inside the block.
        """
        keep = mujoco.MjData(self.model)
        mujoco.mj_copyData(keep, self.model, self.data)
        try:
            mujoco.mj_setState(self.model, self.data, np.asarray(state.vector), SNAPSHOT_SPEC)
            mujoco.mj_forward(self.model, self.data)
            yield self
        finally:
            mujoco.mj_copyData(self.data, self.model, keep)

    @_on_gl
    def close(self) -> None:
        _RENDERING.discard(self)
        self._grown = None
        for r in [*self._detail_renderers.values(), self._renderer]:  # views first: they share the context
            if r is not None:
                r.close()
        self._renderer, self._detail_renderers = None, {}

    def __enter__(self) -> World:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def describe(world: World) -> dict:
    """A JSON-ready description of the scene: objects with poses and descriptions, cameras."""
    return {
        "objects": {
            n: {**world.object_pose(n).to_dict(), "description": s.description, "mass_kg": s.mass,
                "height_m": s.height, "static": s.static}
            for n, s in world.objects.items()
        },
        "marker": {"id": MARKER_ID, "dictionary": "DICT_4X4_50", "size_m": MARKER_SIZE,
                   "pos": [MARKER_POS[0], MARKER_POS[1], 0.0005]},
        "cameras": {c: world.camera_info(c).to_dict() for c in world.cameras},
        "robot": {"arm_joints": world.arm_joints.tolist()},
        "labels": world.labels,
    }

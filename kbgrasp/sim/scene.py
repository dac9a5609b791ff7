"""The knife scene: WAM + BarrettHand on a table, a knife standing edge-down in a foam slot.

World frame = the WAM base frame: origin at the centre of the mounting face, z up, x
ahead. The table top is level with the mounting face (z = 0), the placement
the reach study found to reach every yaw for both tasks (models/README.md, "Reach: why the
knife stands 0.70 m ahead").

The knife's yaw axis is the vertical through the heel of its edge, KNIFE_DISTANCE ahead
of the J1 axis; yaw 0 points the tip along +x. The foam base is a static body turned
with the knife: a block under the straight part of the edge only (the handle overhangs
one end, so a hand can wrap the handle from the side; the curved part of the blade
overhangs the other) with a slot whose walls squeeze the blade by 0.05 mm per side and
whose bottom carries the edge
(models/README.md, "Foam slot": holds at any yaw, pulls out with a few newtons). The foam
is as tall as it needs to be to put the handle centre HANDLE_HEIGHT above the table,
for every knife (the height the reach study assumed).

Contact model (models/README.md says why): elliptic cones, impratio 10, condim 6 on
hand pads and knife, NoSlip iterations as configured, implicitfast at 2 ms.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import mujoco
import numpy as np

from kbgrasp.knife.dims import PRESETS, KnifeDims, knife_label
from kbgrasp.knife.geometry import KnifeGeometry, build_knife
from kbgrasp.knife.model import knife_spec
from kbgrasp.paths import SCENES_DIR
from kbgrasp.psi import yaw_quat
from kbgrasp.sim.cameras import add_cameras
from kbgrasp.robot.spec import wam_bhand_spec

KNIFE_PREFIX = "knife/"
KNIFE_BODY = KNIFE_PREFIX + "knife"

KNIFE_DISTANCE = 0.70  # [m] J1 axis to the knife's yaw axis (models/README.md, "Reach")
HANDLE_HEIGHT = 0.10  # [m] handle centre above the table top
MIN_FOAM_HEIGHT = 0.03  # [m]
SLOT_SQUEEZE = 0.00005  # [m] per side: slot gap = blade thickness - 2 x this
FOAM_END_GAP = 0.002  # [m] from the bolster to the foam's end face
FOAM_HALF_WIDTH = 0.04  # [m] across the blade
TABLE_HALF = (0.7, 0.6, 0.025)  # [m]
TABLE_CENTER_X = 0.4  # [m]

# Cutting board for the tool-use stroke: under the blade (not under the hand) at the height
# the edge reaches when the knife has been lifted CUT_LIFT, minus BOARD_DROP, so the stroke
# starts by lowering the knife onto it. It collides only during the stroke (the
# protocol switches it on), so it cannot get in the way of the grasp.
CUT_LIFT = 0.15  # [m]
BOARD_DROP = 0.04  # [m]
BOARD_HALF = (None, 0.06, 0.01)  # [m] length follows the blade
BOARD_FRICTION = (0.4, 0.005, 0.0001)  # wood (models/README.md, "Cutting board friction")
BOARD_GEOM = "board"
# The field world's board: a block lying on the table beside the foam, parallel to the blade
# and as long as today's, centred FIELD_BOARD_OFFSET from the blade's plane on the side
# FIELD_BOARD_SIDE (-1: beyond the face away from the robot, which the hand does not take;
# the board toward the robot lost yaws 90/180/270 at 0.70 m in the reach sweep). Its top is
# FIELD_BOARD_RAISE above the bottom of the foam slot (5.5 to 12 cm up): the hand that wraps
# the handle reaches about 9 cm below the handle's centre and so clears the table as it did
# at the grasp, and the arm reaches the draw at the paper's spot at every yaw (docs/world.md).
FIELD_BOARD_HALF_WIDTH = 0.04  # [m] across the blade
FIELD_BOARD_OFFSET = 0.095  # [m]
FIELD_BOARD_RAISE = 0.03  # [m] the board's top above the slot's bottom
FIELD_BOARD_SIDE = -1

# Contact values (models/README.md, "Contact and solver settings every later step uses").
KNIFE_FRICTION = (1.0, 0.02, 0.001)
FOAM_FRICTION = (0.3, 0.005, 0.0001)
FOAM_SOLREF = (0.02, 1.0)
FOAM_SOLIMP = (0.9, 0.95, 0.001, 0.5, 2.0)
OBJECT_CONTYPE, KNIFE_CONAFFINITY, SCENERY_CONAFFINITY = 1, 3, 2


def slot_depth(dims: KnifeDims) -> float:
    """[m] how deep the edge sits in the foam: 10 mm (the measured slot), less for
    narrow blades so that a fingertip pinch still finds blade above the foam."""
    return float(np.clip(0.25 * dims.width_cm / 100.0, 0.006, 0.010))


@dataclass(frozen=True)
class Placement:
    """What is placed: a knife and its pose on the table.

    In the paper's world the knife always stands on one spot (its yaw axis
    ``KNIFE_DISTANCE`` ahead of the base) and has the one shape scaled to its box; the yaw
    about the vertical is all that varies. The field world also moves it (``x``, ``y``) and
    gives it a family's shape (``family``, ``shape_seed``).
    Degrees become a quaternion here, once (:attr:`quat`); everything that needs the
    rotation or the side facing the robot asks the placement.
    """

    knife: KnifeDims
    yaw_deg: float = 0.0
    # Where the yaw axis (the vertical through the heel of the edge) meets the table, in the
    # world frame [m]. The paper's world keeps today's spot; the field world draws it from
    # the reachable set.
    x: float = KNIFE_DISTANCE
    y: float = 0.0
    # The knife's shape beyond its bounding box: hidden state of the world, never told to a
    # planner. "paper" is the one shape scaled to its box (docs/knives.md).
    family: str = "paper"
    shape_seed: int = 0
    # Which world the knife stands in (kbgrasp.world): "paper" hangs the cutting board above
    # the foam, collisions off until the stroke; "field" lays it on the table beside the
    # foam (:func:`board_frame`), collisions always on, and tool use carries the knife to it.
    world: str = "paper"

    @property
    def axis_xy(self) -> np.ndarray:
        """[m] the yaw axis on the table (world frame)."""
        return np.array([self.x, self.y])

    @cached_property
    def quat(self) -> np.ndarray:
        """(w, x, y, z) with w >= 0: the rotation about +z by the yaw (psi's O block)."""
        return yaw_quat(self.yaw_deg)

    @cached_property
    def face_normal_xy(self) -> np.ndarray:
        """The knife's +y face normal in the world's xy plane."""
        yaw = np.radians(self.yaw_deg)
        return np.array([-np.sin(yaw), np.cos(yaw)])

    def robot_facing_side(self, knife_pos_xy: np.ndarray) -> int:
        """+1 if the knife's +y face looks toward the robot base (the world origin), else -1."""
        return 1 if float(self.face_normal_xy @ (-np.asarray(knife_pos_xy))) >= 0.0 else -1


# Stages in which the hand holds the knife off the foam (kbgrasp.sim.protocols). MuJoCo's
# NoSlip post-solver is a global option that may change between steps; it is what keeps a
# held knife from creeping in the hand, and it is all cost while nothing is held.
HELD_STAGES = frozenset({"lift", "hold", "carry", "handover", "stroke"})


@dataclass(frozen=True)
class Physics:
    """The simulator's settings, apart from what is placed (models/README.md says why)."""

    timestep: float = 0.004  # [s]
    noslip_iterations: int = 6  # while a pinch holds the knife (HELD_STAGES, the blade between fingertips); 3 at 2 ms
    impratio: float = 10.0
    friction_scale: float = 1.0  # scales every friction coefficient (robustness studies)
    # While a wrap holds the knife (the handle in the hand) and before the lift (reach,
    # approach, close): no NoSlip. None would mean noslip_iterations. The paired comparison of
    # benchmarks/physics_paired.py (models/README.md) flipped 0 of 528 grasps and halved the cost.
    noslip_wrap: int | None = 0
    noslip_unheld: int | None = 0
    noslip_tolerance: float = 1e-5  # MuJoCo's default is 1e-6; the pinch's creep is the same at 1e-5

    def noslip_for(self, stage: str, grip: str = "pinch") -> int:
        """NoSlip iterations for ``stage`` of a grasp whose ``grip`` is "pinch" or "wrap"."""
        if stage not in HELD_STAGES:
            return self.noslip_iterations if self.noslip_unheld is None else self.noslip_unheld
        if grip == "wrap" and self.noslip_wrap is not None:
            return self.noslip_wrap
        return self.noslip_iterations


DEFAULT_PHYSICS = Physics()


@dataclass(frozen=True)
class KnifePose:
    """Where the knife of a placement stands, in the world frame, resolved for its geometry."""

    placement: Placement
    geometry: KnifeGeometry
    pos: np.ndarray  # bbox centre [m]
    foam_top: float  # [m] above the table
    slot_depth: float  # [m]

    @property
    def yaw_deg(self) -> float:
        return self.placement.yaw_deg

    @property
    def quat(self) -> np.ndarray:
        return self.placement.quat

    @cached_property
    def rotation(self) -> np.ndarray:
        mat = np.zeros(9)
        mujoco.mju_quat2Mat(mat, self.quat)
        return mat.reshape(3, 3)

    def to_world(self, point_in_knife: np.ndarray) -> np.ndarray:
        return self.pos + self.rotation @ np.asarray(point_in_knife, dtype=float)

    def robot_facing_side(self) -> int:
        """+1 if the knife's +y face looks toward the robot base, else -1."""
        return self.placement.robot_facing_side(self.pos[:2])


@dataclass
class Scene:
    """A compiled scene and where its parts are."""

    placement: Placement
    physics: Physics
    model: mujoco.MjModel
    pose: KnifePose
    knife_geom_ids: dict[str, tuple[int, ...]] = field(default_factory=dict)  # by part

    def set_board_collision(self, on: bool) -> None:
        """Switch the cutting board's collisions on (for the stroke) or off; the field
        world's board lies on the table and always collides."""
        if self.placement.world == "field":
            on = True
        board = self.model.geom(BOARD_GEOM).id
        body = self.model.geom_bodyid[board]
        contype, conaffinity = (OBJECT_CONTYPE, SCENERY_CONAFFINITY) if on else (0, 0)
        # The broad phase filters by the body-level masks MuJoCo computed at compile time too.
        self.model.geom_contype[board] = self.model.body_contype[body] = contype
        self.model.geom_conaffinity[board] = self.model.body_conaffinity[body] = conaffinity

    def new_data(self) -> mujoco.MjData:
        """Fresh data with the arm at ``home``, fingers open, the knife in the foam."""
        data = mujoco.MjData(self.model)
        mujoco.mj_resetDataKeyframe(self.model, data, self.model.key("home").id)
        mujoco.mj_forward(self.model, data)
        return data


def place_knife(placement: Placement, geometry: KnifeGeometry | None = None) -> KnifePose:
    """Resolve a placement: the knife's geometry (``geometry``, if already built for it), and
    where its bbox centre and the foam are."""
    dims = placement.knife
    if geometry is None:
        geometry = build_knife(dims, placement.family, placement.shape_seed)
    depth = slot_depth(dims)
    handle_above_edge = geometry.handle_center[2] - geometry.edge_z
    foam_top = max(MIN_FOAM_HEIGHT, HANDLE_HEIGHT - handle_above_edge + depth)
    heel_x = geometry.blade_x[0]
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, placement.quat)
    # The yaw axis through the heel: bbox centre = axis point - R (heel_x, 0, 0).
    centre_z = foam_top - depth - geometry.edge_z
    pos = np.array([placement.x, placement.y, centre_z]) - rot.reshape(3, 3) @ np.array([heel_x, 0.0, 0.0])
    return KnifePose(placement, geometry, pos, foam_top, depth)


def _add_table(world: mujoco.MjsBody) -> None:
    hx, hy, hz = TABLE_HALF
    world.add_geom(name="table", type=mujoco.mjtGeom.mjGEOM_BOX, size=[hx, hy, hz],
                   pos=[TABLE_CENTER_X, 0.0, -hz], rgba=[0.55, 0.42, 0.3, 1])
    world.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 0.05],
                   pos=[0, 0, -0.75], rgba=[0.3, 0.32, 0.35, 1])


def _add_foam(world: mujoco.MjsBody, pose: KnifePose) -> list[mujoco.MjsGeom]:
    """Foam base in the knife's yaw frame: a block under the slot bottom and two walls."""
    g = pose.geometry
    x0 = g.bolster_x[1] + FOAM_END_GAP
    # The foam ends where the edge starts to curve up: the straight edge is what sits in it,
    # and the curved strips' walls would only add contacts (36 instead of 12 per step).
    x1 = g.straight_edge_x[1] - 0.001
    gap = g.blade_thickness - 2 * SLOT_SQUEEZE
    bottom = pose.foam_top - pose.slot_depth
    foam = world.add_body(name="foam", pos=pose.to_world([0.5 * (x0 + x1), 0.0, 0.0]) * [1, 1, 0],
                          quat=pose.quat)
    half_x = 0.5 * (x1 - x0)
    rgba = [0.85, 0.85, 0.6, 1]
    geoms = [foam.add_geom(name="foam_base", type=mujoco.mjtGeom.mjGEOM_BOX,
                           size=[half_x, FOAM_HALF_WIDTH, 0.5 * bottom], pos=[0, 0, 0.5 * bottom], rgba=rgba)]
    wall_half_y = 0.5 * (FOAM_HALF_WIDTH - 0.5 * gap)
    for side, name in ((1, "foam_wall_left"), (-1, "foam_wall_right")):
        geoms.append(foam.add_geom(
            name=name, type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[half_x, wall_half_y, 0.5 * pose.slot_depth],
            pos=[0, side * (0.5 * gap + wall_half_y), bottom + 0.5 * pose.slot_depth], rgba=rgba))
    return geoms


@dataclass(frozen=True)
class BoardFrame:
    """Where the cutting board of a placement is: centre [m, world], quaternion, half sizes [m]."""

    centre: np.ndarray
    quat: np.ndarray
    half: tuple[float, float, float]
    offset: np.ndarray  # [m, world, horizontal] from the blade's plane to the board's centre line

    @property
    def top(self) -> float:
        """[m] height of the board's top face above the table."""
        return float(self.centre[2] + self.half[2])


def board_frame(pose: KnifePose) -> BoardFrame:
    """The cutting board, along the blade from 12 mm past the bolster to 2 cm past the tip:
    hanging above the foam (paper world) or lying on the table beside it (field world)."""
    g = pose.geometry
    x0, x1 = g.bolster_x[1] + 0.012, g.blade_x[1] + 0.02
    if pose.placement.world == "field":
        side = FIELD_BOARD_SIDE * pose.robot_facing_side()
        offset = pose.rotation @ np.array([0.0, side * FIELD_BOARD_OFFSET, 0.0])
        top = pose.foam_top - pose.slot_depth + FIELD_BOARD_RAISE
        half = (0.5 * (x1 - x0), FIELD_BOARD_HALF_WIDTH, 0.5 * top)
        centre = pose.to_world([0.5 * (x0 + x1), 0.0, 0.0]) * [1, 1, 0] + offset + [0, 0, half[2]]
        return BoardFrame(centre, pose.quat, half, offset)
    top = pose.foam_top - pose.slot_depth + CUT_LIFT - BOARD_DROP
    centre = pose.to_world([0.5 * (x0 + x1), 0.0, 0.0]) * [1, 1, 0] + [0, 0, top - BOARD_HALF[2]]
    return BoardFrame(centre, pose.quat, (0.5 * (x1 - x0), BOARD_HALF[1], BOARD_HALF[2]), np.zeros(3))


BOARD_TOUCH = "board_touch"  # touch sensor: the normal force of every contact on the board [N]
BOARD_TOUCH_MARGIN = 0.005  # [m] the sensor's zone reaches this far past the board's faces


def _add_board(spec: mujoco.MjSpec, pose: KnifePose) -> mujoco.MjsGeom:
    frame = board_frame(pose)
    board = spec.worldbody.add_body(name="board", pos=frame.centre, quat=frame.quat)
    # A touch sensor reads in C, every step, what the stroke samples every step (the board's
    # normal force): the Python scan of the contact list it replaces cost as much as the step.
    zone = board.add_site(name=BOARD_TOUCH, type=mujoco.mjtGeom.mjGEOM_BOX,
                          size=[h + BOARD_TOUCH_MARGIN for h in frame.half], group=5, rgba=[0, 0, 0, 0])
    spec.add_sensor(name=BOARD_TOUCH, type=mujoco.mjtSensor.mjSENS_TOUCH,
                    objtype=mujoco.mjtObj.mjOBJ_SITE, objname=zone.name)
    return board.add_geom(name=BOARD_GEOM, type=mujoco.mjtGeom.mjGEOM_BOX,
                          size=list(frame.half), rgba=[0.76, 0.6, 0.42, 1],
                          friction=BOARD_FRICTION, priority=1, contype=0, conaffinity=0)


def build_scene_spec(placement: Placement, physics: Physics = DEFAULT_PHYSICS) -> tuple[mujoco.MjSpec, KnifePose]:
    """The scene as an MjSpec (not compiled), and where the knife stands."""
    spec = wam_bhand_spec()  # the robot at the world origin; the scene is built around it
    spec.modelname = "kbgrasp_knife_scene"
    opt = spec.option
    opt.timestep = physics.timestep
    opt.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    opt.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    opt.impratio = physics.impratio
    opt.noslip_iterations = physics.noslip_iterations
    opt.noslip_tolerance = physics.noslip_tolerance
    spec.visual.global_.offwidth = 1280
    spec.visual.global_.offheight = 720
    spec.worldbody.add_light(name="top", pos=[0.5, 0, 2.0], dir=[0, 0, -1], diffuse=[0.8, 0.8, 0.8])
    spec.worldbody.add_camera(name="overview", pos=[1.6, -1.0, 0.9], xyaxes=[0.53, 0.85, 0, -0.3, 0.19, 0.93])
    add_cameras(spec)  # the robot's depth cameras (kbgrasp.sim.cameras); no physics

    pose = place_knife(placement)
    _add_table(spec.worldbody)
    scenery = _add_foam(spec.worldbody, pose) + [spec.geom("table"), spec.geom("floor")]
    for geom in scenery:
        geom.contype, geom.conaffinity = OBJECT_CONTYPE, SCENERY_CONAFFINITY
    _add_board(spec, pose)
    for geom in scenery[:3]:  # foam: its values win against the knife's (priority)
        geom.priority = 1
        geom.friction = np.array(FOAM_FRICTION) * [physics.friction_scale, 1, 1]
        geom.solref = FOAM_SOLREF
        geom.solimp = FOAM_SOLIMP

    knife = knife_spec(pose.geometry)
    spec.attach(knife, frame=spec.worldbody.add_frame(pos=pose.pos, quat=pose.quat),
                prefix=KNIFE_PREFIX)
    for box in pose.geometry.collision:
        geom = spec.geom(KNIFE_PREFIX + box.name)
        geom.contype, geom.conaffinity = OBJECT_CONTYPE, KNIFE_CONAFFINITY
        geom.condim = 6
        geom.friction = np.array(KNIFE_FRICTION) * [physics.friction_scale, 1, 1]

    if physics.friction_scale != 1.0:
        for geom in spec.geoms:
            if geom.name.startswith("hand/") and geom.contype:
                geom.friction = np.array(geom.friction) * [physics.friction_scale, 1, 1]
    return spec, pose


DEFAULT_SCENE_FILE = SCENES_DIR / "knife_scene.xml"
DEFAULT_SCENE_KNIFE = "train-1"


def write_scene_xml(path: Path = DEFAULT_SCENE_FILE, placement: Placement | None = None) -> Path:
    """Write a scene as a standalone MJCF file (the knife mesh inline), e.g. for
    ``python -m mujoco.viewer --mjcf scenes/knife_scene.xml``."""
    placement = placement or Placement(PRESETS[DEFAULT_SCENE_KNIFE], 0.0)
    spec, _ = build_scene_spec(placement)
    spec.compile()
    header = (
        f"<!-- Generated by kbgrasp.sim.scene.write_scene_xml: knife {knife_label(placement.knife)} at yaw "
        f"{placement.yaw_deg:g} deg; do not edit (run scripts/make_models.py). -->\n"
    )
    path.write_text(header + spec.to_xml())
    return path


def build_scene(placement: Placement, physics: Physics = DEFAULT_PHYSICS) -> Scene:
    """Compile the scene of ``placement`` under ``physics``."""
    spec, pose = build_scene_spec(placement, physics)
    model = spec.compile()
    parts: dict[str, list[int]] = {}
    for box in pose.geometry.collision:
        parts.setdefault(box.part, []).append(model.geom(KNIFE_PREFIX + box.name).id)
    return Scene(placement, physics, model, pose, {k: tuple(v) for k, v in parts.items()})

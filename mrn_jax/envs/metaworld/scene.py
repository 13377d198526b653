"""MJCF builder: the Sawyer scene (table + mocap-driven gripper) plus a task.

Written for MJX from the dimensions of Meta-world's ``scene/basic_scene.xml``
and ``objects/assets/xyz_base.xml`` (Farama-Foundation/Metaworld):

* The hand: in the tasks' default config (``hand = "arm"``) it ends the
  original's 7-joint Sawyer chain (:mod:`mrn_jax.envs.metaworld.arm`),
  welded to the ``mocap`` body as in the original. With ``hand = "free"`` the arm is left out: the
  ``hand`` body hangs on three world-aligned slide joints (``hand_x/y/z``,
  qpos = displacement from ``HAND_ORIGIN``), pulled to the mocap by a
  ``connect`` equality (time constant 0.0275 s for the arm's lag,
  :func:`compose_xml`) and down by the arm's weight (``ARM_LOAD``, applied
  by the env). Either way its orientation is the original ``mocap_quat``
  (1, 0, 1, 0)/sqrt(2), so the hand frame, the claws, pads and
  end-effector sites sit where the original puts them (hand local x points
  down, local y is world y, local z is world x).
* Fingers: ``rightclaw``/``leftclaw`` on slides ``r_close`` (0..0.04) and
  ``l_close`` (-0.03..0), armature 100, damping 1000, driven by two position
  actuators (kp 400, ctrlrange -1 1), as in the original. Each finger has
  the original's two box colliders, the claw (``rightclaw_it``, outside) and
  the pad (``rightpad_geom``, inside), each with the original's contact
  surface (:data:`HAND_SURFACES`; a pair's attributes are MuJoCo's mix of
  its two colliders', :func:`contact`). Sites
  ``rightEndEffector``/``leftEndEffector`` are at the finger tips (local
  x = 0.045).
* The gripper-base mesh (``eGripperBase``, the part that pushes the button and
  the window handle) is collided, as MuJoCo does, by its convex hull:
  ``hand_base_col`` is a mesh of 37 of the hull's vertices
  (:data:`GRIPPER_BASE_HULL`), within 2.5 mm of the whole hull, spanning
  (-0.007, 0, 0.066) +- (0.033, 0.053, 0.027) from the hand in world axes.
* The table top is a plane at z = 0 (the original's collision box top).
* Every geom has ``contype = conaffinity = 0``; contacts exist only through
  the task's explicit ``<pair>`` elements, and the list is complete: each of
  the hand's five colliders (``HAND_GEOMS``) is paired with every object
  collider it can reach, from every side (:func:`hand_pairs`), as every
  geom of the original's gripper collides with every object. What cannot
  meet is left out: the base (0.039 m and more above the hand) never comes
  down to the table (the mocap floor, z >= 0.05, holds the hand at about
  0.046 and up), and geoms in ``DRAWN_ONLY_GROUP`` are drawn, not
  collided (each lies inside a collider that stands for it).
  ``tests/test_metaworld_contacts.py`` checks this for every task.
* Solver: Newton, 4 iterations (a task may set more: hammer 8), 8
  line-search iterations, pyramidal cone
  with each contact as soft as under the original's elliptic cone
  (:func:`soften_as_elliptic`; the original: 50 iterations, tolerance
  1e-10, elliptic cone).

A task adds bodies to ``<worldbody>`` and names the geom pairs that may touch.
"""

from __future__ import annotations

import dataclasses
import os
import xml.etree.ElementTree as ET

import numpy as np

from mrn_jax.envs.metaworld import arm

# Where the hand body and the mocap body sit when the hand slides are at 0.
HAND_ORIGIN = (0.0, 0.6, 0.2)
# Orientation of hand and mocap: Meta-world's mocap_quat (1, 0, 1, 0), unit.
HAND_QUAT = (0.7071067811865476, 0.0, 0.7071067811865476, 0.0)
# Names of the hand's colliders, for task contact pairs.
HAND_BASE_GEOM = "hand_base_col"
RIGHT_PAD_GEOM = "rightpad_geom"
LEFT_PAD_GEOM = "leftpad_geom"
RIGHT_CLAW_GEOM = "rightclaw_it"
LEFT_CLAW_GEOM = "leftclaw_it"
PAD_GEOMS = (RIGHT_PAD_GEOM, LEFT_PAD_GEOM)
CLAW_GEOMS = (RIGHT_CLAW_GEOM, LEFT_CLAW_GEOM)
FINGER_GEOMS = PAD_GEOMS + CLAW_GEOMS
HAND_GEOMS = (HAND_BASE_GEOM,) + FINGER_GEOMS
TABLE_GEOM = "table_top"
# MJCF geom group of geoms that are drawn but never collide.
DRAWN_ONLY_GROUP = 2


def _vec(v) -> str:
  return " ".join(f"{float(x):.10g}" for x in v)


@dataclasses.dataclass(frozen=True)
class Surface:
  """A collider's contact parameters in the original scene.

  Attributes:
    condim: contact dimensionality (3: sliding friction; 4: and torsional).
    friction: sliding, torsional and rolling coefficients.
    solref: (time constant, damping ratio) of the contact's reference.
    solimp: (dmin, dmax, width) of its impedance.
    margin: distance (m) at which the contact becomes active.
  """

  condim: int = 3
  friction: tuple[float, float, float] = (1.0, 0.005, 0.0001)
  solref: tuple[float, float] = (0.02, 1.0)
  solimp: tuple[float, float, float] = (0.9, 0.95, 0.001)
  margin: float = 0.0


# The original's colliders: MuJoCo's defaults (the table, the gripper-base
# mesh), Meta-world's object classes (``*_col``), the pads and the claws.
MUJOCO_DEFAULT = Surface()
OBJECT = Surface(solref=(0.01, 1.0), solimp=(0.99, 0.99, 0.01))
PAD = Surface(condim=4, friction=(2.0, 0.1, 0.002), solref=(0.01, 1.0),
              solimp=(0.95, 0.99, 0.01), margin=0.001)
CLAW = Surface(condim=4, solimp=(0.8, 0.9, 0.01), margin=0.001)
HAND_SURFACES = {HAND_BASE_GEOM: MUJOCO_DEFAULT, RIGHT_PAD_GEOM: PAD,
                 LEFT_PAD_GEOM: PAD, RIGHT_CLAW_GEOM: CLAW,
                 LEFT_CLAW_GEOM: CLAW}


def contact(a: Surface, b: Surface) -> str:
  """``<pair>`` attributes for colliders ``a`` and ``b`` as MuJoCo mixes two
  geoms of equal priority and solmix: condim, friction and margin the
  larger, solref and solimp the mean."""
  mean = lambda x, y: tuple((p + q) / 2.0 for p, q in zip(x, y))
  slide, torsion, roll = (max(p, q) for p, q in zip(a.friction, b.friction))
  return (f'condim="{max(a.condim, b.condim)}" '
          f'friction="{_vec((slide, slide, torsion, roll, roll))}" '
          f'solref="{_vec(mean(a.solref, b.solref))}" '
          f'solimp="{_vec(mean(a.solimp, b.solimp))}" '
          f'margin="{max(a.margin, b.margin):.10g}"')


def hand_contact(hand_geom: str, surface: Surface = OBJECT) -> str:
  """The pair attributes of hand collider ``hand_geom`` and an object.

  MuJoCo's mix of the original collider's surface (:data:`HAND_SURFACES`;
  the gripper base has MuJoCo's defaults) with the object's, as the
  original computes for the same two geoms.
  """
  return contact(HAND_SURFACES[hand_geom], surface)


def hand_pairs(geom: str, surface: Surface = OBJECT,
               hand_geoms=HAND_GEOMS) -> tuple[tuple[str, ...], ...]:
  """Pairs of an object geom of ``surface`` with the hand's colliders.

  By default all five (base, both pads, both claws): the complete list a
  learned policy needs, since it can bring any side of the hand to any
  object.
  """
  return tuple((geom, g, hand_contact(g, surface)) for g in hand_geoms)


def all_hand_pairs(geoms, surface: Surface = OBJECT
                   ) -> tuple[tuple[str, ...], ...]:
  """:func:`hand_pairs` of each geom in ``geoms``: every hand collider
  against every one of them."""
  return tuple(p for g in geoms for p in hand_pairs(g, surface))


# Object-object contact of two Meta-world object colliders.
OBJECT_CONTACT = contact(OBJECT, OBJECT)
# The pads against the table plane: the finger tips come within millimetres
# of it when the hand is at the mocap floor, and below it when pushed down.
# The claws' bottoms are flush with the pads', so the pads hold both up.
# Natively the claws bear on the table too; with claw-table pairs our replay
# of sweep-into's expert (the fingers drag on the table) parted from native
# by 1.9 cm (hand) and 2.3 cm (puck) at step 50, against 0.6 and 1.0 without.
PAD_TABLE_CONTACT = contact(PAD, MUJOCO_DEFAULT)
PAD_TABLE_PAIRS = tuple((g, TABLE_GEOM, PAD_TABLE_CONTACT) for g in PAD_GEOMS)


@dataclasses.dataclass(frozen=True)
class TaskModel:
  """What a task adds to the scene.

  Attributes:
    worldbody: MJCF of the task's bodies (children of ``<worldbody>``).
    contact_pairs: ``(geom1, geom2)`` or ``(geom1, geom2, attributes)`` for
      explicit ``<pair>`` elements; ``attributes`` is extra XML attribute
      text such as ``'solref="0.01 1"'``. Unspecified pair attributes take
      MuJoCo's pair defaults (condim 3, solref 0.02 1, solimp 0.9 0.95 0.001,
      friction 1 1 0.005), not the geoms' values.
    defaults: optional ``<default>`` children (task geom/joint classes).
  """

  worldbody: str
  contact_pairs: tuple[tuple[str, ...], ...] = ()
  defaults: str = ""


# Downward force (N) on the hand slides standing for the arm's weight on the
# weld: the native hand hangs 4.0-4.8 mm below its mocap wherever it holds
# still (measured at three points of the workspace); 28 N on our weld gives
# the same 4 mm.
ARM_LOAD = 28.0

# The arm's reach. The original's hand hangs on a 7-joint arm whose shoulder
# (right_j1) meets its joint limit when the hand goes far out along y, and
# lower down sooner: over the sweep-into hole the native tcp stops at
# z ~ 0.067 while its mocap is at the floor of 0.05, 3.8 cm behind it in y.
# Fitted to the native tcp under a mocap walked to 875 points (x -0.3..0.3,
# y 0.4..1.0, z 0.05..0.3, contacts off): a sphere about ARM_REACH_CENTER of
# radius ARM_REACH_RADIUS, beyond which the tcp goes 1 / (1 + 1.89) of the
# way to its mocap (median error 0.3 cm where the reach binds, 8-13 cm
# without it). A spatial tendon from the centre to the hand, limited to
# the radius, stands for it (compose_xml's reach_timeconst sets how much
# it gives: ARM_REACH_TIMECONST matches that 1 / (1 + 1.89) best, median
# error 0.26 cm where the reach binds, against 0.50 at 0.02 and 0.63 at
# 0.016).
ARM_REACH_CENTER = (0.0, -0.0186, 0.5300)
ARM_REACH_RADIUS = 0.9688
ARM_REACH_TIMECONST = 0.018

# The gripper base's collider: the convex hull of the original's mesh
# (``eGripperBase``, 6693 vertices; MuJoCo collides a mesh by its hull, 883
# vertices here) reduced to 37 of its vertices, every vertex of the full
# hull within 2.4 mm of it (``native.py gripper`` records the full hull, and
# the tests check this). Hand-local coordinates (m). Its bottom edges are
# chamfered and its sides taper, so a handle pushed by the base's side lifts
# the hand as it rides up the slope, where a bounding box's vertical face
# let the hand slide down past it.
GRIPPER_BASE_HULL = (
    (-0.0918, -0.0484, -0.0002),
    (-0.0488, -0.0315, 0.0194),
    (-0.0680, -0.0514, -0.0196),
    (-0.0815, -0.0528, -0.0043),
    (-0.0680, -0.0514, 0.0138),
    (-0.0478, -0.0304, -0.0283),
    (-0.0467, -0.0495, -0.0050),
    (-0.0402, -0.0447, 0.0090),
    (-0.0403, -0.0439, -0.0150),
    (-0.0494, -0.0449, 0.0190),
    (-0.0618, -0.0461, 0.0238),
    (-0.0749, -0.0481, 0.0216),
    (-0.0854, -0.0493, 0.0137),
    (-0.0898, -0.0490, -0.0129),
    (-0.0836, -0.0484, -0.0222),
    (-0.0718, -0.0472, -0.0289),
    (-0.0585, -0.0458, -0.0290),
    (-0.0893, 0.0064, -0.0407),
    (-0.0487, 0.0303, -0.0289),
    (-0.0653, 0.0510, 0.0141),
    (-0.0810, 0.0527, 0.0012),
    (-0.0680, 0.0513, -0.0196),
    (-0.0804, 0.0491, 0.0176),
    (-0.0459, 0.0445, 0.0160),
    (-0.0642, 0.0463, 0.0240),
    (-0.0909, 0.0491, 0.0037),
    (-0.0884, 0.0495, -0.0147),
    (-0.0796, 0.0486, -0.0248),
    (-0.0651, 0.0471, -0.0293),
    (-0.0522, 0.0451, -0.0265),
    (-0.0408, 0.0451, -0.0148),
    (-0.0468, 0.0495, -0.0018),
    (-0.0398, 0.0434, 0.0091),
    (-0.0900, 0.0364, 0.0226),
    (-0.0900, -0.0365, 0.0226),
    (-0.0890, -0.0150, -0.0394),
    (-0.0891, 0.0226, -0.0357),
)

# Mass of the hand body and of the four finger parts (claws, pads).
HAND_BODY_MASS = 0.05
FINGER_PART_MASS = 0.0162
MOVING_MASS = HAND_BODY_MASS + 4 * FINGER_PART_MASS


def soften_as_elliptic(model) -> None:
  """Sets each frictional contact pair's impedance so that its pyramidal
  rows are as soft as an elliptic cone's normal row (in place).

  MuJoCo regularises a pyramidal edge row with ``R = (1 - d) / d * w_e``,
  where ``w_e = (1 + mu^2) w * 2 mu^2 / impratio`` for the bodies' inverse
  weight ``w``; the row's own inverse inertia is about ``(1 + mu^2) w``, so
  it is ``2 mu^2 / impratio`` times softer than the elliptic cone's normal
  row (``R = (1 - d) / d * w``) at the same impedance ``d``. At the
  fingers' friction of 2 that is 8 times: the pads then sank 9 mm into the
  hammer's handle where the original's sink 1-2 mm, and the handle slipped
  out of half of Meta-world's expert grasps. Dividing ``(1 - d) / d`` of
  ``solimp``'s ``dmin`` and ``dmax`` by that factor restores the softness;
  ``solref`` (the reference acceleration's time constant) is unchanged.

  Args:
    model: a compiled ``mujoco.MjModel`` with a pyramidal cone.
  """
  mu = np.asarray(model.pair_friction[:, 0], np.float64)
  factor = 2.0 * mu * mu / float(model.opt.impratio)
  frictional = (np.asarray(model.pair_dim) > 1) & (factor > 0)
  for k in (0, 1):
    d = np.asarray(model.pair_solimp[:, k], np.float64)
    ratio = (1.0 - d) / d / np.where(frictional, factor, 1.0)
    model.pair_solimp[:, k] = np.where(frictional,
                                       np.minimum(1.0 / (1.0 + ratio), 0.9999),
                                       d)


def compose_xml(task: TaskModel, *, hand_axis_mass=(0.2, 0.2, 2.3),
                hand_damping: float = 0.0,
                iterations: int = 4, ls_iterations: int = 8,
                weld_timeconst: float = 0.0275, cone: str = "pyramidal",
                reach_timeconst: float | None = None,
                hand: str = "free",
                arm_weld_timeconst: float = arm.WELD_TIMECONST) -> str:
  """The full MJCF string of the scene with ``task``'s objects.

  Args:
    task: the task's bodies and contact pairs.
    hand_axis_mass: effective mass (kg) of the hand along world x, y, z.
      In the original the weld pulls the end effector of a 7-joint arm; its
      translational effective mass ``1 / (J M^-1 J^T)_ii``, measured along
      the experts' paths, is about 0.2-0.3 (x), 0.2-0.4 (y), 2.3 (z). The
      weld's pulling stiffness scales with it (MuJoCo's constraint
      regularisation), so it sets how far the hand drives objects into their
      soft joint limits (e.g. the drawer, 4 cm past its range). Realised as
      joint armature on the slides on top of ``MOVING_MASS``.
    hand_damping: damping (N s/m) of the hand slides. Against the stiff
      connect it barely moves the hand (0 to 40 N s/m changed a 30-step
      full-speed move by 2 mm); the lag comes from ``weld_timeconst``.
    iterations: Newton solver iterations.
    ls_iterations: line-search iterations.
    cone: the friction cone, ``"pyramidal"`` (the original's is elliptic,
      which MJX runs 12-35 times slower here; :func:`soften_as_elliptic`
      gives the pyramidal contacts the elliptic ones' softness).
    reach_timeconst: ``solreflimit`` time constant (s) of the arm's reach,
      a spatial tendon from ``ARM_REACH_CENTER`` to the hand limited to
      ``ARM_REACH_RADIUS``; ``None`` leaves it out (a hand that reaches
      anywhere its mocap goes).
    hand: ``"free"``, the hand on three slides (above; ``hand_axis_mass``,
      ``hand_damping``, ``weld_timeconst`` and ``reach_timeconst`` stand in
      for the arm), or ``"arm"``, the hand at the end of the original's
      7-joint arm (:mod:`arm`) on the original's weld (torquescale 5);
      those four arguments are then unused.
    arm_weld_timeconst: the ``"arm"`` weld's time constant (s); the
      original's is 0.02.

  Returns:
    MJCF text that ``mujoco.MjModel.from_xml_string`` compiles.
  """
  pairs = list(task.contact_pairs)
  pair_xml = "\n    ".join(
      f'<pair geom1="{p[0]}" geom2="{p[1]}" {p[2] if len(p) > 2 else ""}/>'
      for p in pairs)
  origin, quat = _vec(HAND_ORIGIN), _vec(HAND_QUAT)
  armature = [float(m) - MOVING_MASS for m in hand_axis_mass]
  if min(armature) < 0:
    raise ValueError(f"hand_axis_mass must be >= {MOVING_MASS} kg per axis")
  if cone not in ("elliptic", "pyramidal"):
    raise ValueError(f"cone must be 'elliptic' or 'pyramidal', got {cone!r}")
  if hand not in ("free", "arm"):
    raise ValueError(f"hand must be 'free' or 'arm', got {hand!r}")
  reach_site, reach_xml = "", ""
  if reach_timeconst is not None and hand == "free":
    reach_site = (f'<site name="arm_shoulder" pos="{_vec(ARM_REACH_CENTER)}" '
                  'size="0.01" rgba="0 0 0 0"/>')
    reach_xml = f"""<tendon>
    <spatial name="arm_reach" limited="true"
             range="0 {float(ARM_REACH_RADIUS):.10g}"
             solreflimit="{float(reach_timeconst):.10g} 1">
      <site site="arm_shoulder"/>
      <site site="hand_reach"/>
    </spatial>
  </tendon>"""
  if hand == "arm":
    hand_xml = _arm_xml()
    equality = (f'<weld body1="mocap" body2="hand" '
                f'relpose="{_vec(arm.WELD_RELPOSE)}" '
                f'torquescale="{arm.WELD_TORQUESCALE:.10g}" '
                f'solref="{float(arm_weld_timeconst):.10g} 1"/>')
  else:
    hand_xml = f"""<body name="hand" pos="{origin}" quat="{quat}">
      <joint name="hand_x" type="slide" damping="{hand_damping}"
             armature="{armature[0]}" axis="0 0 1" limited="false"/>
      <joint name="hand_y" type="slide" damping="{hand_damping}"
             armature="{armature[1]}" axis="0 1 0" limited="false"/>
      <joint name="hand_z" type="slide" damping="{hand_damping}"
             armature="{armature[2]}" axis="-1 0 0" limited="false"/>
      <inertial pos="0 0 0" mass="{HAND_BODY_MASS}" diaginertia="1e-4 1e-4 1e-4"/>
{_gripper_xml()}
    </body>"""
    equality = (f'<connect body1="mocap" body2="hand" anchor="0 0 0" '
                f'solref="{float(weld_timeconst):.10g} 1"/>')
  return f"""<mujoco model="sawyer_mjx">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.0025" iterations="{iterations}"
          ls_iterations="{ls_iterations}" solver="Newton" cone="{cone}"
          jacobian="dense"/>
  <default>
    <geom contype="0" conaffinity="0" condim="3" friction="1 0.005 0.0001"/>
    <joint limited="true"/>
    {task.defaults}
  </default>
  <asset>
    <mesh name="gripper_base_hull" vertex="{_hull_vertices()}"/>
  </asset>
  <worldbody>
    <light directional="true" pos="0 -1 2" dir="0 1 -2"/>
    <geom name="{TABLE_GEOM}" type="plane" pos="0 0.6 0" size="0.7 0.4 0.02"
          rgba="0.55 0.4 0.3 1"/>
    <geom name="table_body" type="box" pos="0 0.6 -0.46" size="0.7 0.4 0.459"
          rgba="0.5 0.35 0.25 1"/>
    {reach_site}
    <body name="mocap" mocap="true" pos="{origin}" quat="{quat}">
      <site name="mocap" size="0.01" rgba="0 0.5 0.5 0"/>
    </body>
    {hand_xml}
    {task.worldbody}
  </worldbody>
  <contact>
    {pair_xml}
  </contact>
  <equality>
    {equality}
  </equality>
  {reach_xml}
  <actuator>
    <position name="r_close" joint="r_close" kp="400" ctrlrange="-1 1"/>
    <position name="l_close" joint="l_close" kp="400" ctrlrange="-1 1"/>
  </actuator>
</mujoco>
"""


def _hull_vertices() -> str:
  return " ".join(_vec(v) for v in GRIPPER_BASE_HULL)


def _arm_xml() -> str:
  """The original's arm (``arm.ARM_BODIES``) rooted at the world origin,
  ending in the ``hand`` body with our gripper (its pads massless, as the
  original's). The hand gets a tiny mass at ``arm.HAND_IPOS``, where MuJoCo
  computes the weld's softness."""
  children: dict[str, list] = {}
  for row in arm.ARM_BODIES:
    children.setdefault(row[1], []).append(row)

  def body(row) -> str:
    (name, _, pos, quat, mass, ipos, iquat, inertia,
     joint, jrange, damping, armature) = row
    if name == "hand":
      return (f'<body name="hand" pos="{_vec(pos)}" quat="{_vec(quat)}">'
              f'<inertial pos="{_vec(arm.HAND_IPOS)}" mass="1e-08" '
              'diaginertia="1e-08 1e-08 1e-08"/>'
              f'{_gripper_xml(pad_mass=0.0)}</body>')
    joint_xml = "" if joint is None else (
        f'<joint name="{joint}" type="hinge" axis="0 0 1" '
        f'range="{_vec(jrange)}" damping="{damping}" armature="{armature}"/>')
    inner = "\n".join(body(child) for child in children.get(name, ()))
    return (f'<body name="{name}" pos="{_vec(pos)}" quat="{_vec(quat)}">'
            f'<inertial pos="{_vec(ipos)}" quat="{_vec(iquat)}" '
            f'mass="{float(mass):.10g}" diaginertia="{_vec(inertia)}"/>'
            f'{joint_xml}\n{inner}</body>')

  return "\n".join(body(row) for row in children["base"])


def _gripper_xml(pad_mass: float = FINGER_PART_MASS) -> str:
  """The ``hand`` body's contents: gripper-base collider, sites, fingers.

  Each finger is a claw of ``FINGER_PART_MASS`` and a pad of ``pad_mass``
  (the original's pads weigh nothing).
  """
  return f"""      <geom name="{HAND_BASE_GEOM}" type="mesh" mesh="gripper_base_hull"
            friction="2 0.1 0.002" mass="0"
            rgba="0.2 0.2 0.2 1"/>
      <site name="endEffector" pos="0.04 0 0" size="0.01" rgba="1 1 1 0"/>
      <site name="hand_reach" size="0.005" rgba="1 1 1 0"/>
      <body name="rightclaw" pos="0 -0.05 0">
        <joint name="r_close" type="slide" axis="0 1 0" range="0 0.04"
               armature="100" damping="1000"/>
        <geom name="{RIGHT_CLAW_GEOM}" type="box" size="0.045 0.003 0.015"
              mass="{FINGER_PART_MASS}" rgba="1 1 1 1"/>
        <site name="rightEndEffector" pos="0.045 0 0" size="0.01"
              rgba="1 0 0 1"/>
        <body name="rightpad" pos="0 0.003 0">
          <geom name="{RIGHT_PAD_GEOM}" type="box" size="0.045 0.003 0.015"
                mass="{pad_mass}" rgba="1 1 1 0.3"/>
        </body>
      </body>
      <body name="leftclaw" pos="0 0.05 0">
        <joint name="l_close" type="slide" axis="0 1 0" range="-0.03 0"
               armature="100" damping="1000"/>
        <geom name="{LEFT_CLAW_GEOM}" type="box" size="0.045 0.003 0.015"
              mass="{FINGER_PART_MASS}" rgba="0 1 1 1"/>
        <site name="leftEndEffector" pos="0.045 0 0" size="0.01"
              rgba="1 0 0 1"/>
        <body name="leftpad" pos="0 -0.003 0">
          <geom name="{LEFT_PAD_GEOM}" type="box" size="0.045 0.003 0.015"
                mass="{pad_mass}" rgba="0 1 1 0.3"/>
        </body>
      </body>"""


def worldbody_xml(filename: str) -> str:
  """The children of ``<worldbody>`` in one of this folder's object files."""
  root = ET.parse(os.path.join(os.path.dirname(__file__), filename)).getroot()
  return "\n".join(ET.tostring(child, encoding="unicode")
                   for child in root.find("worldbody"))

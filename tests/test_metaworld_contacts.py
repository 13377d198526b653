"""Every hand collider touches every object collider it can reach.

Contacts in our Meta-world scenes exist only through explicit pairs, so a
missing pair is a hole a learned policy can go through (a hand that passes
through the top of the button box presses the button from above, which the
original's housing prevents). Native MuJoCo on the composed models; no
compile.
"""

import json
import os

import mujoco
import numpy as np
import pytest

from mrn_jax.envs.metaworld import TASKS, base, scene

HAND_BODIES = ("hand", "rightclaw", "leftclaw", "rightpad", "leftpad")
# The hand body never comes lower than this (the mocap floor is 0.05; the
# native hand sags about 4 mm below its mocap).
HAND_FLOOR = 0.045


def _model(task, hand=None):
  config = base.default_config()
  if hand is not None:
    config.hand = hand
  return TASKS[task](config).mj_model


def _free_hand_model(task):
  """The task with the hand on slides, which the tests below place by
  ``qpos[:3]``; its gripper and contact pairs are the arm scene's
  (``test_both_hands_have_the_same_gripper_and_pairs``)."""
  return _model(task, hand="free")


@pytest.mark.parametrize("task", sorted(TASKS))
def test_both_hands_have_the_same_gripper_and_pairs(task):
  arm_model, free_model = _model(task, "arm"), _free_hand_model(task)
  assert _pairs(arm_model) == _pairs(free_model)
  for name in scene.HAND_GEOMS:
    a, f = arm_model.geom(name), free_model.geom(name)
    np.testing.assert_allclose(a.size, f.size)
    np.testing.assert_allclose(a.pos, f.pos)
    np.testing.assert_allclose(a.friction, f.friction)


def _pairs(model):
  names = {(model.geom(int(model.pair_geom1[k])).name,
            model.geom(int(model.pair_geom2[k])).name)
           for k in range(model.npair)}
  return names | {(b, a) for a, b in names}


def _box_corners(model, data, g):
  signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1)
                    for sz in (-1, 1)])
  return (data.geom_xpos[g] +
          (signs * model.geom_size[g]) @ data.geom_xmat[g].reshape(3, 3).T)


def _inside(model, data, inner, outer):
  """Whether box ``inner`` lies wholly inside box ``outer`` (same body)."""
  box = mujoco.mjtGeom.mjGEOM_BOX
  if (model.geom_type[inner] != box or model.geom_type[outer] != box
      or model.geom_bodyid[inner] != model.geom_bodyid[outer]):
    return False
  local = ((_box_corners(model, data, inner) - data.geom_xpos[outer]) @
           data.geom_xmat[outer].reshape(3, 3))
  return bool(np.all(np.abs(local) <= model.geom_size[outer] + 1e-9))


def _inner_colliders(model, data):
  """Object colliders that no hand collider is paired with and that lie
  inside another collider of their body that the hand meets (the button
  housing's edges around the rod's hole, paired with the collar only): the
  hand meets the outer one first, and pairing it with both would double the
  contact."""
  pairs = _pairs(model)
  paired = {b for a, b in pairs if a in scene.HAND_GEOMS}
  return {model.geom(i).name for i in range(model.ngeom)
          if model.geom(i).name not in paired
          and any(_inside(model, data, i, model.geom(o).id) for o in paired
                  if model.geom(o).name not in scene.HAND_GEOMS)}


def _object_colliders(model, data):
  hand = {model.body(n).id for n in HAND_BODIES}
  inner = _inner_colliders(model, data)
  return [model.geom(i).name for i in range(model.ngeom)
          if model.geom_bodyid[i] not in hand
          and model.geom_group[i] != scene.DRAWN_ONLY_GROUP
          and model.geom(i).name != "table_body"
          and model.geom(i).name not in inner]


def _lowest_point_below_hand(model, data, geom):
  """How far below the hand body a hand collider reaches (world z)."""
  g = model.geom(geom).id
  half_z = np.abs(data.geom_xmat[g].reshape(3, 3)) @ model.geom_size[g]
  return data.xpos[model.body("hand").id][2] - (data.geom_xpos[g][2] - half_z[2])


def _top(model, data, geom):
  g = model.geom(geom).id
  if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE:
    return data.geom_xpos[g][2]
  half = np.abs(data.geom_xmat[g].reshape(3, 3)) @ model.geom_size[g]
  return data.geom_xpos[g][2] + half[2]


def _static(model, geom):
  """A geom of a body that no joint moves."""
  body = model.geom_bodyid[model.geom(geom).id]
  while body > 0:
    if model.body_jntnum[body] > 0:
      return False
    body = model.body_parentid[body]
  return True


@pytest.mark.parametrize("task", sorted(TASKS))
def test_every_hand_collider_meets_every_reachable_object_collider(task):
  model = _free_hand_model(task)  # the hand at HAND_ORIGIN at qpos0
  data = mujoco.MjData(model)
  mujoco.mj_forward(model, data)
  pairs = _pairs(model)
  missing = []
  for hand_geom in scene.HAND_GEOMS:
    reach = _lowest_point_below_hand(model, data, hand_geom)
    for obj in _object_colliders(model, data):
      # Static geoms wholly below where this collider can come down to are
      # out of its reach (the base and the table top).
      if _static(model, obj) and _top(model, data, obj) < HAND_FLOOR - reach:
        continue
      # A claw's bottom is flush with its pad's: the pad alone holds the
      # finger up on a static top below (scene.PAD_TABLE_PAIRS).
      pad = hand_geom.replace("claw_it", "pad_geom")
      if (hand_geom in scene.CLAW_GEOMS and _static(model, obj)
          and (pad, obj) in pairs
          and reach <= _lowest_point_below_hand(model, data, pad) + 1e-9):
        continue
      if (hand_geom, obj) not in pairs:
        missing.append((hand_geom, obj))
  assert not missing, f"{task}: unpaired hand/object colliders {missing}"


@pytest.mark.parametrize("task", sorted(TASKS))
def test_drawn_only_geoms_are_never_paired(task):
  model = _model(task)
  drawn = {model.geom(i).name for i in range(model.ngeom)
           if model.geom_group[i] == scene.DRAWN_ONLY_GROUP}
  assert not {a for a, _ in _pairs(model)} & drawn


def test_the_hand_stops_on_top_of_the_button_box():
  """Coming down onto the box's top, the fingers rest on it (the hole a
  learned policy found: it pressed the button through the housing)."""
  model = _free_hand_model("button-press")
  model.body_pos[model.body("box").id] = (0.0, 0.9, 0.115)
  data = mujoco.MjData(model)
  start = np.array([0.0, 0.9, 0.35])
  data.qpos[:3] = start - np.asarray(scene.HAND_ORIGIN)
  data.mocap_quat[0] = scene.HAND_QUAT
  data.ctrl[:] = (-1.0, 1.0)
  for i in range(200):
    data.mocap_pos[0] = (0.0, 0.9, max(start[2] - 0.01 * i, 0.05))
    mujoco.mj_step(model, data, nstep=5)
  box_top = 0.115 + 0.12
  finger_tip = data.site_xpos[model.site("rightEndEffector").id][2]
  assert finger_tip > box_top - 0.01, finger_tip
  assert data.qpos[model.jnt_qposadr[model.joint("btnbox_joint").id]] > -0.005


def _button_model():
  model = _free_hand_model("button-press")
  data = mujoco.MjData(model)
  mujoco.mj_forward(model, data)
  disc = [i for i in range(model.ngeom)
          if model.geom(i).name.startswith("btnGeom")]
  return model, data, disc


def _disc_reach(model, data, disc, direction):
  """How far the disc's colliders reach from its centre along ``direction``
  (the support function of their union)."""
  centre = data.geom_xpos[disc[0]]
  return max(
      float((data.geom_xpos[g] - centre) @ direction +
            np.abs(data.geom_xmat[g].reshape(3, 3).T @ direction)
            @ model.geom_size[g]) for g in disc)


def test_the_button_disc_stays_within_the_round_disc():
  """The original's disc is a cylinder of radius 0.043 about y. Ours is a
  regular octagon of apothem 0.0418 (corners at 0.0453): its top is flat,
  within the round disc, and no corner sticks out (two squares turned 45
  degrees made an eight-pointed star whose top point, 0.059 over the centre,
  caught a learned policy's finger tips above the round disc)."""
  model, data, disc = _button_model()
  assert _disc_reach(model, data, disc, np.array([0.0, 0.0, 1.0])) <= 0.044
  angles = np.linspace(0.0, 2 * np.pi, 361)
  reach = np.array([_disc_reach(model, data, disc,
                                np.array([np.cos(a), 0.0, np.sin(a)]))
                    for a in angles])
  assert reach.max() <= 0.0418 / np.cos(np.pi / 8) + 1e-4, reach.max()
  assert reach.min() >= 0.0418 - 1e-4, reach.min()  # no face cut in
  # The disc keeps its depth along the axis (half-length 0.011).
  assert abs(_disc_reach(model, data, disc, np.array([0.0, -1.0, 0.0]))
             - 0.011) < 1e-6


def test_a_gentle_push_stops_at_the_collar():
  """The hand at the disc's centre, its mocap moved in at 5 mm a step to
  where the button would have gone 0.08 m: the original's collar meets the
  housing around the rod's hole at 0.068 m and holds the button short of
  success (0.0735 m of travel); without it the button ran on to the disc's
  stop (0.084 m)."""
  model, _, _ = _button_model()
  joint = model.jnt_qposadr[model.joint("btnbox_joint").id]
  hand = model.body("hand").id

  def tcp(data):
    return (data.site_xpos[model.site("rightEndEffector").id] +
            data.site_xpos[model.site("leftEndEffector").id]) / 2

  data = mujoco.MjData(model)
  mujoco.mj_forward(model, data)
  disc = data.geom_xpos[model.geom("btnGeom").id].copy()
  target = disc + (0.0, -0.06, 0.0)
  mocap = target - (tcp(data) - data.xpos[hand])
  for _ in range(3):  # settle the hand (it sags under ARM_LOAD), re-aim
    data = mujoco.MjData(model)
    data.qpos[:3] = mocap - np.asarray(scene.HAND_ORIGIN)
    data.mocap_pos[0] = mocap
    data.mocap_quat[0] = scene.HAND_QUAT
    data.ctrl[:] = (-1.0, 1.0)
    data.qfrc_applied[2] = -scene.ARM_LOAD  # the arm's weight (hand_z)
    for _ in range(40):
      mujoco.mj_step(model, data, nstep=5)
    mocap = mocap + (target - tcp(data))
  travel = 0.0
  for t in range(150):
    data.mocap_pos[0] = mocap + (0.0, min(0.005 * t, 0.06 - 0.011 + 0.08), 0.0)
    mujoco.mj_step(model, data, nstep=5)
    travel = max(travel, -data.qpos[joint])
  assert 0.06 < travel < 0.0735, travel


def test_inner_colliders_are_paired_with_no_hand_collider():
  """The housing boxes around the rod's hole lie inside ``btnbox_col`` and
  meet the collar only."""
  model, data, _ = _button_model()
  inner = _inner_colliders(model, data)
  assert {"btnbox_holeTop", "btnbox_holeBottom"} <= inner
  pairs = _pairs(model)
  for name in inner:
    partners = {b for a, b in pairs if a == name}
    assert partners and not partners & set(scene.HAND_GEOMS), (name, partners)


_SOFTEN_XML = """<mujoco><option cone="pyramidal"/><worldbody>
  <geom name="floor" type="plane" size="1 1 0.1"/>
  <body><freejoint/><geom name="a" type="box" size="0.1 0.1 0.1"/></body>
  <body pos="0.5 0 0"><freejoint/><geom name="b" type="box" size="0.1 0.1 0.1"/></body>
</worldbody><contact>
  <pair geom1="a" geom2="floor" condim="4" friction="2 2 0.1 0.002 0.002" solimp="0.97 0.99 0.01"/>
  <pair geom1="b" geom2="floor" condim="3" friction="1 1 0.005 0.0001 0.0001" solimp="0.97 0.99 0.01"/>
  <pair geom1="a" geom2="b" condim="1" solimp="0.97 0.99 0.01"/>
</contact></mujoco>"""


def test_soften_as_elliptic_divides_the_impedance_ratio_by_2_mu_squared():
  model = mujoco.MjModel.from_xml_string(_SOFTEN_XML)
  scene.soften_as_elliptic(model)

  def softened(d, mu):  # (1 - d') / d' = (1 - d) / d / (2 mu^2)
    ratio = (1 - d) / d / (2 * mu * mu)
    return 1 / (1 + ratio)

  np.testing.assert_allclose(model.pair_solimp[0, :2],
                             [softened(0.97, 2), softened(0.99, 2)], rtol=1e-12)
  np.testing.assert_allclose(model.pair_solimp[0, :2], [0.996149, 0.998739],
                             atol=1e-6)
  np.testing.assert_allclose(model.pair_solimp[1, :2], [0.984772, 0.994975],
                             atol=1e-6)
  # frictionless rows are not pyramidal: unchanged; width and shape too
  np.testing.assert_allclose(model.pair_solimp[2, :2], [0.97, 0.99])
  np.testing.assert_allclose(model.pair_solimp[:, 2], 0.01)


def test_every_task_softens_its_pyramidal_contacts():
  """The envs' models carry the softened impedance (the hammer's grip and
  the sweep-into puck's carry depend on it); turned off, they do not."""
  for task in sorted(TASKS):
    soft = _model(task)
    config = base.default_config()
    config.soften_as_elliptic = False
    plain = TASKS[task](config).mj_model
    frictional = plain.pair_dim > 1
    assert frictional.any(), task
    assert np.all(soft.pair_solimp[frictional, 0]
                  > plain.pair_solimp[frictional, 0]), task


def test_the_nail_stops_where_its_head_meets_the_block():
  """Struck and pushed, the nail goes no further than its range (0.1): its
  head meets the block's face, as the original's does. With only the soft
  joint limit a 50 N push drove it 1.1 cm past (and Meta-world's expert's
  hammer 1.8 cm)."""
  model = _model("hammer")
  data = mujoco.MjData(model)
  joint = model.joint("NailSlideJoint")
  qadr, dadr = model.jnt_qposadr[joint.id], model.jnt_dofadr[joint.id]
  data.qpos[qadr], data.qvel[dadr] = 0.09, 0.8  # as struck by the expert
  for _ in range(400):
    data.qfrc_applied[dadr] = 50.0
    mujoco.mj_step(model, data)
  assert data.qpos[qadr] < 0.103, data.qpos[qadr]


def test_the_sash_stops_where_its_stile_meets_the_post():
  """Pushed hard to the right, the sash goes no further than its travel
  (0.2): its right stile meets the frame's right post at 0.201, as in the
  original (500 N: 0.2011 natively). The slide's soft limit alone gave way
  to 0.216, and under the hand's weld a learned policy's push took it to
  0.29, where the reward's success band (q >= 0.19) is 9 cm wide instead
  of 1."""
  model = _model("window-open")
  data = mujoco.MjData(model)
  joint = model.joint("window_slide")
  qadr, dadr = model.jnt_qposadr[joint.id], model.jnt_dofadr[joint.id]
  data.qpos[qadr] = 0.19
  for _ in range(400):
    data.qfrc_applied[dadr] = 500.0
    mujoco.mj_step(model, data)
  assert 0.2 < data.qpos[qadr] < 0.2025, data.qpos[qadr]


# The original's gripper and contact surfaces, recorded from native
# Meta-world by ``benchmarks/metaworld_reference/native.py gripper``.
_NATIVE = os.path.join(os.path.dirname(__file__), "data", "metaworld_native",
                       "gripper.json")


def _native():
  with open(_NATIVE, encoding="utf-8") as f:
    return json.load(f)


def _in_hand_frame(model, data, geom):
  hand = model.body("hand").id
  rot = data.xmat[hand].reshape(3, 3)
  return rot.T @ (data.geom_xpos[model.geom(geom).id] - data.xpos[hand])


def test_the_fingers_are_the_originals_colliders():
  """Each finger has the original's claw and pad boxes, each a collider:
  the claw's outer face is what meets a door handle or a window from
  outside (one box per finger spanning both, with the pad's friction, held
  a handle the original's claw lets slip)."""
  native = _native()["fingers"]
  model = _model("door-open")
  data = mujoco.MjData(model)
  mujoco.mj_forward(model, data)
  paired = {a for a, _ in _pairs(model)}
  for side in ("right", "left"):
    claw, pad = f"{side}claw_it", f"{side}pad_geom"
    assert {claw, pad} <= set(scene.FINGER_GEOMS) and {claw, pad} <= paired
    for name in (claw, pad):
      np.testing.assert_allclose(model.geom(name).size, native[name]["size"])
    # The pad's centre relative to its claw (the native fingers have slid a
    # little at the reset; ours are at qpos0), and the claw's in the hand.
    np.testing.assert_allclose(
        _in_hand_frame(model, data, pad) - _in_hand_frame(model, data, claw),
        np.subtract(native[pad]["centre"], native[claw]["centre"]), atol=1e-6)
    np.testing.assert_allclose(_in_hand_frame(model, data, claw),
                               native[claw]["centre"], atol=5e-4)


def test_the_gripper_base_is_the_originals_hull():
  """The base's collider is the hull of the original's mesh, reduced: each
  of its vertices is one of the hull's, every hull vertex within 2.5 mm of
  it, placed in the hand as the original's. A bounding box (what it was)
  has vertical sides where the hull's taper and its bottom edges are
  chamfered: pushing the window's handle with the base's side, the native
  hand rode up the slope where ours slid down past the handle."""
  from scipy.spatial import ConvexHull  # pylint: disable=import-outside-toplevel
  native = np.asarray(_native()["hand_base_hull"])
  model = _model("window-open")
  data = mujoco.MjData(model)
  mujoco.mj_forward(model, data)
  g = model.geom(scene.HAND_BASE_GEOM).id
  assert model.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH
  mesh = model.geom_dataid[g]
  start = model.mesh_vertadr[mesh]
  verts = model.mesh_vert[start:start + model.mesh_vertnum[mesh]]
  hand = model.body("hand").id
  world = verts @ data.geom_xmat[g].reshape(3, 3).T + data.geom_xpos[g]
  ours = (world - data.xpos[hand]) @ data.xmat[hand].reshape(3, 3)
  # Each of ours is a native hull vertex (to the recording's 0.1 mm).
  gaps = np.linalg.norm(ours[:, None] - native[None], axis=-1).min(1)
  assert gaps.max() < 2e-4, gaps.max()
  # No native hull vertex lies more than 2.5 mm outside ours.
  planes = ConvexHull(ours).equations
  outside = (native @ planes[:, :3].T + planes[:, 3]).max(1)
  assert outside.max() < 0.0025, outside.max()


def _mixed(a, b):
  """MuJoCo's mix of two geoms' surfaces (equal priority and solmix)."""
  slide, torsion, roll = np.maximum(a["friction"], b["friction"])
  return {"condim": max(a["condim"], b["condim"]),
          "friction": [slide, slide, torsion, roll, roll],
          "solref": np.add(a["solref"], b["solref"]) / 2,
          "solimp": np.add(a["solimp"], b["solimp"]) / 2,
          "margin": max(a["margin"], b["margin"])}


@pytest.mark.parametrize("task", sorted(TASKS))
def test_hand_pairs_mix_the_originals_surfaces(task):
  """Every pair of a hand collider with an object or the table has the
  attributes MuJoCo gives the original's two geoms (before
  ``soften_as_elliptic``), the gripper base's MuJoCo defaults included."""
  native = _native()
  surfaces = native["tasks"][task]
  objects = {json.dumps(s, sort_keys=True) for s in surfaces["objects"].values()}
  assert len(objects) == 1, objects  # one object class per task
  obj = json.loads(objects.pop())
  model = mujoco.MjModel.from_xml_string(TASKS[task](base.default_config()).xml)
  tables = {scene.TABLE_GEOM, "top_front", "top_left", "top_right", "top_back"}
  checked = 0
  for k in range(model.npair):
    names = {model.geom(int(model.pair_geom1[k])).name,
             model.geom(int(model.pair_geom2[k])).name}
    hand = names & set(scene.HAND_GEOMS)
    if not hand:
      continue
    (hand_geom,), (other,) = hand, names - hand
    other_surface = surfaces["table"] if other in tables else obj
    hand_surface = (surfaces["hand_base"] if hand_geom == scene.HAND_BASE_GEOM
                    else native["fingers"][hand_geom])
    expected = _mixed(hand_surface, other_surface)
    got = {"condim": int(model.pair_dim[k]), "friction": model.pair_friction[k],
           "solref": model.pair_solref[k], "solimp": model.pair_solimp[k][:3],
           "margin": float(model.pair_margin[k])}
    for field, value in expected.items():
      np.testing.assert_allclose(got[field], value, rtol=1e-6, atol=1e-9,
                                 err_msg=f"{task}: {sorted(names)} {field}")
    checked += 1
  assert checked >= 5 * 2, checked

"""Every hand collider touches every object collider it can reach.

Contacts in our Meta-world scenes exist only through explicit pairs, so a
missing pair is a hole a learned policy can go through (a hand that passes
through the top of the button box presses the button from above, which the
original's housing prevents). Native MuJoCo on the composed models; no
compile.
"""

import mujoco
import numpy as np
import pytest

from mrn_jax.envs.metaworld import TASKS, base, scene

HAND_BODIES = ("hand", "rightclaw", "leftclaw", "rightpad", "leftpad")
# The hand body never comes lower than this (the mocap floor is 0.05; the
# native hand sags about 4 mm below its mocap).
HAND_FLOOR = 0.045


def _model(task):
  return TASKS[task](base.default_config()).mj_model


def _pairs(model):
  names = {(model.geom(int(model.pair_geom1[k])).name,
            model.geom(int(model.pair_geom2[k])).name)
           for k in range(model.npair)}
  return names | {(b, a) for a, b in names}


def _object_colliders(model):
  hand = {model.body(n).id for n in HAND_BODIES}
  return [model.geom(i).name for i in range(model.ngeom)
          if model.geom_bodyid[i] not in hand
          and model.geom_group[i] != scene.DRAWN_ONLY_GROUP
          and model.geom(i).name != "table_body"]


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
  model = _model(task)
  data = mujoco.MjData(model)
  mujoco.mj_forward(model, data)
  pairs = _pairs(model)
  missing = []
  for hand_geom in scene.HAND_GEOMS:
    reach = _lowest_point_below_hand(model, data, hand_geom)
    for obj in _object_colliders(model):
      # Static geoms wholly below where this collider can come down to are
      # out of its reach (the base and the table top).
      if _static(model, obj) and _top(model, data, obj) < HAND_FLOOR - reach:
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
  model = _model("button-press")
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

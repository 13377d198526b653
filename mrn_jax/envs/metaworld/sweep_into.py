"""sweep-into (Meta-world ``SawyerSweepIntoGoalEnvV3``): push a puck into a hole.

Facts from Meta-world 3.1.1 (sweep-into-v3) and the original
``sawyer_xyz/sawyer_table_with_hole.xml`` / ``scene/basic_scene_b.xml``:

* the table top of ``basic_scene_b`` is four 5 cm half-thick boxes leaving a
  16 x 16 cm hole at (0, 0.84) (x in [-0.08, 0.08], y in [0.76, 0.92]), 5 cm
  deep down to the big table box whose top is at z = 0;
* the puck is a 0.02 half-size box of mass 0.01 (inertia 1e5, it does not
  tip), friction (1, 0.1, 0.002), condim 4, on a free joint; it rests on the
  top (z = 0.05), so its centre is at about 0.0699 (the XML says 0.02);
* obs[4:7] = puck body position, obs[7:11] = scipy (x, y, z, w) quaternion of
  ``objGeom``; target = (0, 0.84, 0.02) fixed; puck xy ~ U((-.1, .6), (.1, .7))
  redrawn while within 0.15 of the hole;
* reward and success as :func:`sweep_into_reward`.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from mrn_jax.envs.metaworld import base, rewards, scene

HAND_INIT_POS = (0.0, 0.6, 0.2)
OBJ_LOW = (-0.1, 0.6, 0.02)
OBJ_HIGH = (0.1, 0.7, 0.02)
GOAL_LOW = (-0.001, 0.8399, 0.0199)
GOAL_HIGH = (0.001, 0.8401, 0.0201)
TARGET_POS = (0.0, 0.84, 0.02)
OBJ_RADIUS = 0.02
TARGET_RADIUS = 0.05
MIN_START_DIST = 0.15


def _caging_reward(obj, tcp, left_pad_y, right_pad_y, obj_init_pos, init_tcp,
                   pad_ref_left_y, pad_ref_right_y):
  """sweep-into's own ``_gripper_caging_reward`` (obj_radius 0.02).

  ``pad_ref_*_y`` are the y of ``init_left_pad`` / ``init_right_pad``. In the
  real package those attributes are live views of ``data.xpos`` (they are
  taken with ``get_body_com`` without a copy), so they equal the *current* pad
  positions at every step; the env passes the current pad y here (see
  :class:`SweepInto`). The action is not used.
  """
  pad_margin = 0.05
  grip_margin = OBJ_RADIUS + 0.005
  xz_margin = 0.01
  d_left = left_pad_y - obj[1]
  d_right = obj[1] - right_pad_y
  right_caging_margin = jnp.abs(jnp.abs(obj[1] - pad_ref_right_y) - pad_margin)
  left_caging_margin = jnp.abs(jnp.abs(obj[1] - pad_ref_left_y) - pad_margin)
  right_caging = rewards.tolerance(d_right, bounds=(OBJ_RADIUS, pad_margin),
                                   margin=right_caging_margin)
  left_caging = rewards.tolerance(d_left, bounds=(OBJ_RADIUS, pad_margin),
                                  margin=left_caging_margin)
  right_gripping = rewards.tolerance(d_right, bounds=(OBJ_RADIUS, grip_margin),
                                     margin=right_caging_margin)
  left_gripping = rewards.tolerance(d_left, bounds=(OBJ_RADIUS, grip_margin),
                                    margin=left_caging_margin)
  y_caging = rewards.hamacher_product(right_caging, left_caging)
  y_gripping = rewards.hamacher_product(right_gripping, left_gripping)
  xz = jnp.array([0, 2])
  xz_dist = jnp.linalg.norm(tcp[xz] - obj[xz])
  xz_caging_margin = jnp.linalg.norm(obj_init_pos[xz] - init_tcp[xz]) - xz_margin
  x_z_caging = rewards.tolerance(xz_dist, bounds=(0.0, xz_margin),
                                 margin=xz_caging_margin)
  caging = rewards.hamacher_product(y_caging, x_z_caging)
  gripping = jnp.where(caging > 0.95, y_gripping, 0.0)
  return (caging + gripping) / 2.0


def sweep_into_reward(obs, action, tcp, left_pad_y, right_pad_y, obj_init_pos,
                      init_tcp, target_pos=TARGET_POS, pad_ref_left_y=None,
                      pad_ref_right_y=None):
  """The v2 sweep-into reward (``SawyerSweepIntoGoalEnvV3.compute_reward``).

  Args:
    obs: the clipped 39-d observation of this step (puck at obs[4:7]).
    action: the 4-d action (unused by this reward, kept for the signature).
    tcp: (3,) mean of the two end-effector sites.
    left_pad_y, right_pad_y: y of the ``leftpad`` / ``rightpad`` bodies.
    obj_init_pos: (3,) puck position at reset.
    init_tcp: (3,) tcp at reset.
    target_pos: (3,) the hole, (0, 0.84, 0.02).
    pad_ref_left_y, pad_ref_right_y: y of ``init_left_pad``/``init_right_pad``;
      default: the current pads, as in the real package (see
      :func:`_caging_reward`).

  Returns:
    (reward, success, terms): reward = 2 grasped + 6 hamacher(grasped,
    in_place), 10 when the puck is within 0.05 of the hole (xy);
    success = obj_to_target <= 0.05.
  """
  del action
  if pad_ref_left_y is None:
    pad_ref_left_y = left_pad_y
  if pad_ref_right_y is None:
    pad_ref_right_y = right_pad_y
  target_pos = jnp.asarray(target_pos)
  obj = obs[4:7]
  target = jnp.array([target_pos[0], target_pos[1], obj[2]])
  obj_to_target = jnp.linalg.norm(obj - target)
  in_place_margin = jnp.linalg.norm(obj_init_pos - target)
  in_place = rewards.tolerance(obj_to_target, bounds=(0.0, TARGET_RADIUS),
                               margin=in_place_margin)
  grasped = _caging_reward(obj, tcp, left_pad_y, right_pad_y, obj_init_pos,
                           init_tcp, pad_ref_left_y, pad_ref_right_y)
  reward = 2.0 * grasped + 6.0 * rewards.hamacher_product(grasped, in_place)
  reward = jnp.where(obj_to_target < TARGET_RADIUS, 10.0, reward)
  success = (obj_to_target <= TARGET_RADIUS).astype(jnp.float32)
  return reward, success, {"grasp_reward": grasped, "in_place_reward": in_place,
                           "obj_to_target": obj_to_target}


_TABLE_TOP = ("top_front", "top_left", "top_right", "top_back")
# The puck's collider (class objGeom_col); each pair's attributes are
# MuJoCo's mix of its two colliders'.
_PUCK = scene.Surface(condim=4, friction=(1.0, 0.1, 0.002), solref=(0.01, 1.0),
                      solimp=(0.99, 0.99, 0.01))
_PUCK_TABLE = scene.contact(_PUCK, scene.MUJOCO_DEFAULT)
_PAIRS = (
    tuple(("objGeom", top, _PUCK_TABLE)
          for top in _TABLE_TOP + (scene.TABLE_GEOM,)) +
    scene.hand_pairs("objGeom", _PUCK) +
    tuple((pad, top, scene.PAD_TABLE_CONTACT)
          for pad in scene.PAD_GEOMS for top in _TABLE_TOP + (scene.TABLE_GEOM,)))


class SweepInto(base.SawyerEnv):
  """Sweep the puck into the hole at (0, 0.84) in the table top."""

  HAND_INIT_POS = HAND_INIT_POS
  TASK_LOW = OBJ_LOW + GOAL_LOW
  TASK_HIGH = OBJ_HIGH + GOAL_HIGH
  GOAL_LOW = GOAL_LOW
  GOAL_HIGH = GOAL_HIGH

  @classmethod
  def task_model(cls):
    return scene.TaskModel(worldbody=scene.worldbody_xml("sweep_into.xml"),
                           contact_pairs=_PAIRS)

  def sample_task_vector(self, rng):
    """``rand_vec``, redrawn while the puck is within 0.15 of the hole."""
    low, high = jnp.asarray(self.TASK_LOW), jnp.asarray(self.TASK_HIGH)
    hole = jnp.asarray(TARGET_POS[:2])

    def draw(key):
      return jax.random.uniform(key, low.shape, minval=low, maxval=high)

    def too_close(carry):
      return jnp.linalg.norm(carry[1][:2] - hole) < MIN_START_DIST

    def redraw(carry):
      key, _ = carry
      key, sub = jax.random.split(key)
      return key, draw(sub)

    key, sub = jax.random.split(rng)
    return jax.lax.while_loop(too_close, redraw, (key, draw(sub)))[1]

  def __init__(self, config, config_overrides=None):
    super().__init__(config, config_overrides)
    # Meta-world reads the puck's height after the hand reset, during which
    # the puck (placed at the XML's z = 0.02, inside the table top) settles
    # on the top: z ~ 0.0699. Settled once here the same way.
    n_steps = max(int(self._config.hand_reset_iterations) * self.n_substeps, 1)
    qpos = base.settle_objects_natively(self, n_steps)
    self._puck_rest_z = float(qpos[self.qpos_adr("objjoint") + 2])

  def _puck_init_pos(self, task_vector):
    return jnp.concatenate([task_vector[:2], jnp.array([self._puck_rest_z])])

  def _reset_objects(self, data, task_vector):
    """``_set_obj_xyz``: puck at (rand_vec xy, settled height), at rest."""
    data = super()._reset_objects(data, task_vector)
    adr = self.qpos_adr("objjoint")
    return data.replace(qpos=data.qpos.at[adr:adr + 3].set(
        self._puck_init_pos(task_vector)))

  def _task_info(self, data, task_vector):
    del data
    return {"target_pos": jnp.asarray(TARGET_POS),
            "obj_init_pos": self._puck_init_pos(task_vector)}

  def _object_obs(self, data):
    quat = base.mat_to_quat_xyzw(self.geom_xmat(data, "objGeom"))
    return jnp.concatenate([self.body_pos(data, "obj"), quat, jnp.zeros(7)])

  def _reward(self, obs, data, info, action):
    return sweep_into_reward(
        obs, action, self.tcp_center(data), self.body_pos(data, "leftpad")[1],
        self.body_pos(data, "rightpad")[1], info["obj_init_pos"],
        info["init_tcp"], info["target_pos"])

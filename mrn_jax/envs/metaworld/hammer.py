"""hammer (Meta-world ``SawyerHammerEnvV3``): pick up a hammer, drive a nail.

Facts from Meta-world 3.1.1 (hammer-v3) and the original
``sawyer_xyz/sawyer_hammer.xml``, ``objects/assets/hammer.xml`` and
``hammerblock.xml``:

* hammer: free body; handle capsule r 0.02, half-length 0.14 along x (mass
  0.1); head at x = 0.16: a bar r 0.026 along x (0.2) and four discs along y,
  r 0.02 at y = +-0.026 (0.1 each) and r 0.038 at y = +-0.056 (0.3 each);
  total 1.1 kg; collision solref 0.01, solimp 0.99 0.99 0.01;
* block body ``box`` at (0.24, 0.85, 0) (fixed); nail ``nail_link`` at
  box + (0, -0.21, 0.11) on ``NailSlideJoint`` (slide along +y, range
  [0, 0.1], damping 2, armature 0.001); nail head disc r 0.03 half 0.009;
* hammer qpos[9:12] = rand_vec ~ U((-.1, .4, 0), (.1, .5, 0));
  target = box + (0, -0.11, 0.11) = (0.24, 0.74, 0.11);
* obs[4:7] = ``hammer`` body position, [7:11] its xquat (w, x, y, z),
  [11:14] = ``nail_link`` position, [14:18] its xquat;
* reward and success as :func:`hammer_reward`.
"""

from __future__ import annotations

import jax.numpy as jnp

from mrn_jax.envs.metaworld import base, rewards, scene

HAND_INIT_POS = (0.0, 0.4, 0.2)
OBJ_LOW = (-0.1, 0.4, 0.0)
OBJ_HIGH = (0.1, 0.5, 0.0)
GOAL_LOW = (0.2399, 0.7399, 0.109)
GOAL_HIGH = (0.2401, 0.7401, 0.111)
BOX_POS = (0.24, 0.85, 0.0)
TARGET_POS = (0.24, 0.74, 0.11)
HAMMER_HANDLE_LENGTH = 0.14
NAIL_SUCCESS_QPOS = 0.09


def gripper_caging_reward(action, obj_pos, tcp, left_pad_y, right_pad_y,
                          obj_init_pos, init_tcp, obj_radius,
                          pad_success_thresh, xz_thresh,
                          desired_gripper_effort=1.0, high_density=False):
  """The base ``SawyerXYZEnv._gripper_caging_reward`` (Meta-world 3.1.1, hammer).

  ``medium_density`` and ``object_reach_radius`` are not used by hammer's call
  and are left out.
  """
  pad_y = jnp.stack([left_pad_y, right_pad_y])
  pad_to_obj = jnp.abs(pad_y - obj_pos[1])
  pad_to_obj_init = jnp.abs(pad_y - obj_init_pos[1])
  caging_lr_margin = jnp.abs(pad_to_obj_init - pad_success_thresh)
  caging_l = rewards.tolerance(pad_to_obj[0],
                               bounds=(obj_radius, pad_success_thresh),
                               margin=caging_lr_margin[0])
  caging_r = rewards.tolerance(pad_to_obj[1],
                               bounds=(obj_radius, pad_success_thresh),
                               margin=caging_lr_margin[1])
  caging_y = rewards.hamacher_product(caging_l, caging_r)
  xz = jnp.array([0, 2])
  caging_xz_margin = (jnp.linalg.norm(obj_init_pos[xz] - init_tcp[xz])
                      - xz_thresh)
  caging_xz = rewards.tolerance(jnp.linalg.norm(tcp[xz] - obj_pos[xz]),
                                bounds=(0.0, xz_thresh),
                                margin=caging_xz_margin)
  closed = (jnp.minimum(jnp.maximum(0.0, action[-1]), desired_gripper_effort)
            / desired_gripper_effort)
  caging = rewards.hamacher_product(caging_y, caging_xz)
  gripping = jnp.where(caging > 0.97, closed, 0.0)
  caging_and_gripping = rewards.hamacher_product(caging, gripping)
  if high_density:
    caging_and_gripping = (caging_and_gripping + caging) / 2.0
  return caging_and_gripping


def hammer_success(nail_qpos):
  """1.0 when ``NailSlideJoint`` qpos > 0.09 (independent of the reward)."""
  return (jnp.asarray(nail_qpos) > NAIL_SUCCESS_QPOS).astype(jnp.float32)


def hammer_reward(obs, action, tcp, left_pad_y, right_pad_y, obj_init_pos,
                  init_tcp, nail_qpos, target_pos=TARGET_POS):
  """The v2 hammer reward (``SawyerHammerEnvV3.compute_reward``).

  Args:
    obs: the clipped 39-d observation (hammer at obs[4:7], quat obs[7:11]).
    action: the 4-d action (a[3] enters the gripping term).
    tcp: (3,) mean of the two end-effector sites.
    left_pad_y, right_pad_y: y of the ``leftpad`` / ``rightpad`` bodies.
    obj_init_pos: (3,) hammer position drawn at reset (z = 0).
    init_tcp: (3,) tcp at reset.
    nail_qpos: ``NailSlideJoint`` position.
    target_pos: (3,) (0.24, 0.74, 0.11).

  Returns:
    (reward, success, terms): reward = (2 grab + 6 in_place) quat_r, set to
    10 when the nail is in (qpos > 0.09) and the reward exceeds 5.
  """
  target_pos = jnp.asarray(target_pos)
  hand = obs[0:3]
  hammer = obs[4:7]
  head = hammer + jnp.array([0.16, 0.06, 0.0])
  threshed_x = jnp.where(jnp.abs(hammer[0] - hand[0])
                         < HAMMER_HANDLE_LENGTH / 2.0, hand[0], hammer[0])
  hammer_threshed = hammer.at[0].set(threshed_x)
  quat_error = jnp.linalg.norm(obs[7:11] - jnp.array([1.0, 0.0, 0.0, 0.0]))
  reward_quat = jnp.maximum(1.0 - quat_error / 0.4, 0.0)
  grab = gripper_caging_reward(
      action, hammer_threshed, tcp, left_pad_y, right_pad_y, obj_init_pos,
      init_tcp, obj_radius=0.015, pad_success_thresh=0.02, xz_thresh=0.01,
      high_density=True)
  lifted = (head[2] > 0.02).astype(jnp.float32)
  in_place = 0.1 * lifted + 0.9 * rewards.tolerance(
      jnp.linalg.norm(target_pos - head), bounds=(0.0, 0.02), margin=0.2)
  reward = (2.0 * grab + 6.0 * in_place) * reward_quat
  success = hammer_success(nail_qpos)
  reward = jnp.where((success > 0) & (reward > 5.0), 10.0, reward)
  return reward, success, {"grasp_reward": grab, "in_place_reward": in_place,
                           "quat_reward": reward_quat}


# Hammer, nail and block are Meta-world object colliders (class hmr_col);
# each pair's attributes are MuJoCo's mix of its two colliders'.
_HAMMER_TABLE = scene.contact(scene.OBJECT, scene.MUJOCO_DEFAULT)
# Every hand collider meets every hammer part, the nail and the block, from
# every side; the hammer's handle and both head discs meet the block, and
# both discs the nail head. The nail head meets the block's face, which
# stops the nail at the end of its range (the original's nail-head cylinder
# collides with the block; its shaft runs in the block's slot, which the
# one-box block here leaves out, so the shaft meets nothing but the hand).
_HAMMER_PARTS = ("HammerHandle", "HammerHead", "HammerHeadBack",
                 "HammerHeadRound")
_PAIRS = (
    scene.all_hand_pairs(_HAMMER_PARTS + ("block", "nail_head", "nail_shaft")) +
    tuple((part, scene.TABLE_GEOM, _HAMMER_TABLE)
          for part in ("HammerHandle", "HammerHeadRound")) +
    tuple((part, target, scene.OBJECT_CONTACT)
          for part in ("HammerHead", "HammerHeadBack")
          for target in ("nail_head", "block")) +
    (("HammerHandle", "block", scene.OBJECT_CONTACT),
     ("nail_head", "block", scene.OBJECT_CONTACT)) +
    scene.PAD_TABLE_PAIRS)


class Hammer(base.SawyerEnv):
  """Pick up the hammer and drive the nail 0.09 m in."""

  HAND_INIT_POS = HAND_INIT_POS
  TASK_LOW = OBJ_LOW
  TASK_HIGH = OBJ_HIGH
  GOAL_LOW = GOAL_LOW
  GOAL_HIGH = GOAL_HIGH
  # At 4 the handle slipped out of the pads as the lift began at some
  # resets (Meta-world's expert: success 0.94 over 50 resets, native 1.00);
  # 8 holds it as natively (1.00).
  SOLVER_ITERATIONS = 8

  @classmethod
  def task_model(cls):
    return scene.TaskModel(worldbody=scene.worldbody_xml("hammer.xml"),
                           contact_pairs=_PAIRS)

  def __init__(self, config, config_overrides=None):
    super().__init__(config, config_overrides)
    # Meta-world's _set_hammer_xyz keeps the orientation the hammer settled
    # to on the table during the hand reset (tipped ~3 degrees onto its head).
    n_steps = max(int(self._config.hand_reset_iterations) * self.n_substeps, 1)
    qpos = base.settle_objects_natively(self, n_steps)
    adr = self.qpos_adr("hammer_joint")
    self._hammer_rest_quat = jnp.asarray(qpos[adr + 3:adr + 7], jnp.float32)

  def _reset_objects(self, data, task_vector):
    """``_set_hammer_xyz(rand_vec)``: at the task vector (z = 0), at rest.

    As in the original the hammer starts half sunk into the table (z = 0);
    the contact lifts it in the first steps.
    """
    data = super()._reset_objects(data, task_vector)
    adr = self.qpos_adr("hammer_joint")
    qpos = data.qpos.at[adr:adr + 3].set(task_vector[:3])
    qpos = qpos.at[adr + 3:adr + 7].set(self._hammer_rest_quat)
    return data.replace(qpos=qpos)

  def _task_info(self, data, task_vector):
    return {"target_pos": self.site_pos(data, "goal"),
            "obj_init_pos": task_vector[:3]}

  def _object_obs(self, data):
    return jnp.concatenate([
        self.body_pos(data, "hammer"), self.body_quat(data, "hammer"),
        self.body_pos(data, "nail_link"), self.body_quat(data, "nail_link")])

  def _reward(self, obs, data, info, action):
    return hammer_reward(
        obs, action, self.tcp_center(data), self.body_pos(data, "leftpad")[1],
        self.body_pos(data, "rightpad")[1], info["obj_init_pos"],
        info["init_tcp"], data.qpos[self.qpos_adr("NailSlideJoint")],
        info["target_pos"])

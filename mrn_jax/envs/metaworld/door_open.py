"""door-open (Meta-world ``SawyerDoorEnvV3``): pull a hinged safe door open.

Facts from Meta-world 3.1.1 (door-open-v3) and the original
``sawyer_xyz/sawyer_door_pull.xml`` + ``objects/assets/doorlockB.xml``:

* the door body sits at ``rand_vec ~ U((0, .85, .15), (.1, .95, .15))``;
  target = door + (-0.3, -0.45, 0); ``doorjoint`` (hinge about z, range
  [-2, 0], damping 2, armature 0.001) starts at 0;
* obs[4:7] = position of the ``handle`` geom; obs[7:11] its orientation as
  scipy ``Rotation.as_quat()`` (x, y, z, w), see ``base.mat_to_quat_xyzw``.
  The original handle is a mesh, so MuJoCo moved its frame to the mesh's
  inertial frame: (0.3757, -0.1071, 0) with quat (0.1512, 0.6908, -0.1506,
  0.6909) in ``door_link`` (read from the compiled original model); our
  ``handle`` site carries that frame;
* reward (v2 family) and success as :func:`door_open_reward`.
"""

from __future__ import annotations


import jax.numpy as jnp

from mrn_jax.envs.metaworld import base, rewards, scene

HAND_INIT_POS = (0.0, 0.6, 0.2)
OBJ_LOW = (0.0, 0.85, 0.15)
OBJ_HIGH = (0.1, 0.95, 0.15)
GOAL_LOW = (-0.3, 0.4, 0.1499)
GOAL_HIGH = (-0.2, 0.5, 0.1501)
TARGET_OFFSET = (-0.3, -0.45, 0.0)
SUCCESS_X_DIST = 0.08


def door_open_success(obs: jnp.ndarray, target_pos: jnp.ndarray) -> jnp.ndarray:
  """1.0 when |handle_x - target_x| <= 0.08 (instantaneous, as in Meta-world)."""
  return (jnp.abs(obs[4] - target_pos[0]) <= SUCCESS_X_DIST).astype(jnp.float32)


def door_open_reward(obs: jnp.ndarray, action: jnp.ndarray,
                     target_pos: jnp.ndarray,
                     door_qpos: jnp.ndarray) -> tuple[jnp.ndarray, dict]:
  """The v2 door-open reward (``SawyerDoorEnvV3.compute_reward``).

  Args:
    obs: the clipped 39-d observation of this step.
    action: the 4-d action (only a[3], clipped to [-1, 1], is used).
    target_pos: (3,) task target, door + (-0.3, -0.45, 0).
    door_qpos: theta, the ``doorjoint`` angle (<= 0 when opening).

  Returns:
    (reward, terms) where reward = 2 hamacher(ready, grab) + 8 opened,
    overridden to 10 when the success condition holds.
  """
  grab = (jnp.clip(action[3], -1.0, 1.0) + 1.0) / 2.0
  hand = obs[0:3]
  door = obs[4:7] + jnp.array([-0.05, 0.0, 0.0])
  threshold = 0.12
  radius = jnp.linalg.norm(hand[:2] - door[:2])
  # Funnel floor: 0 inside the radius, 0.04 ln(r - 0.12) + 0.4 outside.
  floor = jnp.where(
      radius <= threshold, 0.0,
      0.04 * jnp.log(jnp.maximum(radius - threshold, 1e-12)) + 0.4)
  above_floor = jnp.where(
      hand[2] >= floor, 1.0,
      rewards.tolerance(floor - hand[2], bounds=(0.0, 0.01),
                        margin=floor / 2.0))
  in_place = rewards.tolerance(
      jnp.linalg.norm(hand - door - jnp.array([0.05, 0.03, -0.01])),
      bounds=(0.0, threshold / 2.0), margin=0.5)
  ready = rewards.hamacher_product(above_floor, in_place)
  door_qpos = jnp.asarray(door_qpos)
  door_angle = -door_qpos
  opened = (0.2 * (door_qpos < -jnp.pi / 90.0).astype(jnp.float32)
            + 0.8 * rewards.tolerance(jnp.pi / 2.0 + jnp.pi / 6 - door_angle,
                                      bounds=(0.0, 0.5), margin=jnp.pi / 3.0))
  reward = 2.0 * rewards.hamacher_product(ready, grab) + 8.0 * opened
  success = door_open_success(obs, target_pos)
  reward = jnp.where(success > 0, 10.0, reward)
  return reward, {"grasp_reward": grab, "near_object": ready,
                  "in_place_reward": opened}


# Every hand collider meets the door (plate, handle stem and grip) and the
# safe's five walls, from every side.
_DOOR_COLLIDERS = ("handle_grip", "handle_stem", "door_plate", "safe_left",
                   "safe_right", "safe_top", "safe_bottom", "safe_back")
_PAIRS = scene.all_hand_pairs(_DOOR_COLLIDERS) + scene.PAD_TABLE_PAIRS


class DoorOpen(base.SawyerEnv):
  """Pull the door open until the handle is within 0.08 (x) of the target."""

  HAND_INIT_POS = HAND_INIT_POS
  TASK_LOW = OBJ_LOW
  TASK_HIGH = OBJ_HIGH
  GOAL_LOW = GOAL_LOW
  GOAL_HIGH = GOAL_HIGH
  MOVABLE_BODY = "door"

  @classmethod
  def task_model(cls):
    return scene.TaskModel(worldbody=scene.worldbody_xml("door_open.xml"),
                           contact_pairs=_PAIRS)

  # _reset_objects: the base's default (doorjoint at qpos0 = 0, at rest); the
  # door body itself is MOVABLE_BODY, placed at the task vector.

  def _task_info(self, data, task_vector):
    del data
    return {"target_pos": task_vector[:3] + jnp.asarray(TARGET_OFFSET)}

  def _object_obs(self, data):
    site = self._mj_model.site("handle").id
    quat = base.mat_to_quat_xyzw(data.site_xmat[site])
    return jnp.concatenate([data.site_xpos[site], quat, jnp.zeros(7)])

  def _reward(self, obs, data, info, action):
    theta = data.qpos[self.qpos_adr("doorjoint")]
    reward, terms = door_open_reward(obs, action, info["target_pos"], theta)
    return reward, door_open_success(obs, info["target_pos"]), terms

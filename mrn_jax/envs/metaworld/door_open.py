"""door-open (Meta-world ``SawyerDoorEnvV3``): pull a hinged safe door open.

Facts from METAWORLD.md (door-open-v3) and the original
``sawyer_xyz/sawyer_door_pull.xml`` + ``objects/assets/doorlockB.xml``:

* the door body sits at ``rand_vec ~ U((0, .85, .15), (.1, .95, .15))``;
  target = door + (-0.3, -0.45, 0); ``doorjoint`` (hinge about z, range
  [-2, 0], damping 2, armature 0.001) starts at 0;
* obs[4:7] = position of the ``handle`` geom; obs[7:11] its orientation as
  scipy ``Rotation.as_quat()`` (x, y, z, w). The original handle is a mesh,
  so MuJoCo moved its frame to the mesh's inertial frame: (0.3757, -0.1071, 0)
  with quat (0.1512, 0.6908, -0.1506, 0.6909) in ``door_link`` (read from the
  compiled original model); our ``handle`` site carries that frame;
* reward (v2 family) and success as :func:`door_open_reward`.
"""

from __future__ import annotations

import jax.numpy as jnp

from mrn_jax.envs.metaworld import rewards

HAND_INIT_POS = (0.0, 0.6, 0.2)
OBJ_LOW = (0.0, 0.85, 0.15)
OBJ_HIGH = (0.1, 0.95, 0.15)
GOAL_LOW = (-0.3, 0.4, 0.1499)
GOAL_HIGH = (-0.2, 0.5, 0.1501)
TARGET_OFFSET = (-0.3, -0.45, 0.0)
SUCCESS_X_DIST = 0.08


def scipy_quat_from_matrix(mat: jnp.ndarray) -> jnp.ndarray:
  """Rotation matrix -> quaternion (x, y, z, w), exactly as scipy does it.

  scipy's ``Rotation.from_matrix(m).as_quat()`` (Shepperd's method) picks the
  largest of (m00, m11, m22, trace) and makes that component positive; the
  sign convention matters because door-open and sweep-into put this
  quaternion in the observation (METAWORLD.md, "Quaternion order differs").

  Args:
    mat: (..., 3, 3) rotation matrices.

  Returns:
    (..., 4) unit quaternions in scipy's (x, y, z, w) order.
  """
  m = mat
  trace = m[..., 0, 0] + m[..., 1, 1] + m[..., 2, 2]
  decision = jnp.stack([m[..., 0, 0], m[..., 1, 1], m[..., 2, 2], trace], -1)
  choice = jnp.argmax(decision, axis=-1)[..., None]
  q0 = jnp.stack([1 - trace + 2 * m[..., 0, 0], m[..., 1, 0] + m[..., 0, 1],
                  m[..., 2, 0] + m[..., 0, 2], m[..., 2, 1] - m[..., 1, 2]], -1)
  q1 = jnp.stack([m[..., 1, 0] + m[..., 0, 1], 1 - trace + 2 * m[..., 1, 1],
                  m[..., 2, 1] + m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0]], -1)
  q2 = jnp.stack([m[..., 2, 0] + m[..., 0, 2], m[..., 2, 1] + m[..., 1, 2],
                  1 - trace + 2 * m[..., 2, 2], m[..., 1, 0] - m[..., 0, 1]], -1)
  q3 = jnp.stack([m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0],
                  m[..., 1, 0] - m[..., 0, 1], 1 + trace], -1)
  quat = jnp.where(choice == 0, q0,
                   jnp.where(choice == 1, q1, jnp.where(choice == 2, q2, q3)))
  return quat / jnp.linalg.norm(quat, axis=-1, keepdims=True)


def door_open_success(obs: jnp.ndarray, target_pos: jnp.ndarray) -> jnp.ndarray:
  """1.0 when |handle_x - target_x| <= 0.08 (instantaneous, METAWORLD.md)."""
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

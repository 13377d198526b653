"""door-open, sweep-into and hammer on MJX: rollouts, rewards, contacts.

Each task compiles one program (tests/metaworld_rollouts.py, shared with the
native replay check of tests/test_metaworld_fidelity.py): the scripted,
random and probe rollouts are modes of it.
"""

import math

import jax.numpy as jnp
import numpy as np
import pytest

import mrn_jax.envs as envs
from mrn_jax.envs import registry
from mrn_jax.envs.metaworld import door_open, hammer, policies, sweep_into

import metaworld_rollouts

# Module-scoped fixtures: keep this file on one xdist worker.
pytestmark = pytest.mark.xdist_group(metaworld_rollouts.XDIST_GROUP)

NUM_ENVS, NUM_STEPS = metaworld_rollouts.NUM_ENVS, metaworld_rollouts.NUM_STEPS
SCRIPTED, RANDOM, PROBE = (metaworld_rollouts.SCRIPTED,
                           metaworld_rollouts.RANDOM, metaworld_rollouts.PROBE)
LIFT_START = metaworld_rollouts.LIFT_START
_shared = metaworld_rollouts.shared


@pytest.fixture(scope="module", params=["door-open", "sweep-into", "hammer"])
def rollouts(request):
  return _shared(request.param)


# ----- registration ---------------------------------------------------------
@pytest.mark.parametrize("name", ["door-open", "sweep-into", "hammer"])
def test_registered_with_aliases(name):
  assert name in envs.list_tasks()
  for alias in (f"{name}-v2", f"{name}-v3"):
    assert registry.resolve_name(alias) == name
  assert registry.get_spec(name).family == "metaworld"


# ----- rollouts ---------------------------------------------------------------
def test_reset_and_steps_are_finite(rollouts):
  out = rollouts(RANDOM)
  assert out["obs0"].shape == (NUM_ENVS, 39)
  assert np.isfinite(out["obs0"]).all()
  assert np.isfinite(out["obs"]).all()
  assert np.isfinite(out["reward"]).all()
  assert (out["reward"] >= 0).all() and (out["reward"] <= 10).all()
  # The previous-frame half of the first obs equals the current frame.
  np.testing.assert_allclose(out["obs0"][:, 18:36], out["obs0"][:, :18])
  # Goal hidden in the paper's setting.
  assert (out["obs"][..., 36:] == 0).all()


# Meta-world's v3 expert's success on the original, 50 matched resets
# (``benchmarks/metaworld_reference/compare.py experts``): where it is below
# 1, ours is held to it, less 0.1 for the sampling noise of 12 resets.
NATIVE_EXPERT_SUCCESS = {"door-open": 0.98, "sweep-into": 0.88, "hammer": 1.0}


def test_scripted_policy_solves_task(rollouts):
  out = rollouts(SCRIPTED)
  success_rate = out["success"].max(axis=0).mean()
  floor = min(0.9, NATIVE_EXPERT_SUCCESS[rollouts.name] - 0.1)
  assert success_rate >= floor, (rollouts.name, success_rate)


def test_random_policy_does_not(rollouts):
  out = rollouts(RANDOM)
  assert out["success"].max(axis=0).mean() <= 0.1


def test_task_vectors_follow_the_original_ranges(rollouts):
  vectors = rollouts(RANDOM)["task_vectors"]
  env = rollouts.env
  assert (vectors >= np.asarray(env.TASK_LOW) - 1e-6).all()
  assert (vectors <= np.asarray(env.TASK_HIGH) + 1e-6).all()
  if rollouts.name == "sweep-into":
    dist = np.linalg.norm(vectors[:, :2] - np.array([0.0, 0.84]), axis=1)
    assert (dist >= sweep_into.MIN_START_DIST).all()


def test_object_observation_at_reset(rollouts):
  out = rollouts(RANDOM)
  obs0, vectors = out["obs0"], out["task_vectors"]
  if rollouts.name == "door-open":
    # handle = door + (-0.185, -0.1, 0) + handle frame (0.3757, -0.1071, 0).
    np.testing.assert_allclose(obs0[:, 4:7], vectors + [0.1907, -0.2071, 0.0],
                               atol=2e-3)
    # scipy (x, y, z, w) quaternion of the closed door's handle.
    np.testing.assert_allclose(obs0[:, 7:11],
                               np.tile([0.6908, -0.1506, 0.6909, 0.1512],
                                       (NUM_ENVS, 1)), atol=2e-3)
  elif rollouts.name == "sweep-into":
    np.testing.assert_allclose(obs0[:, 4:6], vectors[:, :2], atol=1e-5)
    # resting on the table top (z = 0.05), not at the XML's 0.02.
    np.testing.assert_allclose(obs0[:, 6], 0.07, atol=2e-3)
    np.testing.assert_allclose(obs0[:, 7:11],
                               np.tile([0, 0, 0, 1.0], (NUM_ENVS, 1)),
                               atol=1e-3)
  else:
    np.testing.assert_allclose(obs0[:, 4:7], vectors, atol=1e-5)
    np.testing.assert_allclose(obs0[:, 11:14],
                               np.tile([0.24, 0.64, 0.11], (NUM_ENVS, 1)),
                               atol=1e-5)
    # the hammer settles on its head: w, x, y, z quaternion near identity.
    assert (obs0[:, 7] > 0.99).all()


def _handle_x_axis(quat):
  """First column of the rotation matrix of (w, x, y, z) quaternions."""
  w, x, y, z = np.moveaxis(quat, -1, 0)
  return np.stack([1 - 2 * (y * y + z * z), 2 * (x * y + w * z),
                   2 * (x * z - w * y)], axis=-1)


def test_hammer_grasp_holds_while_lifting():
  rollouts = _shared("hammer")
  obs = rollouts(PROBE)["obs"]
  hand, hammer_pos, quat = obs[..., 0:3], obs[..., 4:7], obs[..., 7:11]
  # The policy grips the handle 0.04 behind the hammer origin.
  grip = hammer_pos - 0.04 * _handle_x_axis(quat)
  offset = hand - grip
  start, end = LIFT_START, NUM_STEPS - 1
  assert end - start >= 99
  # Held: the gripped point of the handle stays within 1 cm of where it
  # was in the hand for the whole lift ...
  drift = np.linalg.norm(offset[start:end + 1] - offset[start], axis=-1)
  assert (drift.max(axis=0) < 0.01).all(), drift.max(axis=0)
  # ... while the hammer goes up with the hand (0.3 m and more).
  assert (hammer_pos[end, :, 2] - hammer_pos[start, :, 2] > 0.3).all()
  # The head may droop a little about the grasp axis (soft torsional
  # friction), but the hammer stays near level: < 30 degrees.
  assert (quat[start:end + 1, :, 0] > math.cos(math.radians(15))).all()


def test_puck_falls_through_the_hole():
  rollouts = _shared("sweep-into")
  vectors = np.tile([0.0, 0.84, 0.02, 0.0, 0.84, 0.02], (NUM_ENVS, 1))
  out = rollouts(PROBE, task_vectors=jnp.asarray(vectors, jnp.float32))
  puck_z = out["obs"][:, :, 6]
  assert (out["obs0"][:, 6] > 0.06).all()  # placed at table-top height
  # Falls into the 5 cm deep hole and rests on its floor (z = 0).
  np.testing.assert_allclose(puck_z[-1], 0.02, atol=3e-3)
  assert (out["success"][-1] == 1).all()
  assert (out["reward"][-1] == 10).all()


# ----- hand-built states for the rewards -------------------------------------
def _obs(hand=(0, 0.6, 0.2), gripper=1.0, obj=(0, 0, 0), quat=(0, 0, 0, 0)):
  obs = np.zeros(39, np.float32)
  obs[0:3], obs[3], obs[4:7], obs[7:11] = hand, gripper, obj, quat
  return jnp.asarray(obs)


def test_door_reward_hand_built():
  door_pos = np.array([0.05, 0.9, 0.15])
  target = jnp.asarray(door_pos + np.array(door_open.TARGET_OFFSET))
  handle = np.array([0.2, 0.7, 0.15])
  # Closed door, gripper open, hand far above: only the opened term's tail.
  reward, _ = door_open.door_open_reward(
      _obs(hand=(0.2, 0.7, 0.5), obj=handle), jnp.array([0, 0, 0, -1.0]),
      target, 0.0)
  tail = 0.8 / ((3 * (2 * math.pi / 3 - 0.5) / (math.pi / 3)) ** 2 + 1)
  np.testing.assert_allclose(reward, 8 * tail, rtol=1e-5)
  # Hand in place next to the handle, fingers closed, door at 120 degrees:
  # ready = grab = opened = 1 -> 2 + 8 = 10 without the success override.
  hand = handle + np.array([-0.05, 0, 0]) + np.array([0.05, 0.03, -0.01])
  obs = _obs(hand=hand, obj=handle)
  reward, _ = door_open.door_open_reward(obs, jnp.array([0, 0, 0, 1.0]),
                                         target, -2 * math.pi / 3)
  np.testing.assert_allclose(reward, 10.0, rtol=1e-5)
  assert door_open.door_open_success(obs, target) == 0
  # Success (handle x within 0.08 of target x) overrides to 10.
  obs = _obs(hand=(0.2, 0.7, 0.5), obj=(float(target[0]) + 0.07, 0.6, 0.15))
  reward, _ = door_open.door_open_reward(obs, jnp.array([0, 0, 0, -1.0]),
                                         target, -1.5)
  assert door_open.door_open_success(obs, target) == 1
  np.testing.assert_allclose(reward, 10.0)
  obs = _obs(hand=(0.2, 0.7, 0.5), obj=(float(target[0]) + 0.09, 0.6, 0.15))
  assert door_open.door_open_success(obs, target) == 0


def test_sweep_reward_hand_built():
  puck = np.array([0.05, 0.65, 0.07])
  tcp = jnp.asarray(puck)
  init_tcp = jnp.array([0.0, 0.6, 0.15])
  # Pads 3 cm either side of the puck, tcp on it: caging 1, gripping
  # hamacher(g, g) with g = 1 / ((3 * 0.005 / 0.02)^2 + 1).
  g = 1 / ((3 * 0.005 / 0.02) ** 2 + 1)
  gripping = g * g / (2 * g - g * g)
  reward, success, terms = sweep_into.sweep_into_reward(
      _obs(obj=puck), jnp.zeros(4), tcp, puck[1] + 0.03, puck[1] - 0.03,
      jnp.asarray(puck), init_tcp)
  np.testing.assert_allclose(terms["grasp_reward"], (1 + gripping) / 2,
                             rtol=1e-5)
  dist = np.linalg.norm(puck[:2] - [0.0, 0.84])
  in_place = 1 / ((3 * (dist - 0.05) / dist) ** 2 + 1)
  grasped = (1 + gripping) / 2
  expected = 2 * grasped + 6 * (grasped * in_place
                                / (grasped + in_place - grasped * in_place))
  np.testing.assert_allclose(reward, expected, rtol=1e-5)
  assert success == 0
  # Within 5 cm of the hole (xy only; z is ignored): reward 10, success.
  near = np.array([0.03, 0.81, 0.02])
  reward, success, _ = sweep_into.sweep_into_reward(
      _obs(obj=near), jnp.zeros(4), tcp, 0.9, 0.5, jnp.asarray(puck),
      init_tcp)
  assert success == 1 and reward == 10.0
  reward, success, _ = sweep_into.sweep_into_reward(
      _obs(obj=(0.0, 0.78, 0.07)), jnp.zeros(4), tcp, 0.9, 0.5,
      jnp.asarray(puck), init_tcp)
  assert success == 0 and reward < 10.0


def test_hammer_reward_hand_built():
  hammer_pos = np.array([0.08, 0.68, 0.11])  # head (+0.16, +0.06) on target
  level = (1.0, 0.0, 0.0, 0.0)
  args = dict(tcp=jnp.asarray(hammer_pos + [-0.04, 0, 0]),
              left_pad_y=hammer_pos[1] + 0.0175,
              right_pad_y=hammer_pos[1] - 0.0175,
              obj_init_pos=jnp.array([0.0, 0.45, 0.0]),
              init_tcp=jnp.array([0.0, 0.4, 0.15]))
  obs = _obs(hand=hammer_pos + [-0.04, 0, 0.05], obj=hammer_pos, quat=level)
  grip = jnp.array([0, 0, 0, 1.0])
  reward, success, terms = hammer.hammer_reward(obs, grip, nail_qpos=0.05,
                                                **args)
  # Caged and closed: grab = 1; head on target: in_place = 1; quat_r = 1.
  np.testing.assert_allclose(terms["grasp_reward"], 1.0, rtol=1e-5)
  np.testing.assert_allclose(reward, 8.0, rtol=1e-5)
  assert success == 0
  reward, success, _ = hammer.hammer_reward(obs, grip, nail_qpos=0.095, **args)
  assert success == 1 and reward == 10.0
  # Nail in but hammer tipped over: success, yet no override (reward <= 5).
  tipped = (0.9, 0.0, 0.4359, 0.0)
  obs = _obs(hand=hammer_pos + [-0.04, 0, 0.05], obj=hammer_pos, quat=tipped)
  reward, success, terms = hammer.hammer_reward(obs, grip, nail_qpos=0.095,
                                                **args)
  quat_r = max(1 - np.linalg.norm(np.array(tipped) - level) / 0.4, 0)
  assert success == 1
  np.testing.assert_allclose(terms["quat_reward"], quat_r, rtol=1e-4)
  np.testing.assert_allclose(reward, 8.0 * quat_r, rtol=1e-4)
  assert reward < 5


def test_door_angle_from_quaternion():
  # The door policy reads the door angle back from the handle quaternion.
  from mrn_jax.envs.metaworld import base
  q0 = np.array([0.15117107, 0.6907585, -0.15062095, 0.69087866])  # w,x,y,z
  w, x, y, z = q0
  mat0 = np.array([
      [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
      [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
      [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
  for theta in (0.0, -0.5, -1.383, -1.6, -1.816, -2.0):
    rz = np.array([[math.cos(theta), -math.sin(theta), 0],
                   [math.sin(theta), math.cos(theta), 0], [0, 0, 1]])
    quat = base.mat_to_quat_xyzw(jnp.asarray(rz @ mat0, jnp.float32))
    obs = _obs(quat=np.asarray(quat))
    np.testing.assert_allclose(policies.door_angle_from_obs(obs), theta,
                               atol=1e-4)

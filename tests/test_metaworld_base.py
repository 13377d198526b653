"""Sawyer base: reward helpers, observation layout, hand control, reset.

The env checks run button-press's compiled rollout (12 envs, 160 steps,
here with open-loop actions), which the other Meta-world test files share
(``tests/metaworld_rollouts.py``).
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from mujoco import mjx
from scipy.spatial.transform import Rotation

from mrn_jax.envs.metaworld import base, rewards
from mrn_jax.envs.metaworld.button_press import ButtonPress

import metaworld_rollouts

# The shared rollout programs: keep the Meta-world files on one xdist worker.
pytestmark = pytest.mark.xdist_group(metaworld_rollouts.XDIST_GROUP)

NUM_ENVS, NUM_STEPS = metaworld_rollouts.NUM_ENVS, metaworld_rollouts.NUM_STEPS


# ----- reward helpers (reward_utils.py), hand-computed values --------------
def test_tolerance_long_tail_values():
  tol = lambda x, m: float(rewards.tolerance(x, (0.0, 0.05), m))
  assert tol(0.03, 0.2) == 1.0  # inside the bounds
  assert tol(0.05, 0.2) == 1.0  # on the upper bound
  # One margin past the bound: value_at_margin = 0.1.
  assert tol(0.25, 0.2) == pytest.approx(0.1, abs=1e-6)
  # d = 1/3 margin: 1 / ((3 * 1/3)^2 + 1) = 0.5.
  assert tol(0.05 + 0.2 / 3, 0.2) == pytest.approx(0.5, abs=1e-6)
  # d = 2 margins: 1 / (36 + 1).
  assert tol(0.45, 0.2) == pytest.approx(1 / 37, abs=1e-6)
  # Below the lower bound, distance to the lower bound.
  assert float(rewards.tolerance(-0.1, (0.0, 0.05), 0.1)) == pytest.approx(
      0.1, abs=1e-6)
  # Zero margin: 0 outside, 1 inside.
  assert tol(0.06, 0.0) == 0.0 and tol(0.01, 0.0) == 1.0


def test_hamacher_product_values():
  h = lambda a, b: float(rewards.hamacher_product(a, b))
  assert h(0.5, 0.5) == pytest.approx(0.25 / 0.75)
  assert h(1.0, 0.3) == pytest.approx(0.3)
  assert h(0.2, 0.4) == pytest.approx(0.08 / 0.52)
  assert h(0.0, 0.0) == 0.0 and h(0.0, 0.7) == 0.0


def test_quaternion_matches_scipy_order_and_sign():
  for seed in range(20):
    rot = Rotation.random(random_state=seed)
    ours = np.asarray(base.mat_to_quat_xyzw(jnp.asarray(rot.as_matrix())))
    np.testing.assert_allclose(ours, Rotation.from_matrix(
        rot.as_matrix()).as_quat(), atol=1e-5)


# ----- one compiled rollout with designed open-loop actions ---------------
def _open_loop_actions():
  rng = np.random.default_rng(0)
  actions = rng.uniform(-1, 1, (NUM_STEPS, NUM_ENVS, 4)).astype(np.float32)
  actions[:, :6] = 0.0
  actions[:, :6, 3] = -1.0  # gripper open
  actions[:10, 0, 0] = 1.0  # env 0: +x for 10 steps
  actions[:10, 1, 1] = 1.0  # env 1: +y for 10 steps
  actions[:10, 2, 2] = -1.0  # env 2: -z for 10 steps
  actions[:, 3, 3] = 1.0  # env 3: close the gripper
  # env 4: hold still with the gripper open (the hand reset's action)
  actions[:, 5, 2] = 1.0  # env 5: +z all along (mocap ceiling 0.5)
  return actions


@pytest.fixture(scope="module")
def rollout():
  rollouts = metaworld_rollouts.shared("button-press")
  out = rollouts(metaworld_rollouts.OPEN_LOOP, open_loop=_open_loop_actions())
  return rollouts.env, {
      "obs": np.concatenate([out["obs0"][None], out["obs"]]),
      "reward": out["reward"], "task_vector": out["task_vectors"],
      "last": out["last"]}


def test_rollout_finite_and_in_bounds(rollout):
  _, out = rollout
  obs = out["obs"]
  assert obs.shape == (NUM_STEPS + 1, NUM_ENVS, 39)
  assert np.all(np.isfinite(obs)) and np.all(np.isfinite(out["reward"]))
  assert np.all(obs[..., 0:3] >= np.array(base.HAND_SPACE_LOW) - 1e-6)
  assert np.all(obs[..., 0:3] <= np.array(base.HAND_SPACE_HIGH) + 1e-6)
  assert np.all((obs[..., 3] >= 0) & (obs[..., 3] <= 1))
  assert np.all(obs[..., 36:39] == 0.0)  # goal hidden by default


def test_reset_observation_layout(rollout):
  _, out = rollout
  obs0 = out["obs"][0]
  np.testing.assert_array_equal(obs0[:, 18:36], obs0[:, 0:18])
  # As the native arm after its reset: still swinging, 4.5 mm ahead of its
  # mocap in x, and 4.3 mm below it under the arm's weight.
  ahead = obs0[:, 0] - ButtonPress.HAND_INIT_POS[0]
  assert np.all((ahead > 0.003) & (ahead < 0.006)), ahead
  np.testing.assert_allclose(obs0[:, 1], ButtonPress.HAND_INIT_POS[1],
                             atol=1e-3)
  sag = ButtonPress.HAND_INIT_POS[2] - obs0[:, 2]
  assert np.all((sag > 0.003) & (sag < 0.005)), sag
  np.testing.assert_allclose(obs0[:, 3], 1.0, atol=1e-3)  # gripper open
  # Object block: button front = box + (0, -0.193, 0); quat (1, 0, 0, 0).
  box = out["task_vector"]
  np.testing.assert_allclose(obs0[:, 4:7], box + np.array([0, -0.193, 0]),
                             atol=1e-5)
  np.testing.assert_allclose(obs0[:, 7:11], np.broadcast_to(
      [1.0, 0, 0, 0], (NUM_ENVS, 4)), atol=1e-6)
  np.testing.assert_array_equal(obs0[:, 11:18], 0.0)


def test_the_observation_is_of_the_state_after_the_step(rollout):
  """As Meta-world's ``step``, which runs ``mj_forward`` after the physics:
  the observation's frame (hand, gripper opening, objects) is where the
  step's last substep left them, not where they were before that substep
  (2.5 ms earlier: up to 7 mm off on these envs)."""
  env, out = rollout
  last = out["last"]
  frames = jax.jit(jax.vmap(lambda info, data: env.current_frame(
      mjx.kinematics(env.model_for(info), data))))(last.info, last.data)
  # The random actions' envs move, so a stale frame would be millimetres off.
  assert np.abs(out["obs"][-1, :, :3] - out["obs"][-2, :, :3]).max() > 3e-3
  np.testing.assert_allclose(np.asarray(last.obs[:, :18]), np.asarray(frames),
                             atol=2e-5)


def test_previous_frame_slot(rollout):
  _, out = rollout
  obs = out["obs"]
  np.testing.assert_array_equal(obs[1:, :, 18:36], obs[:-1, :, 0:18])


def test_actions_move_hand_about_1cm_per_step(rollout):
  _, out = rollout
  hand = out["obs"][..., 0:3]
  for env_index, axis, sign in ((0, 0, 1.0), (1, 1, 1.0), (2, 2, -1.0)):
    moved = sign * (hand[40, env_index, axis] - hand[0, env_index, axis])
    assert moved == pytest.approx(0.10, abs=0.005)  # 10 steps x 1 cm
    per_step = sign * (hand[10, env_index, axis] - hand[9, env_index, axis])
    assert per_step == pytest.approx(0.01, abs=0.002)
    others = np.delete(hand[40, env_index] - hand[0, env_index], axis)
    assert np.all(np.abs(others) < 0.007)  # the arm's swing after the reset


def test_gripper_closes_and_mocap_is_clipped(rollout):
  _, out = rollout
  obs = out["obs"]
  assert obs[-1, 3, 3] < 0.5  # closed: claws 0.03 m apart -> 0.3
  assert obs[-1, 4, 3] > 0.99
  assert obs[-1, 5, 2] == pytest.approx(base.MOCAP_HIGH[2], abs=0.005)


def test_hand_reset_swings_to_rest(rollout):
  """Holding the hand reset's action (mocap at HAND_INIT_POS, gripper open),
  the arm swings back to its mocap over about 40 steps, as the native one
  does (tests/test_metaworld_arm.py has the native numbers), then rests.
  """
  _, out = rollout
  hand = out["obs"][:, 4, :3]
  assert abs(hand[40, 0] - ButtonPress.HAND_INIT_POS[0]) < 1e-3
  assert np.abs(hand[40:] - hand[40]).max() < 1e-3
  drift = np.abs(out["obs"][:, 4, :18] - out["obs"][0, 4, :18])
  assert drift[:, 3].max() < 5e-4  # the gripper
  # The button's spring (0.25 N at q = 0) settles it into its soft limit by
  # under a millimetre, in the original as well (its qpos is set after the
  # hand reset).
  assert drift[:, 4:].max() < 1e-3


def test_task_vectors_drawn_from_range(rollout):
  _, out = rollout
  vec = out["task_vector"]
  assert np.all(vec >= np.array(ButtonPress.TASK_LOW) - 1e-6)
  assert np.all(vec <= np.array(ButtonPress.TASK_HIGH) + 1e-6)
  assert len(np.unique(vec[:, 0])) == NUM_ENVS


def test_goal_observable_and_reset_to_task_replays(rollout):
  env, out = rollout
  config = base.default_config()
  config.goal_observable = True
  visible = ButtonPress(config)
  task_vector = out["task_vector"][7]
  state = jax.jit(visible.reset_to_task)(jax.random.PRNGKey(5),
                                         jnp.asarray(task_vector))
  obs = np.asarray(state.obs)
  # Same task vector -> the same reset as in the batched rollout.
  np.testing.assert_allclose(obs[:36], out["obs"][0, 7, :36], atol=1e-6)
  # Goal = site 'hole' = box + (0, -0.1, 0).
  np.testing.assert_allclose(obs[36:39], task_vector + np.array([0, -0.1, 0]),
                             atol=1e-5)
  assert env.observation_size == 39 and env.action_size == 4

"""Reward training session: learns, respects ``count``, stops early."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mrn_jax import reward
from mrn_jax.reward import preferences

# Module-scoped fixtures: keep this file on one xdist worker.
pytestmark = pytest.mark.xdist_group("reward_training")

OBS, ACT, H = 4, 2, 5
WEIGHTS = np.array([1.0, -0.5, 0.8, 0.0, 0.6, -1.0], np.float32)


@functools.partial(jax.jit, static_argnums=1)
def synthetic_pairs(key, n):
  """Pairs labelled by a hidden linear-tanh reward."""
  keys = jax.random.split(key, 4)
  obs0 = jax.random.normal(keys[0], (n, H, OBS))
  act0 = jax.random.uniform(keys[1], (n, H, ACT), minval=-1, maxval=1)
  obs1 = jax.random.normal(keys[2], (n, H, OBS))
  act1 = jax.random.uniform(keys[3], (n, H, ACT), minval=-1, maxval=1)
  true = lambda o, a: jnp.tanh(jnp.concatenate([o, a], -1) @ WEIGHTS).sum(-1)
  label = (true(obs1, act1) > true(obs0, act0)).astype(jnp.float32)
  return obs0, act0, obs1, act1, label


@pytest.fixture(scope="module")
def setup():
  # 10× the paper lr so the tiny test problem converges in few epochs.
  optimizer = reward.make_reward_optimizer(3e-3)
  train = jax.jit(reward.make_reward_trainer(optimizer, max_epochs=200))
  state = jax.jit(lambda key: reward.init_reward_learner(
      key, OBS, ACT, optimizer, hidden_size=32, depth=2))(jax.random.PRNGKey(0))
  return optimizer, train, state


def filled(count, garbage=np.nan):
  return _filled(count, garbage)


@jax.jit
def _filled(count, garbage, capacity=1000):
  """A dataset with ``count`` real pairs and ``garbage`` everywhere else."""
  data = preferences.init_preferences(capacity, H, OBS, ACT)
  data = data.replace(**{f: jnp.full_like(getattr(data, f), garbage)
                         for f in ("obs0", "action0", "obs1", "action1",
                                   "label")})
  batch = synthetic_pairs(jax.random.PRNGKey(1), capacity)
  return preferences.append(data, *batch, jnp.arange(capacity) < count)


@jax.jit
def held_out_accuracy(params):
  obs0, act0, obs1, act1, label = synthetic_pairs(jax.random.PRNGKey(99), 1000)
  logits = reward.preference_logits(reward.mean_reward(params, obs0, act0),
                                    reward.mean_reward(params, obs1, act1))
  return reward.preference_accuracy(logits, label).mean()


def test_learns_synthetic_preferences(setup):
  _, train, state = setup
  before = float(held_out_accuracy(state.params))
  data = filled(700)  # not a multiple of 128
  new_state, metrics = train(state, data, jax.random.PRNGKey(2))
  after = float(held_out_accuracy(new_state.params))
  assert after > 0.9, (before, after, metrics)
  assert 1 <= int(metrics["reward/epochs"]) <= 200
  assert float(metrics["reward/accuracy"]) > 0.85
  assert metrics["reward/member_accuracy"].shape == (3,)


def test_never_reads_beyond_count(setup):
  _, train, state = setup
  key = jax.random.PRNGKey(3)
  with_nan, m_nan = train(state, filled(300, garbage=np.nan), key)
  with_big, m_big = train(state, filled(300, garbage=1e6), key)
  for a, b in zip(jax.tree.leaves(with_nan.params),
                  jax.tree.leaves(with_big.params)):
    assert np.all(np.isfinite(a))
    np.testing.assert_array_equal(a, b)
  assert float(m_nan["reward/loss"]) == float(m_big["reward/loss"])


def test_empty_dataset_is_a_no_op(setup):
  _, train, state = setup
  new_state, metrics = train(state, filled(0), jax.random.PRNGKey(4))
  assert int(metrics["reward/epochs"]) == 0
  for a, b in zip(jax.tree.leaves(new_state.params),
                  jax.tree.leaves(state.params)):
    np.testing.assert_array_equal(a, b)


def test_stops_early_once_accurate(setup):
  _, train, state = setup
  # 20 pairs are memorised fast: accuracy passes 0.97 well before 200 epochs.
  new_state, metrics = train(state, filled(20), jax.random.PRNGKey(5))
  assert int(metrics["reward/epochs"]) < 200
  assert float(metrics["reward/accuracy"]) > 0.97

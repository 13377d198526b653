"""Scripted B-Pref teachers on crafted segment rewards."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mrn_jax import reward
from mrn_jax.reward import teachers

N = 20000  # pairs for the frequency checks (binomial sd ≈ 0.003)


@functools.partial(jax.jit, static_argnums=0)
def label(teacher, reward0, reward1, key, margin):
  return teacher(reward0, reward1, key, teacher.thresholds(margin))


def constant_pairs(r0, r1, n=N, horizon=4):
  """n pairs with per-step rewards r0/horizon and r1/horizon (sums r0, r1)."""
  full = lambda r: jnp.full((n, horizon), r / horizon, jnp.float32)
  return full(r0), full(r1)


def test_unknown_teacher_lists_valid_names():
  with pytest.raises(ValueError) as error:
    reward.make_teacher("clairvoyant")
  for name in ("oracle", "mistake", "noisy", "skip", "myopic", "equal"):
    assert name in str(error.value)


def test_table_parameters():
  spec = {n: reward.make_teacher(n).spec for n in reward.TEACHERS}
  assert spec["noisy"].beta == 1.0 and np.isinf(spec["oracle"].beta)
  assert spec["myopic"].gamma == 0.9
  assert (spec["mistake"].eps_mistake, spec["skip"].eps_skip,
          spec["equal"].eps_equal) == (0.1, 0.1, 0.1)
  thresholds = reward.make_teacher("skip").thresholds(30.0)
  np.testing.assert_allclose([thresholds.skip, thresholds.equal], [3.0, 0.0])
  np.testing.assert_allclose(reward.segment_margin(600.0, 50, 1000), 30.0)


def test_oracle_higher_return_wins():
  r0 = jnp.array([[1.0, 0.0], [0.0, 0.0], [0.5, 0.5], [-1.0, 0.0]])
  r1 = jnp.array([[0.0, 0.5], [0.1, 0.0], [0.5, 0.5], [-0.5, 0.0]])
  labels, valid = label(reward.make_teacher("oracle"), r0, r1,
                        jax.random.PRNGKey(0), 1.0)
  np.testing.assert_array_equal(labels, [0.0, 1.0, 0.0, 1.0])  # tie -> 0
  assert bool(valid.all())


def test_myopic_weights_later_steps():
  horizon = 10
  np.testing.assert_allclose(
      teachers.discounted_return(jnp.ones((horizon,)), 0.9),
      sum(0.9**(horizon - 1 - t) for t in range(horizon)), rtol=1e-6)
  early = jnp.zeros((1, horizon)).at[0, 0].set(1.0)  # 0.9^9 = 0.387
  late = jnp.zeros((1, horizon)).at[0, -1].set(0.9)  # 0.9
  key = jax.random.PRNGKey(0)
  myopic, _ = label(reward.make_teacher("myopic"), early, late, key, 1.0)
  oracle, _ = label(reward.make_teacher("oracle"), early, late, key, 1.0)
  assert float(myopic[0]) == 1.0 and float(oracle[0]) == 0.0


def test_noisy_follows_bradley_terry():
  r0, r1 = constant_pairs(0.0, 1.0)  # P[label 1] = sigmoid(1) = 0.731
  labels, valid = label(reward.make_teacher("noisy"), r0, r1,
                        jax.random.PRNGKey(1), 1.0)
  assert abs(float(labels.mean()) - 1.0 / (1.0 + np.exp(-1.0))) < 0.015
  assert bool(valid.all())
  assert set(np.unique(labels)) == {0.0, 1.0}


def test_mistake_flip_rate():
  r0, r1 = constant_pairs(0.0, 1.0)
  labels, _ = label(reward.make_teacher("mistake"), r0, r1,
                    jax.random.PRNGKey(2), 1.0)
  assert abs(float(1.0 - labels.mean()) - 0.1) < 0.01


def test_mistake_rate_is_the_config_s():
  """reward.teacher_eps_mistake sets the mistake teacher's flip rate and
  leaves the other teachers as they are."""
  r0, r1 = constant_pairs(0.0, 1.0)
  teacher = reward.make_teacher("mistake", 0.2)
  assert teacher.spec.eps_mistake == 0.2
  labels, _ = label(teacher, r0, r1, jax.random.PRNGKey(2), 1.0)
  assert abs(float(1.0 - labels.mean()) - 0.2) < 0.015
  assert reward.make_teacher("mistake").spec.eps_mistake == 0.1
  for name in ("oracle", "noisy", "equal"):
    assert reward.make_teacher(name, 0.2).spec == teachers.TEACHERS[name]


def test_skip_drops_low_return_pairs():
  # margin 10 -> thres_skip 1: pairs whose better segment sums below 1 go.
  sums0 = jnp.array([0.5, 2.0, 0.9, -3.0, 1.0])
  sums1 = jnp.array([0.2, 0.0, 0.95, 0.99, -1.0])
  r0 = sums0[:, None] * jnp.ones((1, 3)) / 3
  r1 = sums1[:, None] * jnp.ones((1, 3)) / 3
  labels, valid = label(reward.make_teacher("skip"), r0, r1,
                        jax.random.PRNGKey(3), 10.0)
  np.testing.assert_array_equal(valid, [False, True, False, False, True])
  np.testing.assert_array_equal(labels[valid], [0.0, 0.0])
  # the oracle never skips
  _, valid = label(reward.make_teacher("oracle"), r0, r1,
                   jax.random.PRNGKey(3), 10.0)
  assert bool(valid.all())


def test_equal_gives_half_within_threshold():
  # margin 10 -> thres_equal 1.
  sums0 = jnp.array([0.0, 0.0, 5.0, 2.0])
  sums1 = jnp.array([0.9, 1.1, 4.5, -2.0])
  r0 = sums0[:, None] * jnp.ones((1, 2)) / 2
  r1 = sums1[:, None] * jnp.ones((1, 2)) / 2
  labels, valid = label(reward.make_teacher("equal"), r0, r1,
                        jax.random.PRNGKey(4), 10.0)
  np.testing.assert_allclose(labels, [0.5, 1.0, 0.5, 0.0])
  assert bool(valid.all())

"""SURF: temporal crops, pseudo-labels, semi-supervised training; RUNE."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mrn_jax import reward
from mrn_jax.reward import preferences, rune, surf

# Module-scoped fixtures: keep this file on one xdist worker.
pytestmark = pytest.mark.xdist_group("reward_surf")

OBS, ACT, H, WINDOW, CROP = 3, 1, 10, 2, 2
STORED = H + 2 * WINDOW
WEIGHTS = np.array([1.0, -0.7, 0.5, 0.8], np.float32)


def test_crop_masks():
  mask0, mask1 = surf.crop_masks(jax.random.PRNGKey(0), (2000, STORED), H, CROP)
  for mask in (mask0, mask1):
    mask = np.asarray(mask)
    length = mask.sum(1)
    assert length.min() == H - CROP and length.max() == H + CROP
    # one contiguous window per row
    assert np.all(np.abs(np.diff(mask, axis=1)).sum(1) <= 2)
  # shared length per pair, independent starts
  np.testing.assert_array_equal(mask0.sum(1), mask1.sum(1))
  assert np.mean(np.argmax(mask0, 1) != np.argmax(mask1, 1)) > 0.5
  assert surf.surf_iterations(20, 130) == 21
  np.testing.assert_array_equal(surf.central(jnp.arange(STORED)[None], WINDOW),
                                [np.arange(WINDOW, WINDOW + H)])


def synthetic(key, n, capacity):
  """``n`` labelled 14-step pairs in a dataset of ``capacity``, NaN beyond."""
  return _synthetic(key, n, capacity)


@functools.partial(jax.jit, static_argnums=2)
def _synthetic(key, n, capacity):
  keys = jax.random.split(key, 4)
  shape = (capacity, STORED)
  obs0 = jax.random.normal(keys[0], shape + (OBS,))
  obs1 = jax.random.normal(keys[1], shape + (OBS,))
  act0 = jax.random.uniform(keys[2], shape + (ACT,), minval=-1, maxval=1)
  act1 = jax.random.uniform(keys[3], shape + (ACT,), minval=-1, maxval=1)
  true = lambda o, a: jnp.tanh(jnp.concatenate([o, a], -1) @ WEIGHTS)
  r0, r1 = surf.central(true(obs0, act0), WINDOW), surf.central(
      true(obs1, act1), WINDOW)
  label = (r1.sum(-1) > r0.sum(-1)).astype(jnp.float32)
  data = preferences.init_preferences(capacity, STORED, OBS, ACT)
  data = data.replace(**{f: jnp.full_like(getattr(data, f), jnp.nan)
                         for f in ("obs0", "action0", "obs1", "action1")})
  return preferences.append(data, obs0, act0, obs1, act1, label,
                            jnp.arange(capacity) < n)


@pytest.fixture(scope="module")
def setup():
  optimizer = reward.make_reward_optimizer(3e-3)  # tiny problem: faster lr
  state = jax.jit(lambda k: reward.init_reward_learner(
      k, OBS, ACT, optimizer, hidden_size=32, depth=2))(jax.random.PRNGKey(0))
  make = lambda threshold: jax.jit(surf.make_surf_trainer(
      optimizer, batch_size=32, mu=2, threshold_u=threshold, window=WINDOW,
      crop_range=CROP))
  labelled = synthetic(jax.random.PRNGKey(1), 150, 700)  # NaN beyond 150
  unlabelled = synthetic(jax.random.PRNGKey(2), 600, 700)
  return state, make(0.99), labelled, unlabelled


@jax.jit
def held_out_accuracy(params):
  test = synthetic(jax.random.PRNGKey(9), 700, 700)
  logits = reward.preference_logits(
      reward.mean_reward(params, surf.central(test.obs0, WINDOW),
                         surf.central(test.action0, WINDOW)),
      reward.mean_reward(params, surf.central(test.obs1, WINDOW),
                         surf.central(test.action1, WINDOW)))
  return reward.preference_accuracy(logits, test.label).mean()


def test_semi_supervised_training_learns(setup):
  state, train, labelled, unlabelled = setup
  new_state, metrics = train(state, labelled, unlabelled, 150,
                             jax.random.PRNGKey(3))
  assert float(held_out_accuracy(new_state.params)) > 0.9, metrics
  assert int(metrics["reward/iterations"]) == 150
  assert 0.0 < float(metrics["reward/pseudo_label_fraction"]) < 1.0
  for leaf in jax.tree.leaves(new_state.params):
    assert np.all(np.isfinite(leaf))  # NaN slots beyond count never read
  # The unlabelled term counts, weighted by lambda_u: one iteration from the
  # trained state (confident pseudo-labels), same key and batches, at
  # lambda_u = 0 and 1; the reported loss is supervised + lambda_u × it.
  one = {lam: jax.jit(surf.make_surf_trainer(
      reward.make_reward_optimizer(3e-3), batch_size=32, mu=2,
      threshold_u=0.99, lambda_u=lam, window=WINDOW, crop_range=CROP))(
          new_state, labelled, unlabelled, 1, jax.random.PRNGKey(5))
         for lam in (0.0, 1.0)}
  loss = {lam: float(m["reward/loss"]) for lam, (_, m) in one.items()}
  assert float(one[1.0][1]["reward/pseudo_label_fraction"]) > 0.1
  assert loss[1.0] - loss[0.0] > 1e-4, loss  # the unlabelled loss
  assert not np.allclose(jax.tree.leaves(one[1.0][0].params)[0],
                         jax.tree.leaves(one[0.0][0].params)[0])
  # with no labelled pairs the session is a no-op
  empty = synthetic(jax.random.PRNGKey(1), 0, 700)
  same, metrics = train(state, empty, unlabelled, 20, jax.random.PRNGKey(4))
  assert int(metrics["reward/iterations"]) == 0
  for x, y in zip(jax.tree.leaves(same.params), jax.tree.leaves(state.params)):
    np.testing.assert_array_equal(x, y)


def test_pseudo_labels():
  # P[σ1 ≻ σ0] = sigmoid(logit1 − logit0): 0.993, 0.5, 0.007, 0.73
  logits = jnp.array([[0.0, 5.0], [1.0, 1.0], [5.0, 0.0], [0.0, 1.0]])
  label, confident = surf.pseudo_labels(logits, 0.99)
  np.testing.assert_array_equal(label, [1.0, 0.0, 0.0, 1.0])
  np.testing.assert_array_equal(confident, [True, False, True, False])


def test_rune_bonus():
  @jax.jit
  def run(key):
    params = reward.init_ensemble(key, OBS, ACT, hidden_size=8)
    obs, act = jnp.ones((5, OBS)), jnp.zeros((5, ACT))
    each = reward.ensemble_apply(params, obs, act)
    return each, rune.rune_reward(params, obs, act, 100000), rune.rune_beta(0)

  each, got, beta0 = run(jax.random.PRNGKey(0))
  beta = 0.05 * (1 - 1e-5)**100000
  np.testing.assert_allclose(got, each.mean(0) + beta * each.std(0),
                             rtol=1e-5)
  np.testing.assert_allclose(beta0, 0.05)
  assert float(each.std(0).min()) > 0  # the bonus is not trivially zero

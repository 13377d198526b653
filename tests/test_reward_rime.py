"""RIME: thresholds, trust and flip masks, running KL statistics, the
session's training set and warmup, the warm start's target and loss."""

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

from mrn_jax import pebble, reward
from mrn_jax.reward import preferences, rime, warm_start

OBS, ACT, H = 2, 1, 5
SLOPES = (1.0, 1.1, 1.2)  # member m's reward: tanh(SLOPES[m] · obs[0])


def stats(mean=0.0, var=1.0, max_=0.0, count=0.0):
  f = lambda x: jnp.asarray(x, jnp.float32)
  return rime.KLStats(mean=f(mean), var=f(var), max=f(max_), count=f(count))


def test_beta_decays_linearly_over_k_epochs_then_stays():
  beta = lambda t: float(rime.threshold_beta(t, beta_init=3.0, beta_min=1.0,
                                             decay_epochs=60))
  assert beta(0) == 3.0
  assert beta(30) == pytest.approx(2.0)
  assert beta(60) == pytest.approx(1.0)
  assert beta(500) == 1.0


def test_lower_threshold_from_running_max_and_variance():
  # -log(0.5) + 0.5 · 0.5 + min(2 · 0.4, 3) = 0.693147 + 0.25 + 0.8
  got = rime.lower_threshold(stats(var=0.4, max_=0.5), 2.0, alpha=0.5)
  assert float(got) == pytest.approx(1.743147, abs=1e-5)
  # The uncertainty term is capped at 3: -log(2) + 1 + min(3 · 2, 3).
  got = rime.lower_threshold(stats(var=2.0, max_=2.0), 3.0, alpha=0.5)
  assert float(got) == pytest.approx(-np.log(2.0) + 1.0 + 3.0, abs=1e-5)
  # Initial statistics (max 0, var 1), β 3: -log(1e-8) + 3.
  got = rime.lower_threshold(stats(), 3.0, alpha=0.5)
  assert float(got) == pytest.approx(18.420681 + 3.0, abs=1e-4)


def test_trust_and_flip_masks_on_hand_made_kl():
  kl = jnp.array([0.1, 1.0, 1.8, 7.0, 10.0, 0.05])
  stored = jnp.arange(6) < 5  # the last slot is beyond count
  # Threshold 1.743147 (above); τ_upper = -log(0.001) = 6.907755.
  trusted, flipped = rime.trust_and_flip(kl, stored, stats(var=0.4, max_=0.5),
                                         2.0, alpha=0.5, flipping_tau=0.001)
  np.testing.assert_array_equal(trusted, [1, 1, 0, 0, 0, 0])
  np.testing.assert_array_equal(flipped, [0, 0, 0, 1, 1, 0])
  # At the start (threshold 21.4) every stored pair is trusted; 7 and 10
  # are also flipped: RIME trains on them twice.
  trusted, flipped = rime.trust_and_flip(kl, stored, stats(), 3.0)
  np.testing.assert_array_equal(trusted, [1, 1, 1, 1, 1, 0])
  np.testing.assert_array_equal(flipped, [0, 0, 0, 1, 1, 0])
  np.testing.assert_array_equal(
      rime.training_labels(jnp.array([0.0, 1.0, 0.5, 1.0]),
                           jnp.array([True, False, True, True])),
      [1.0, 1.0, 0.5, 0.0])


def test_running_kl_statistics_update():
  kl = jnp.array([1.0, 2.0, 3.0, 100.0])
  s = rime.update_kl_stats(stats(), kl, jnp.array([True, True, True, False]))
  # batch mean 2, biased var 2/3, max 3; mean and max move 0.1 of the way;
  # var = (1 · 0 + 2/3 · 3 + 2² · 0 · 3 / 3) / 3.
  np.testing.assert_allclose([s.mean, s.var, s.max, s.count],
                             [0.2, 2 / 3, 0.3, 3.0], rtol=1e-6)
  s = rime.update_kl_stats(s, jnp.array([1.2, 5.0]), jnp.array([True, False]))
  # δ = 1.2 − 0.2 = 1: mean 0.3, max 0.3 + 0.1 · 0.9, var (2 + 0 + 1 · 3 · 1
  # / 4) / 4.
  np.testing.assert_allclose([s.mean, s.var, s.max, s.count],
                             [0.3, 0.6875, 0.39, 4.0], rtol=1e-6)
  same = rime.update_kl_stats(s, kl, jnp.zeros(4, bool))  # nothing trusted
  np.testing.assert_array_equal([same.mean, same.var, same.max, same.count],
                                [s.mean, s.var, s.max, s.count])


def test_warmup_factor():
  factor = lambda t, w: float(rime.warmup_factor(t, w))
  assert [factor(t, 4) for t in (0, 2, 4, 10)] == [0.0, 0.5, 1.0, 1.0]
  assert factor(0, 0) == 1.0  # no warmup


def linear_ensemble():
  """Depth-0 members, r_m = tanh(SLOPES[m] · obs[0])."""
  w = np.zeros((len(SLOPES), OBS + ACT, 1), np.float32)
  w[:, 0, 0] = SLOPES
  return {"dense_0": {"w": jnp.asarray(w),
                      "b": jnp.zeros((len(SLOPES), 1))}}


def dataset(values, labels, capacity=None):
  """Pairs whose segments hold obs[0] = v0 (σ0) and v1 (σ1) at every step."""
  values = np.asarray(values, np.float32)
  n = len(values)
  capacity = capacity or n
  seg = lambda v: jnp.asarray(np.broadcast_to(
      np.concatenate([v[:, None, None], np.zeros((n, 1, OBS - 1))], -1),
      (n, H, OBS)), jnp.float32)
  data = preferences.init_preferences(capacity, H, OBS, ACT)
  zeros = jnp.zeros((n, H, ACT))
  return preferences.append(data, seg(values[:, 0]), zeros, seg(values[:, 1]),
                            zeros, jnp.asarray(labels, jnp.float32),
                            jnp.ones(n, bool))


def expected_kl(values, labels):
  """Members' mean P against the label, in numpy."""
  values, labels = np.asarray(values), np.asarray(labels)
  slopes = np.asarray(SLOPES)[:, None, None]
  logits = H * np.tanh(slopes * values[None])  # (M, n, 2)
  p = np.exp(logits) / np.exp(logits).sum(-1, keepdims=True)
  p = p.mean(0)
  return -((1 - labels) * np.log(p[:, 0]) + labels * np.log(p[:, 1]))


# σ0, σ1 obs[0] and labels: 0–2 right (small KL), 3 mildly wrong (KL ≈ 1.4),
# 4 wrong (KL ≈ 3.7), 5–6 badly wrong (KL > 8).
VALUES = [[-0.4, 0.5], [0.3, -0.3], [0.6, 0.1], [0.05, -0.2], [0.3, -0.4],
          [-1.5, 1.5], [1.2, -1.6]]
LABELS = [1.0, 0.0, 0.0, 1.0, 1.0, 0.0, 1.0]


def test_pair_kl_is_the_ensemble_mean_cross_entropy():
  data = dataset(VALUES, LABELS, capacity=9)
  for block in (3, 256):  # several blocks, the last shifted back; one block
    kl = rime.pair_kl(linear_ensemble(), data, block=block)
    np.testing.assert_allclose(kl[:7], expected_kl(VALUES, LABELS), rtol=1e-5)
    np.testing.assert_array_equal(kl[7:], 0.0)


def _learner(optimizer, filters):
  params = linear_ensemble()
  return reward.RewardLearnerState(params=params,
                                   opt_state=optimizer.init(params),
                                   rime=filters)


def test_an_epoch_trains_on_trusted_pairs_and_flipped_labels_only():
  """With max KL 1 and var 0.5 (β 3) the threshold is 2: pairs 0–3 are
  trusted (3 with its own, wrong, label), 5–6 flipped, 4 left out. One
  epoch in one minibatch equals B-Pref's epoch on pairs 0–3 plus 5–6 with
  their labels flipped. Plain SGD, so the step is the loss's gradient (a
  first Adam step is lr · sign(gradient), blind to most of the loss)."""
  optimizer = optax.sgd(0.5)
  kl = expected_kl(VALUES, LABELS)
  assert (kl[:4] < 2.0).all() and 2.0 < kl[4] < 6.9 and (kl[5:] > 6.91).all()
  start = rime.init_rime_state().replace(kl=stats(var=0.5, max_=1.0,
                                                  count=10.0))
  data = dataset(VALUES, LABELS)
  train = reward.make_rime_trainer(
      optimizer, max_epochs=1, batch_size=16, warmup_epochs=0)
  state, metrics = jax.jit(train)(_learner(optimizer, start), data,
                                  jax.random.PRNGKey(0))
  assert (metrics["reward/trusted"], metrics["reward/flipped"]) == (4, 2)
  assert float(metrics["reward/kl_threshold"]) == pytest.approx(2.0, abs=1e-5)
  assert int(metrics["reward/epochs"]) == 1 and int(state.rime.epochs) == 1
  np.testing.assert_array_equal(data.label, LABELS)  # labels go back
  kept = [0, 1, 2, 3, 5, 6]
  fixed = [LABELS[i] if i < 4 else 1 - LABELS[i] for i in kept]
  plain = reward.make_reward_trainer(optimizer, max_epochs=1, batch_size=16)
  expected, _ = jax.jit(plain)(_learner(optimizer, None),
                               dataset([VALUES[i] for i in kept], fixed),
                               jax.random.PRNGKey(1))
  jax.tree.map(lambda a, b: np.testing.assert_allclose(a, b, rtol=1e-5,
                                                       atol=1e-7),
               state.params, expected.params)
  moved = jax.tree.map(lambda a, b: float(jnp.abs(a - b).max()),
                       state.params, linear_ensemble())
  assert max(jax.tree.leaves(moved)) > 1e-3  # it did train
  # The statistics took the trusted pairs' KL (computed before the step).
  want = rime.update_kl_stats(start.kl, jnp.asarray(kl, jnp.float32),
                              jnp.arange(7) < 4)
  jax.tree.map(lambda a, b: np.testing.assert_allclose(a, b, rtol=1e-5),
               state.rime.kl, want)


def test_warmup_starts_at_zero_and_early_stop_waits_for_least_epochs():
  optimizer = reward.make_reward_optimizer(1e-2)
  data = dataset(VALUES, LABELS)
  learner = _learner(optimizer, rime.init_rime_state())
  first = reward.make_rime_trainer(optimizer, max_epochs=1, warmup_epochs=3)
  state, metrics = jax.jit(first)(learner, data, jax.random.PRNGKey(0))
  assert float(metrics["reward/lr_factor"]) == 0.0
  jax.tree.map(np.testing.assert_array_equal, state.params, learner.params)
  # Accuracy > 0 from the first epoch, so only min_epochs = 2 holds the
  # session: it stops after epoch index 3, the fourth.
  session = reward.make_rime_trainer(optimizer, max_epochs=10, min_epochs=2,
                                     stop_accuracy=0.0, warmup_epochs=3)
  state, metrics = jax.jit(session)(state, data, jax.random.PRNGKey(1))
  assert float(metrics["reward/accuracy"]) > 0
  assert int(metrics["reward/epochs"]) == 4 and int(state.rime.epochs) == 5
  assert float(metrics["reward/lr_factor"]) == 1.0  # epoch 4 ≥ 3
  empty = dataset(VALUES[:1], LABELS[:1]).replace(count=jnp.zeros((), jnp.int32))
  _, metrics = jax.jit(session)(state, empty, jax.random.PRNGKey(2))
  assert int(metrics["reward/epochs"]) == 0


def test_warm_start_target_and_intrinsic_reward():
  s = pebble.RunningMeanStd(mean=jnp.asarray(2.0), var=jnp.asarray(4.0),
                            count=jnp.asarray(10.0))
  distance = jnp.array([2.0, 5.0, 0.5, 8.0])
  # scale max(|0.5 − 2|, |5 − 2|) = 3.
  np.testing.assert_allclose(pebble.warm_start_target(distance, s, 0.5, 5.0),
                             [0.0, 1.0, -0.5, 2.0], rtol=1e-6)
  got, new = pebble.rime_entropy_reward(distance, s)
  want = pebble.update_running_stats(s, distance)
  np.testing.assert_allclose(new.mean, want.mean)
  np.testing.assert_allclose(
      got, np.clip((distance - want.mean) / (3 * want.std), -1, 1), rtol=1e-6)


def test_warm_start_loss_and_update():
  params = linear_ensemble()
  obs = jnp.array([[0.5, 0.0], [-1.0, 0.0]])
  action = jnp.zeros((2, ACT))
  target = jnp.array([0.2, -0.3])
  want = sum(np.mean((np.tanh(s * np.array([0.5, -1.0])) - [0.2, -0.3])**2)
             for s in SLOPES)
  assert float(warm_start.warm_start_loss(params, obs, action, target)) == (
      pytest.approx(want, rel=1e-6))
  optimizer = reward.make_reward_optimizer(5e-2)
  update = jax.jit(reward.make_warm_start_update(optimizer))
  state = _learner(optimizer, None)
  losses = []
  for _ in range(50):
    state, loss = update(state, obs, action, target)
    losses.append(float(loss))
  assert losses[0] == pytest.approx(want, rel=1e-5) and losses[-1] < 0.25 * want

"""Reward ensemble shapes and the Bradley–Terry loss against hand numbers."""

import math

import jax
import jax.numpy as jnp
import numpy as np

from mrn_jax import reward


def test_ensemble_shapes_and_mean():
  @jax.jit
  def run(key):
    params = reward.init_ensemble(key, 5, 2, n_members=3, hidden_size=8,
                                  depth=3)
    obs, action = jnp.ones((4, 6, 5)), jnp.ones((4, 6, 2))
    return (params, reward.ensemble_apply(params, obs, action),
            reward.mean_reward(params, obs, action))

  params, each, mean = run(jax.random.PRNGKey(0))
  assert len(params) == 4 and reward.ensemble_size(params) == 3
  assert params["dense_0"]["w"].shape == (3, 7, 8)
  assert params["dense_3"]["w"].shape == (3, 8, 1)
  bound = 1 / np.sqrt(7)  # torch.nn.Linear init range
  assert 0.8 * bound < float(np.abs(params["dense_0"]["w"]).max()) <= bound
  assert each.shape == (3, 4, 6)
  assert np.all(np.abs(each) < 1.0)  # tanh output
  np.testing.assert_allclose(mean, each.mean(0), rtol=1e-6)
  # Members are initialised independently, so they disagree.
  assert float(jnp.std(each, axis=0).max()) > 1e-3


def test_member_apply_matches_numpy():
  params = reward.init_ensemble(jax.random.PRNGKey(1), 3, 1, n_members=2,
                                hidden_size=4, depth=2)
  x = np.array([[0.3, -1.0, 2.0, 0.5]], np.float32)
  member = jax.tree.map(lambda p: np.asarray(p[1]), params)
  h = x
  for i in range(3):
    h = h @ member[f"dense_{i}"]["w"] + member[f"dense_{i}"]["b"]
    if i < 2:
      h = np.where(h > 0, h, 0.01 * h)
  expected = np.tanh(h[:, 0])
  got = reward.ensemble_apply(params, jnp.asarray(x[:, :3]),
                              jnp.asarray(x[:, 3:]))[1]
  np.testing.assert_allclose(got, expected, rtol=1e-5)


def test_bradley_terry_loss_hand_computed():
  # Segment sums 1.0 and 3.0: P[σ1 ≻ σ0] = 1 / (1 + e^-2).
  reward0 = jnp.array([[0.5, 0.5]])
  reward1 = jnp.array([[1.0, 2.0]])
  logits = reward.preference_logits(reward0, reward1)
  np.testing.assert_allclose(logits, [[1.0, 3.0]])
  p1 = 1.0 / (1.0 + math.exp(-2.0))
  for label, expected in [(1.0, -math.log(p1)), (0.0, -math.log(1 - p1)),
                          (0.5, -0.5 * (math.log(p1) + math.log(1 - p1)))]:
    loss = reward.bradley_terry_loss(logits, jnp.array([label]))
    np.testing.assert_allclose(loss, [expected], rtol=1e-6)


def test_accuracy_convention():
  logits = jnp.array([[0.0, 1.0], [1.0, 0.0], [0.0, 0.0], [0.0, 1.0]])
  label = jnp.array([1.0, 1.0, 0.0, 0.5])
  # ties predict segment 0; "equal" labels are never counted correct.
  np.testing.assert_array_equal(reward.preference_accuracy(logits, label),
                                [1.0, 0.0, 1.0, 0.0])


def test_learner_state_and_optimizer():
  opt = reward.make_reward_optimizer()

  @jax.jit
  def first_update(key):
    state = reward.init_reward_learner(key, 4, 2, opt, hidden_size=8)
    grads = jax.tree.map(jnp.ones_like, state.params)
    return opt.update(grads, state.opt_state, state.params)[0]

  updates = first_update(jax.random.PRNGKey(0))
  # The first Adam step moves every weight by lr = 3e-4.
  np.testing.assert_allclose(updates["dense_0"]["w"], -3e-4, rtol=1e-3)

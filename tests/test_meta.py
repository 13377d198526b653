"""MRN's meta step: the pseudo-step, finite differences, jit/vmap, contract."""

import functools

import jax
import jax.flatten_util
import jax.numpy as jnp
import numpy as np
import optax
import pytest

import mrn_jax
from mrn_jax import meta
from mrn_jax.rl import networks


def _reward_apply(params, obs, action):
  x = jnp.concatenate([obs, action], -1)
  h = jnp.tanh(x @ params["w1"] + params["b1"])
  return jnp.tanh(h @ params["w2"])[..., 0]


_CRITIC = networks.Critic((5,), num_critics=2)
_critic_apply = _CRITIC.apply


def _problem(dtype=jnp.float32, seed=0):
  k = jax.random.split(jax.random.PRNGKey(seed), 10)
  obs_size, act_size, b, p = 3, 2, 16, 6
  n = lambda key, shape: jax.random.normal(key, shape, dtype)
  reward_params = {"w1": n(k[0], (5, 4)), "b1": n(k[1], (4,)),
                   "w2": n(k[2], (4, 1))}
  critic_params = _CRITIC.init(k[3], jnp.zeros((1, obs_size)),
                               jnp.zeros((1, act_size)))
  critic_params = jax.tree.map(lambda x: x.astype(dtype), critic_params)
  batch = meta.MetaBatch(n(k[4], (b, obs_size)), n(k[5], (b, act_size)),
                         n(k[6], (b,)))
  prefs = meta.PreferenceBatch(
      n(k[7], (p, obs_size)), n(k[8], (p, act_size)), n(k[9], (p, obs_size)),
      n(k[4], (p, act_size)), jnp.array([0, 1, 0.5, 1, 0, 1], dtype))
  return reward_params, critic_params, batch, prefs


KW = dict(reward_apply=_reward_apply, critic_apply=_critic_apply)


def test_public_api_exports():
  assert mrn_jax.meta_update is meta.meta_update
  assert mrn_jax.meta_loss is meta.meta_loss
  assert mrn_jax.MetaBatch is meta.MetaBatch
  assert mrn_jax.PreferenceBatch is meta.PreferenceBatch


def test_pseudo_step_is_one_hand_written_sgd_step():
  reward_params, critic_params, batch, _ = _problem()
  lr = 0.05
  pseudo = meta.pseudo_critic_params(reward_params, critic_params, batch,
                                     inner_lr=lr, **KW)

  def hand_loss(theta):
    q = _critic_apply(theta, batch.obs, batch.action)  # (2, B)
    y = _reward_apply(reward_params, batch.obs, batch.action) + batch.bootstrap
    return jnp.mean((q[0] - y) ** 2) + jnp.mean((q[1] - y) ** 2)

  grads = jax.grad(hand_loss)(critic_params)
  for p, g, new in zip(jax.tree.leaves(critic_params), jax.tree.leaves(grads),
                       jax.tree.leaves(pseudo)):
    np.testing.assert_allclose(new, p - lr * g, rtol=1e-5, atol=1e-6)


def test_outer_loss_matches_hand_cross_entropy():
  _, critic_params, _, prefs = _problem()
  got = meta.preference_loss(critic_params, prefs, critic_apply=_critic_apply)
  q0 = np.asarray(_critic_apply(critic_params, prefs.obs0, prefs.action0))
  q1 = np.asarray(_critic_apply(critic_params, prefs.obs1, prefs.action1))
  y = np.asarray(prefs.label)
  p1 = np.exp(q1) / (np.exp(q0) + np.exp(q1))
  expected = sum(np.mean(-(1 - y[None]) * np.log(1 - p1) - y[None] * np.log(p1),
                         axis=-1))
  np.testing.assert_allclose(got, expected, rtol=1e-5)


def test_meta_gradient_matches_central_finite_differences():
  with jax.enable_x64(True):
    reward_params, critic_params, batch, prefs = _problem(jnp.float64)
    loss = jax.jit(functools.partial(
        meta.meta_loss, critic_params=critic_params, batch=batch, prefs=prefs,
        inner_lr=0.1, outer_weight=0.1, **KW))
    grads = jax.grad(loss)(reward_params)
    flat, unravel = jax.flatten_util.ravel_pytree(reward_params)
    eps = 1e-6
    numeric = np.zeros(flat.shape[0])
    for i in range(flat.shape[0]):
      e = jnp.zeros_like(flat).at[i].set(eps)
      numeric[i] = (loss(unravel(flat + e)) - loss(unravel(flat - e))) / (2 * eps)
    analytic = np.asarray(jax.flatten_util.ravel_pytree(grads)[0])
    assert np.linalg.norm(analytic) > 1e-6  # the meta-gradient is not zero
    rel = np.linalg.norm(analytic - numeric) / np.linalg.norm(numeric)
    assert rel < 1e-3, rel


def test_zero_outer_weight_leaves_reward_unchanged():
  reward_params, critic_params, batch, prefs = _problem()
  opt = optax.adam(3e-4)
  new, _, metrics = meta.meta_update(
      reward_params, opt.init(reward_params), critic_params, batch, prefs,
      reward_optimizer=opt, inner_lr=0.1, outer_weight=0.0, **KW)
  for a, b in zip(jax.tree.leaves(new), jax.tree.leaves(reward_params)):
    np.testing.assert_array_equal(a, b)
  assert float(metrics["meta/outer_loss"]) == 0.0


def test_meta_update_lowers_the_outer_loss_and_jits_and_vmaps():
  reward_params, critic_params, batch, prefs = _problem()
  opt = optax.sgd(0.5)
  step = jax.jit(functools.partial(meta.meta_update, reward_optimizer=opt,
                                   inner_lr=0.1, **KW))
  new, _, m0 = step(reward_params, opt.init(reward_params), critic_params,
                    batch, prefs)
  after = meta.meta_loss(new, critic_params, batch, prefs, inner_lr=0.1, **KW)
  assert float(after) < float(m0["meta/outer_loss"])
  # vmap over a batch of 3 reward parameter sets.
  stacked = jax.tree.map(lambda *xs: jnp.stack(xs), *[
      _problem(seed=s)[0] for s in range(3)])
  vstep = jax.vmap(step, in_axes=(0, 0, None, None, None))
  out, _, metrics = vstep(stacked, jax.vmap(opt.init)(stacked), critic_params,
                          batch, prefs)
  assert metrics["meta/outer_loss"].shape == (3,)
  single, _, _ = step(jax.tree.map(lambda x: x[1], stacked),
                      opt.init(jax.tree.map(lambda x: x[1], stacked)),
                      critic_params, batch, prefs)
  for a, b in zip(jax.tree.leaves(out), jax.tree.leaves(single)):
    np.testing.assert_allclose(a[1], b, rtol=1e-5, atol=1e-6)


def test_docstring_example_runs():
  src = meta.__doc__.split("Example (runs as is)::")[1]
  code = "\n".join(line[4:] for line in src.splitlines())
  namespace = {}
  exec(code, namespace)  # pylint: disable=exec-used
  assert np.isfinite(float(namespace["metrics"]["meta/outer_loss"]))


def test_check_labels_rejects_labels_outside_unit_interval():
  meta.check_labels(jnp.array([0.0, 0.5, 1.0]))
  with pytest.raises(ValueError, match=r"label\[1\] = 1.5"):
    meta.check_labels([0.0, 1.5, 1.0])
  with pytest.raises(ValueError, match="1 of 2"):
    meta.check_labels([float("nan"), 0.0])


def test_pair_weights_drop_padding_from_the_outer_loss():
  reward_params, critic_params, batch, prefs = _problem()
  kw = dict(KW, inner_lr=0.05)
  # Padding: the last two pairs repeat the first (as an under-filled recent
  # batch would); weight 0 must give exactly the loss of the first four.
  padded = meta.PreferenceBatch(
      *[jnp.concatenate([x[:4], x[:2]]) for x in prefs[:5]],
      jnp.array([1, 1, 1, 1, 0, 0], jnp.float32))
  first_four = meta.PreferenceBatch(*[x[:4] for x in prefs[:5]])
  loss = meta.meta_loss(reward_params, critic_params, batch, padded, **kw)
  expected = meta.meta_loss(reward_params, critic_params, batch, first_four,
                            **kw)
  np.testing.assert_allclose(loss, expected, rtol=1e-6)
  unweighted = meta.meta_loss(reward_params, critic_params, batch,
                              padded._replace(weight=None), **kw)
  assert abs(float(unweighted) - float(expected)) > 1e-4
  # All-ones weights are the plain mean.
  ones = prefs._replace(weight=jnp.ones(6))
  np.testing.assert_allclose(
      meta.meta_loss(reward_params, critic_params, batch, ones, **kw),
      meta.meta_loss(reward_params, critic_params, batch, prefs, **kw),
      rtol=1e-6)

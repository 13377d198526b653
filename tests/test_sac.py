"""SAC: losses against hand computation, probe problems, determinism."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mrn_jax.rl import networks, sac as sac_lib

import conftest

# Module-scoped fixtures: keep this file on one xdist worker.
pytestmark = pytest.mark.xdist_group("sac")


def _np_mlp(params, x):
  """Reference ReLU MLP in numpy from a flax param dict (Dense_0, Dense_1...)."""
  layers = sorted(params, key=lambda k: int(k.split("_")[1]))
  for i, name in enumerate(layers):
    x = x @ np.asarray(params[name]["kernel"]) + np.asarray(params[name]["bias"])
    if i < len(layers) - 1:
      x = np.maximum(x, 0.0)
  return x


@pytest.fixture(scope="module")
def tiny():
  agent = sac_lib.make_sac(obs_size=2, action_size=1, hidden_sizes=(3,))
  state = agent.init(jax.random.PRNGKey(0))
  return agent, state


def test_critic_loss_matches_hand_computation(tiny):
  agent, state = tiny
  obs = np.array([[0.5, -1.0], [2.0, 0.25]], np.float32)
  action = np.array([[0.3], [-0.7]], np.float32)
  reward = np.array([1.0, -0.5], np.float32)
  bootstrap = np.array([0.2, 0.0], np.float32)
  heads = state.critic_params["params"]["VmapMLP_0"]
  x = np.concatenate([obs, action], -1)
  expected = 0.0
  for h in range(2):
    head = jax.tree.map(lambda p: np.asarray(p)[h], heads)
    q = _np_mlp(head, x)[:, 0]
    expected += np.mean((q - reward - bootstrap) ** 2)
  got = agent.critic_loss(state.critic_params, obs, action, reward, bootstrap)
  np.testing.assert_allclose(got, expected, rtol=1e-5)


def test_reward_stays_differentiable_in_td_loss(tiny):
  agent, state = tiny
  obs, action = jnp.ones((4, 2)), jnp.zeros((4, 1))
  grad = jax.grad(lambda r: agent.critic_loss(state.critic_params, obs, action,
                                              r, jnp.zeros(4)))(jnp.ones(4))
  q = agent.critic_apply(state.critic_params, obs, action)
  # d/dr Σ_h mean_B (q − r)² = −2/B Σ_h (q − r)
  np.testing.assert_allclose(grad, -2.0 / 4 * (q - 1.0).sum(0), rtol=1e-5)


def test_tanh_gaussian_log_prob_matches_closed_form():
  key = jax.random.PRNGKey(3)
  mean = jnp.array([[0.3, -1.2]])
  log_std = jnp.array([[-0.5, 0.1]])
  action, log_prob = networks.sample_tanh_gaussian(key, mean, log_std)
  noise = np.asarray(jax.random.normal(key, mean.shape))
  u = np.asarray(mean) + np.exp(np.asarray(log_std)) * noise
  std = np.exp(np.asarray(log_std))
  gauss = -0.5 * ((u - np.asarray(mean)) / std) ** 2 - np.log(
      std * np.sqrt(2 * np.pi))
  expected = (gauss - np.log(1 - np.tanh(u) ** 2)).sum()
  np.testing.assert_allclose(action, np.tanh(u), rtol=1e-6)
  np.testing.assert_allclose(log_prob[0], expected, rtol=1e-5)


def test_log_std_bounds():
  actor = networks.Actor((4,), 2, -5.0, 2.0)
  params = actor.init(jax.random.PRNGKey(0), jnp.zeros((1, 3)))
  _, log_std = actor.apply(params, 1e3 * jax.random.normal(
      jax.random.PRNGKey(1), (64, 3)))
  assert float(log_std.min()) >= -5.0 and float(log_std.max()) <= 2.0
  assert float(log_std.max() - log_std.min()) > 1.0  # the bounds are reached


def test_bootstrap_and_alpha_loss(tiny):
  agent, state = tiny
  next_obs = jnp.ones((3, 2))
  zero = agent.bootstrap(state, next_obs, jnp.zeros(3), jax.random.PRNGKey(0))
  np.testing.assert_array_equal(zero, 0.0)  # termination: no bootstrap
  key = jax.random.PRNGKey(1)
  full = agent.bootstrap(state, next_obs, jnp.full(3, 0.99), key)
  a, logp = agent.sample_action(state.actor_params, next_obs, key)
  q = agent.critic_apply(state.target_critic_params, next_obs, a).min(0)
  np.testing.assert_allclose(full, 0.99 * (q - 0.1 * logp), rtol=1e-5)
  log_prob = jnp.array([-1.0, 0.5])
  expected = 0.1 * np.mean(-np.asarray(log_prob) + 1.0)  # target entropy −1
  np.testing.assert_allclose(agent.alpha_loss(jnp.log(0.1), log_prob),
                             expected, rtol=1e-5)


def test_actor_loss_min_over_heads_sends_its_gradient_to_one_head(tiny):
  """The actor's min over Q heads: the value of ``q.min(0)``, its gradient a
  one-hot on the smallest head (the first at a tie), and no ``reduce_min`` in
  the actor's gradient: that primitive's gradient divides by how many heads
  equal the minimum, and in a 2-seed MRN chunk XLA rounded the heads and
  their minimum differently, so the count was 0 and the actor went NaN."""
  q = jnp.array([[1.0, 2.0, 3.0, 5.0], [0.5, 2.0, 4.0, -1.0]])
  np.testing.assert_array_equal(networks.min_over_heads(q), q.min(0))
  grad = jax.grad(lambda q: (networks.min_over_heads(q) * jnp.arange(
      1.0, 5.0)).sum())(q)
  np.testing.assert_array_equal(grad, [[0, 2, 3, 0], [1, 0, 0, 4]])
  agent, state = tiny
  obs = jnp.ones((4, 2))
  jaxpr = jax.make_jaxpr(jax.grad(lambda p: agent.actor_loss(
      p, state.critic_params, state.log_alpha, obs,
      jax.random.PRNGKey(0))[0]))(state.actor_params)
  names = conftest.primitive_names(jaxpr)
  assert "dot_general" in names  # the walk sees the networks
  assert "reduce_min" not in names, sorted(names)


def test_bootstrap_is_zero_not_nan_at_a_nonfinite_terminal_state(tiny):
  agent, state = tiny
  next_obs = jnp.array([[jnp.nan, 0.0], [1.0, 1.0], [jnp.inf, 2.0]])
  discount = jnp.array([0.0, 0.99, 0.0])  # the bad states are terminal
  value = agent.bootstrap(state, next_obs, discount, jax.random.PRNGKey(0))
  assert np.isfinite(value).all()
  np.testing.assert_array_equal(value[jnp.array([0, 2])], 0.0)
  # The finite row: γ·(min_heads Q̄(s′, a′) − α log π(a′|s′)), a′ drawn as
  # the bootstrap draws it (same key, same batch).
  action, log_prob = agent.sample_action(state.actor_params, next_obs,
                                         jax.random.PRNGKey(0))
  q = agent.critic_apply(state.target_critic_params, next_obs[1:2],
                         action[1:2])[:, 0]
  assert q.shape[0] > 1 and float(q.max() - q.min()) > 0  # the min matters
  alpha = float(jnp.exp(state.log_alpha))
  expected = 0.99 * (float(q.min()) - alpha * float(log_prob[1]))
  np.testing.assert_allclose(float(value[1]), expected, rtol=1e-6)
  assert abs(alpha * float(log_prob[1])) > 1e-3  # the entropy term matters


def _probe_batch(key, n=256):
  """One-step probe: reward −(a − 0.5)², every transition terminal."""
  obs = jnp.ones((n, 2))
  action = jax.random.uniform(key, (n, 1), minval=-1.0, maxval=1.0)
  return sac_lib.Transition(obs, action, obs, -(action[:, 0] - 0.5) ** 2,
                            jnp.zeros(n))


@functools.lru_cache(maxsize=None)
def _probe_run(seed: int, num_updates: int):
  agent = sac_lib.make_sac(obs_size=2, action_size=1, hidden_sizes=(32, 32),
                           actor_lr=3e-3, critic_lr=3e-3, init_temperature=0.01,
                           alpha_lr=0.0)

  @jax.jit
  def run(key):
    state = agent.init(key)

    def step(state, k):
      bk, uk = jax.random.split(k)
      return agent.update(state, _probe_batch(bk), uk)

    state, metrics = jax.lax.scan(step, state,
                                  jax.random.split(key, num_updates))
    return state, metrics

  return agent, run(jax.random.PRNGKey(seed))


def test_probe_q_value_and_policy_are_learned():
  agent, (state, _) = _probe_run(0, 1500)
  actions = jnp.linspace(-1, 1, 9)[:, None]
  q = agent.critic_apply(state.critic_params, jnp.ones((9, 2)), actions)
  expected = np.broadcast_to(-(actions[:, 0] - 0.5) ** 2, q.shape)
  np.testing.assert_allclose(q, expected, atol=0.08)
  best = agent.deterministic_action(state.actor_params, jnp.ones((1, 2)))
  assert abs(float(best[0, 0]) - 0.5) < 0.15


def test_same_seed_same_parameters():
  _, (a, _) = _probe_run(0, 1500)
  _, (b, _) = _probe_run.__wrapped__(0, 1500)  # rebuilt and recompiled
  _, (c, _) = _probe_run(1, 1500)
  for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)):
    np.testing.assert_array_equal(x, y)
  assert not np.allclose(a.critic_params["params"]["VmapMLP_0"]["Dense_0"]
                         ["kernel"], c.critic_params["params"]["VmapMLP_0"]
                         ["Dense_0"]["kernel"])


def test_target_update_period(tiny):
  agent, state = tiny
  batch = _probe_batch(jax.random.PRNGKey(0), 8)
  s1, _ = agent.update(state, batch, jax.random.PRNGKey(1))
  # After the 1st update (period 2) the target is unchanged...
  for x, y in zip(jax.tree.leaves(s1.target_critic_params),
                  jax.tree.leaves(state.target_critic_params)):
    np.testing.assert_array_equal(x, y)
  s2, _ = agent.update(s1, batch, jax.random.PRNGKey(2))
  # ...and after the 2nd it moved by tau towards the critic.
  t, p = (jax.tree.leaves(s2.target_critic_params)[0],
          jax.tree.leaves(s2.critic_params)[0])
  t0 = jax.tree.leaves(s1.target_critic_params)[0]
  np.testing.assert_allclose(t, 0.995 * t0 + 0.005 * p, rtol=1e-5, atol=1e-7)


def test_bf16_matmuls_round_inputs_and_weights_and_accumulate_in_f32():
  layer = networks.dense(3, networks._ORTHOGONAL, jnp.bfloat16)
  x = jnp.array([[1.0 + 2.0**-10, -2.0, 0.5]])  # 1 + 2⁻¹⁰ rounds to 1 in bf16
  params = layer.init(jax.random.PRNGKey(0), x)
  kernel = np.asarray(params["params"]["kernel"])
  assert params["params"]["kernel"].dtype == jnp.float32  # stored in f32
  out = layer.apply(params, x)
  assert out.dtype == jnp.float32
  rounded = lambda a: np.asarray(jnp.asarray(a).astype(jnp.bfloat16),
                                 np.float32)
  np.testing.assert_allclose(out, rounded(x) @ rounded(kernel), rtol=1e-6)
  assert not np.allclose(out, np.asarray(x) @ kernel, rtol=1e-6, atol=0)


def test_bf16_critic_is_the_f32_critic_within_bf16_rounding():
  f32 = sac_lib.make_sac(obs_size=4, action_size=2, hidden_sizes=(64, 64))
  bf16 = sac_lib.make_sac(obs_size=4, action_size=2, hidden_sizes=(64, 64),
                          matmul_dtype="bfloat16")
  state = f32.init(jax.random.PRNGKey(0))  # same params for both
  obs = jax.random.normal(jax.random.PRNGKey(1), (128, 4))
  action = jax.random.uniform(jax.random.PRNGKey(2), (128, 2), minval=-1)
  q32 = f32.critic_apply(state.critic_params, obs, action)
  q16 = bf16.critic_apply(state.critic_params, obs, action)
  assert q16.dtype == jnp.float32
  error = np.abs(np.asarray(q16 - q32)).max() / np.abs(np.asarray(q32)).max()
  assert 0 < error < 0.02


def _dot_dtypes(fn, *args):
  """(lhs dtype, rhs dtype) of every dot_general in ``fn``'s jaxpr."""
  return [tuple(v.aval.dtype.name for v in eqn.invars)
          for eqn in conftest.equations(jax.make_jaxpr(fn)(*args))
          if eqn.primitive.name == "dot_general"]


def test_bf16_dense_backward_input_gradient_in_bf16_weight_gradient_in_f32():
  layer = networks.dense(3, networks._ORTHOGONAL, jnp.bfloat16)
  x = jnp.array([[1.0 + 2.0**-10, -2.0, 0.5], [0.25, 1.0, -1.0]])
  params = layer.init(jax.random.PRNGKey(0), x)
  kernel = np.asarray(params["params"]["kernel"])
  cotangent = jnp.array([[1.0 + 2.0**-9, 3.0, -1.0], [0.5, -0.75, 2.0]])
  loss = lambda p, x: (layer.apply(p, x) * cotangent).sum()
  grads, dx = jax.grad(loss, argnums=(0, 1))(params, x)
  rounded = lambda a: np.asarray(jnp.asarray(a).astype(jnp.bfloat16),
                                 np.float32)
  # dx = round(g)·round(W)ᵀ; dW = xᵀ·g in f32; db = Σ g.
  np.testing.assert_allclose(dx, rounded(cotangent) @ rounded(kernel).T,
                             rtol=1e-6)
  assert not np.allclose(dx, np.asarray(cotangent) @ kernel.T, rtol=1e-6,
                         atol=0)
  np.testing.assert_allclose(grads["params"]["kernel"],
                             np.asarray(x).T @ np.asarray(cotangent), rtol=1e-6)
  np.testing.assert_allclose(grads["params"]["bias"], cotangent.sum(0),
                             rtol=1e-6)
  assert grads["params"]["kernel"].dtype == jnp.float32
  # The forward and the input-gradient dots read bf16; the weight gradient f32.
  assert sorted(_dot_dtypes(jax.grad(loss, argnums=(0, 1)), params, x)) == [
      ("bfloat16", "bfloat16"), ("bfloat16", "bfloat16"),
      ("float32", "float32")]


def test_bf16_meta_update_matches_f32_meta_gradient():
  """MRN's second-order meta-gradient runs through the bf16 critic's custom
  backward and stays close to the f32 one."""
  from mrn_jax import meta, reward

  def metrics(matmul_dtype):
    agent = sac_lib.make_sac(6, 2, hidden_sizes=(64, 64),
                             matmul_dtype=matmul_dtype)
    state = agent.init(jax.random.PRNGKey(0))
    k = jax.random.split(jax.random.PRNGKey(1), 4)
    b = 64
    batch = sac_lib.Transition(
        jax.random.normal(k[0], (b, 6)),
        jax.random.uniform(k[1], (b, 2), minval=-1, maxval=1),
        jax.random.normal(k[2], (b, 6)), jax.random.normal(k[3], (b,)),
        jnp.full((b,), 0.99))
    learner = reward.init_reward_learner(jax.random.PRNGKey(2), 6, 2,
                                         reward.make_reward_optimizer())
    prefs = meta.PreferenceBatch(batch.obs[:10], batch.action[:10],
                                 batch.next_obs[:10], batch.action[10:20],
                                 jnp.ones(10))
    boot = agent.bootstrap(state, batch.next_obs, batch.discount,
                           jax.random.PRNGKey(3))
    step = jax.jit(lambda rp, ro, cp: meta.meta_update(
        rp, ro, cp, meta.MetaBatch(batch.obs, batch.action, boot), prefs,
        reward_apply=reward.mean_reward, critic_apply=agent.critic_apply,
        reward_optimizer=reward.make_reward_optimizer(3e-4), inner_lr=5e-4))
    return step(learner.params, learner.opt_state, state.critic_params)[2]

  f32, bf16 = metrics("float32"), metrics("bfloat16")
  np.testing.assert_allclose(bf16["meta/grad_norm"], f32["meta/grad_norm"],
                             rtol=0.05)
  np.testing.assert_allclose(bf16["meta/outer_loss"], f32["meta/outer_loss"],
                             rtol=0.01)


def test_auto_matmul_dtype_is_bf16_only_on_a_cpu_with_native_bf16(
    monkeypatch):
  for backend, native, expected in (("cpu", True, jnp.bfloat16),
                                    ("cpu", False, None), ("gpu", True, None)):
    monkeypatch.setattr(networks.jax, "default_backend", lambda b=backend: b)
    monkeypatch.setattr(networks, "cpu_has_native_bf16", lambda n=native: n)
    assert networks.resolve_matmul_dtype("auto") == expected
  assert networks.resolve_matmul_dtype("float32") is None
  assert networks.resolve_matmul_dtype("bfloat16") == jnp.bfloat16
  with pytest.raises(ValueError, match="unknown matmul dtype 'float16'"):
    networks.resolve_matmul_dtype("float16")

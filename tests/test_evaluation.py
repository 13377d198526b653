"""The Q-function error of evaluation (the paper's Table 1)."""

import jax
import jax.numpy as jnp
import numpy as np

from mrn_jax import envs, evaluation
from mrn_jax.envs import probe


def test_q_errors_hand_computed():
  # One episode, γ = 0.5, rewards 1, 2, 4: G = 3, 4, 4 (G₂ = 4, G₁ = 2 + 2,
  # G₀ = 1 + 2). Q = 2G − 5 is affine in G: normalized error 0, MSE (4+1+1)/3.
  out = evaluation.q_errors(jnp.array([[1.0], [3.0], [3.0]]),
                            jnp.array([[1.0], [2.0], [4.0]]),
                            jnp.ones((3, 1)), discount=0.5)
  np.testing.assert_allclose(out["eval/q_mse"], 2.0, rtol=1e-6)
  np.testing.assert_allclose(out["eval/q_mse_normalized"], 0.0, atol=1e-6)
  # A second episode that ends after its first step (reward 5, G = 5, Q = 0):
  # its later steps are masked out of both the return and the mean.
  out = evaluation.q_errors(jnp.array([[1.0, 0.0], [3.0, 9.0], [3.0, 9.0]]),
                            jnp.array([[1.0, 5.0], [2.0, 7.0], [4.0, 7.0]]),
                            jnp.array([[1.0, 1.0], [1.0, 0.0], [1.0, 0.0]]),
                            discount=0.5)
  np.testing.assert_allclose(out["eval/q_mse"], (4 + 1 + 1 + 25) / 4,
                             rtol=1e-6)
  q, g = np.array([1.0, 3, 3, 0]), np.array([3.0, 4, 4, 5])
  np.testing.assert_allclose(out["eval/q_mse_normalized"],
                             1 - np.corrcoef(q, g)[0, 1] ** 2, rtol=1e-5)


def test_evaluator_q_errors_against_a_numpy_rollout():
  length, episodes, discount = 15, 3, 0.9
  env = envs.make("point_probe", num_envs=episodes, auto_reset=False,
                  episode_length=length)
  key = jax.random.PRNGKey(5)
  x = np.asarray(env.reset(key).obs)
  policy = lambda params, obs: -0.5 * obs / probe.STEP_SIZE
  q_value = lambda params, obs, action: params * jnp.linalg.norm(obs, axis=-1)
  evaluate = jax.jit(evaluation.make_evaluator(env, policy, length, q_value,
                                               discount))
  metrics = evaluate(None, key, jnp.float32(-3.0))
  qs, rewards = [], []
  for _ in range(length):
    qs.append(-3.0 * np.linalg.norm(x, axis=-1))
    x = x + probe.STEP_SIZE * np.clip(np.asarray(policy(None, x)), -1, 1)
    rewards.append(-np.linalg.norm(x, axis=-1))
  returns, later = [], np.zeros(episodes)
  for r in reversed(rewards):
    later = r + discount * later
    returns.append(later)
  q, g = np.array(qs), np.array(returns[::-1])
  np.testing.assert_allclose(metrics["eval/q_mse"], ((q - g) ** 2).mean(),
                             rtol=1e-4)
  np.testing.assert_allclose(metrics["eval/q_mse_normalized"],
                             1 - np.corrcoef(q.ravel(), g.ravel())[0, 1] ** 2,
                             rtol=1e-3, atol=1e-6)
  assert "eval/q_mse" not in evaluate(None, key)  # no critic, no Q error

"""Evaluation with the deterministic policy on parallel episodes.

Reports the true episode return and, for tasks that define it, the success
rate (an episode succeeds if any of its steps succeeds, as in the paper).
Given the critic, it also reports the Q-function error of the paper's
Table 1 (:func:`q_errors`).
"""

from __future__ import annotations

from typing import Callable

import jax
import jax.numpy as jnp


def q_errors(q, rewards, alive, discount: float) -> dict:
  """The critic's error against the true discounted return-to-go.

  ``G_t = r_t + γ·G_{t+1}`` within each evaluation episode (the sum stops
  at the episode's end, so the last ~1/(1−γ) steps of a time-limited
  episode read low against a critic that bootstraps through the limit).

  * ``eval/q_mse``: mean of ``(Q(s_t, a_t) − G_t)²`` over the episodes' steps,
    in the true reward's units. For SAC with the true reward this is Table 1's
    "MSE against ground-truth Q-values" as defined.
  * ``eval/q_mse_normalized``: the same after the best affine map of Q onto
    G (least squares), divided by Var(G), i.e. ``1 − corr(Q, G)²``: scale-
    free, so it also means something for a critic trained on the learned
    reward r̂ψ, whose scale is arbitrary. Table 1 compares PbRL critics with
    SAC's at values of 0.03–0.42, which raw MSEs of walker Q-values (of
    order 10–100) cannot be, so the paper must have normalised; it does not
    say how, and this is our scale-free stand-in, not a claim to reproduce
    its numbers.

  Args:
    q: ``(T, E)`` critic values of the steps taken.
    rewards: ``(T, E)`` true rewards.
    alive: ``(T, E)`` 1 where the step belongs to the episode.
    discount: γ.
  """
  def backward(later, step):
    r, a = step
    value = a * (r + discount * later)
    return value, value

  _, returns = jax.lax.scan(backward, jnp.zeros(rewards.shape[1:]),
                            (rewards, alive), reverse=True)
  n = alive.sum()
  mean = lambda x: (alive * x).sum() / n
  q_mean, g_mean = mean(q), mean(returns)
  cov = mean((q - q_mean) * (returns - g_mean))
  var_q, var_g = mean((q - q_mean) ** 2), mean((returns - g_mean) ** 2)
  explained = cov**2 / jnp.maximum(var_q * var_g, 1e-12)
  return {"eval/q_mse": mean((q - returns) ** 2),
          "eval/q_mse_normalized": 1.0 - jnp.clip(explained, 0.0, 1.0)}


def make_evaluator(env, policy: Callable, episode_length: int,
                   q_value: Callable | None = None, discount: float = 0.99):
  """Builds ``evaluate(policy_params, key[, critic_params]) -> metrics``.

  Args:
    env: a batched env from ``envs.make(..., num_envs=E, auto_reset=False)``;
      E is the number of evaluation episodes.
    policy: ``policy(policy_params, obs) -> action`` (deterministic).
    episode_length: steps per episode (the env's time limit).
    q_value: optional ``q_value(critic_params, obs, action) -> (E,)``; with
      it and ``critic_params``, :func:`q_errors` are reported too.
    discount: γ of the return-to-go for :func:`q_errors`.

  Returns:
    A pure function; metrics are ``eval/episode_return`` (mean over
    episodes), ``eval/episode_return_std``, ``eval/success`` where the
    task reports ``metrics["success"]``, and the Q errors.
  """

  def evaluate(policy_params, key, critic_params=None):
    state = env.reset(key)
    has_success = "success" in state.metrics
    score_q = q_value is not None and critic_params is not None

    def step(carry, _):
      state, ret, alive, success = carry
      action = policy(policy_params, state.obs)
      q = q_value(critic_params, state.obs, action) if score_q else ()
      state = env.step(state, action)
      ret = ret + alive * state.reward
      if has_success:
        success = jnp.maximum(success, alive * state.metrics["success"])
      trace = (q, state.reward, alive) if score_q else ()
      alive = alive * (1.0 - state.done)
      return (state, ret, alive, success), trace

    zeros = jnp.zeros(state.reward.shape)
    carry = (state, zeros, jnp.ones_like(zeros), zeros)
    (_, ret, _, success), trace = jax.lax.scan(step, carry, None,
                                               length=episode_length)
    metrics = {"eval/episode_return": ret.mean(),
               "eval/episode_return_std": ret.std()}
    if has_success:
      metrics["eval/success"] = success.mean()
    if score_q:
      metrics.update(q_errors(*trace, discount))
    return metrics

  return evaluate

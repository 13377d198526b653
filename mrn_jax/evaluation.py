"""Evaluation with the deterministic policy on parallel episodes.

Reports the true episode return and, for tasks that define it, the success
rate (an episode succeeds if any of its steps succeeds, as in the paper).
"""

from __future__ import annotations

from typing import Callable

import jax
import jax.numpy as jnp


def make_evaluator(env, policy: Callable, episode_length: int):
  """Builds ``evaluate(policy_params, key) -> metrics`` for a batched env.

  Args:
    env: a batched env from ``envs.make(..., num_envs=E, auto_reset=False)``;
      E is the number of evaluation episodes.
    policy: ``policy(policy_params, obs) -> action`` (deterministic).
    episode_length: steps per episode (the env's time limit).

  Returns:
    A pure function; metrics are ``eval/episode_return`` (mean over
    episodes), ``eval/episode_return_std`` and ``eval/success`` where the
    task reports ``metrics["success"]``.
  """

  def evaluate(policy_params, key):
    state = env.reset(key)
    has_success = "success" in state.metrics

    def step(carry, _):
      state, ret, alive, success = carry
      state = env.step(state, policy(policy_params, state.obs))
      ret = ret + alive * state.reward
      if has_success:
        success = jnp.maximum(success, alive * state.metrics["success"])
      alive = alive * (1.0 - state.done)
      return (state, ret, alive, success), None

    zeros = jnp.zeros(state.reward.shape)
    carry = (state, zeros, jnp.ones_like(zeros), zeros)
    (_, ret, _, success), _ = jax.lax.scan(step, carry, None,
                                           length=episode_length)
    metrics = {"eval/episode_return": ret.mean(),
               "eval/episode_return_std": ret.std()}
    if has_success:
      metrics["eval/success"] = success.mean()
    return metrics

  return evaluate

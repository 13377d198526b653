"""What a PPO rollout records, the reward it learns from, and the episode
bookkeeping of the training envs."""

from __future__ import annotations

from typing import NamedTuple

import jax

from mrn_jax import reward


class Transition(NamedTuple):
  """One vectorised env step of a rollout (raw observations).

  Attributes:
    obs: (E, obs_size) the observations acted on.
    action: (E, action_size) the sampled actions, before clipping.
    log_prob: (E,) their log-probability under the behaviour policy.
    reward: (E,) the reward learned from (``reward_fn``'s).
    termination: (E,) 1 where the step reached a terminal state.
    truncation: (E,) 1 where the episode hit its time limit.
    next_obs: (E, obs_size) the step's own next observation (before any
      auto-reset: ``info["terminal_obs"]``).
  """

  obs: jax.Array
  action: jax.Array
  log_prob: jax.Array
  reward: jax.Array
  termination: jax.Array
  truncation: jax.Array
  next_obs: jax.Array


def true_reward(ts, obs, action, next_state):
  """The env's true reward of the step (PPO's reward)."""
  del ts, obs, action
  return next_state.reward


def learned_reward(ts, obs, action, next_state):
  """PrefPPO's reward: the reward ensemble's mean r̂ψ(s, a)
  of the raw observation and the executed (clipped) action, as B-Pref's
  ``r_hat_batch`` on each step's (obs, clipped action). In the unsupervised
  phase :class:`mrn_jax.ppo.prefppo.PrefPPOPhases` replaces it with the
  state-entropy reward."""
  del next_state
  return reward.mean_reward(ts.pbrl.reward.params, obs, action)


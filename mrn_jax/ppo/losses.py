"""PPO's pure loss functions: GAE, the clipped surrogate, value loss,
Gaussian log-probabilities and entropy.

Time axis first: rollout arrays are ``(T, ...)`` with any batch shape after
it. Episode ends follow :class:`mrn_jax.envs.wrappers.EpisodeWrapper`:
``terminations`` (true terminal states, no bootstrap) and ``truncations``
(time limits: bootstrap from the value of the episode's last observation).
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp


def gae(rewards, values, bootstrap_value, terminations, truncations,
        truncation_values, *, lam: float, gamma: float):
  """Generalised advantage estimates and value targets (λ-returns).

  With ``d_t = max(term_t, trunc_t)`` (the episode ended at step t) and the
  value of the next state of the *same* episode

      v′_t = truncation_values_t                 if trunc_t,
             values_{t+1} (bootstrap_value at t = T−1)  otherwise,

  the TD errors and advantages are

      δ_t = r_t + γ·(1 − term_t)·v′_t − values_t,
      A_t = δ_t + γ·λ·(1 − d_t)·A_{t+1},   A_T = 0,

  and the value targets ``A_t + values_t``. A time limit therefore
  bootstraps (from the value of the observation the episode ended on) and
  cuts the λ-chain, like a termination, since ``values_{t+1}`` then belongs
  to the next episode. (brax instead masks truncated steps out of the loss;
  with ``info["terminal_obs"]`` at hand we can bootstrap them.)

  Args:
    rewards: (T, ...) rewards r_t of the transitions.
    values: (T, ...) V(s_t).
    bootstrap_value: (...) V(s_T), the state after the last step.
    terminations: (T, ...) 1 where s_{t+1} is terminal.
    truncations: (T, ...) 1 where the episode hit its time limit at step t.
    truncation_values: (T, ...) V of the episode's last observation at the
      truncated steps (read only where ``truncations`` is 1).
    lam: GAE λ.
    gamma: discount γ.

  Returns:
    ``(advantages, value_targets)``, both (T, ...), without gradient.
  """
  next_values = jnp.concatenate([values[1:], bootstrap_value[None]], axis=0)
  next_values = jnp.where(truncations > 0, truncation_values, next_values)
  deltas = rewards + gamma * (1.0 - terminations) * next_values - values
  continues = 1.0 - jnp.maximum(terminations, truncations)

  def backward(later, step):
    delta, cont = step
    advantage = delta + gamma * lam * cont * later
    return advantage, advantage

  _, advantages = jax.lax.scan(backward, jnp.zeros_like(bootstrap_value),
                               (deltas, continues), reverse=True)
  return (jax.lax.stop_gradient(advantages),
          jax.lax.stop_gradient(advantages + values))


def clipped_surrogate_loss(log_prob_new, log_prob_old, advantages,
                           clip: float):
  """PPO's clipped policy loss (to minimise).

  With the ratio ρ = exp(log π_new − log π_old):
  ``L = −mean(min(ρ·A, clip(ρ, 1 − ε, 1 + ε)·A))``, ε = ``clip``.
  """
  ratio = jnp.exp(log_prob_new - log_prob_old)
  clipped = jnp.clip(ratio, 1.0 - clip, 1.0 + clip)
  return -jnp.minimum(ratio * advantages, clipped * advantages).mean()


def value_loss(values, targets):
  """``mean((V(s) − target)²)`` (SB3's unclipped value loss, no ½)."""
  return jnp.mean((values - targets) ** 2)


def gaussian_log_prob(mean, log_std, action):
  """log N(action; mean, diag(σ²)) summed over the last axis:
  ``Σ_i −½((a_i − μ_i)/σ_i)² − log σ_i − ½ log 2π``."""
  z = (action - mean) * jnp.exp(-log_std)
  return (-0.5 * z**2 - log_std - 0.5 * math.log(2.0 * math.pi)).sum(-1)


def gaussian_entropy(log_std):
  """Entropy of a diagonal Gaussian: ``Σ_i ½ + ½ log 2π + log σ_i``."""
  return (0.5 + 0.5 * math.log(2.0 * math.pi) + log_std).sum(-1)


def approx_kl(log_prob_new, log_prob_old):
  """KL(π_old ‖ π_new) estimated on π_old's samples, ``mean(ρ − 1 − log ρ)``
  (non-negative, lower variance than ``mean(−log ρ)``)."""
  log_ratio = log_prob_new - log_prob_old
  return jnp.mean(jnp.expm1(log_ratio) - log_ratio)


def clip_fraction(log_prob_new, log_prob_old, clip: float):
  """Fraction of samples whose ratio left [1 − ε, 1 + ε]."""
  ratio = jnp.exp(log_prob_new - log_prob_old)
  return jnp.mean((jnp.abs(ratio - 1.0) > clip).astype(jnp.float32))


def explained_variance(predictions, targets):
  """``1 − Var(targets − predictions) / Var(targets)`` (1 is perfect)."""
  return 1.0 - jnp.var(targets - predictions) / jnp.maximum(
      jnp.var(targets), 1e-8)

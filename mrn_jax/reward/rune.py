"""RUNE's exploration bonus: β_t · ensemble std of r̂.

The std is the population one (ddof 0).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from mrn_jax.reward import model


def rune_beta(step, beta0: float = 0.05, decay: float = 1e-5) -> jax.Array:
  """β_t = β_0 (1 − ρ)^t, as β_0 exp(t log1p(−ρ)) (accurate in float32)."""
  step = jnp.asarray(step, jnp.float32)
  return beta0 * jnp.exp(step * jnp.log1p(-jnp.float32(decay)))


def rune_reward(params: dict, obs: jax.Array, action: jax.Array, step, *,
                beta0: float = 0.05, decay: float = 1e-5) -> jax.Array:
  """Learned reward plus the bonus: mean r̂ + β_t · std r̂, (...)."""
  each = model.ensemble_apply(params, obs, action)
  return jnp.mean(each, 0) + rune_beta(step, beta0, decay) * jnp.std(each, 0)

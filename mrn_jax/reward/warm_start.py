"""RIME's warm start: the reward ensemble regressed on the intrinsic reward.

During the unsupervised phase each member is fitted to a target per state
(RIME: the normalised state entropy, :func:`mrn_jax.pebble.warm_start_target`)
with the squared error, so the first preference session starts from a reward
that already ranks states like the exploration bonus did.
"""

from __future__ import annotations

from typing import Callable

import jax
import jax.numpy as jnp
import optax

from mrn_jax import gradients
from mrn_jax.reward import model


def warm_start_loss(params: dict, obs: jax.Array, action: jax.Array,
                    target: jax.Array) -> jax.Array:
  """Σ over members of mean_B (r̂_m(s, a) − target)²; obs (B, d), target (B,)."""
  each = model.ensemble_apply(params, obs, action)  # (M, B)
  return jnp.sum(jnp.mean((each - target) ** 2, axis=-1))


def make_warm_start_update(optimizer: optax.GradientTransformation
                           ) -> Callable:
  """``update(state, obs, action, target) -> (state, loss)``: one step of the
  reward optimizer (at its full learning rate) on :func:`warm_start_loss`."""
  update = gradients.gradient_update(warm_start_loss, optimizer)

  def warm_start(state: model.RewardLearnerState, obs, action, target):
    loss, params, opt_state, _ = update(state.params, state.opt_state, obs,
                                        action, target)
    return state.replace(params=params, opt_state=opt_state), loss

  return warm_start

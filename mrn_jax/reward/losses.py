"""Bradley–Terry preference loss on summed segment rewards (eq. 1–2)."""

from __future__ import annotations

import jax
import jax.numpy as jnp


def preference_logits(reward0: jax.Array, reward1: jax.Array) -> jax.Array:
  """Logits [Σ_t r̂(σ0), Σ_t r̂(σ1)] of eq. 1.

  Args:
    reward0, reward1: (..., H) per-step predicted rewards of the two segments.

  Returns:
    (..., 2) logits; softmax(logits)[..., 1] = P[σ1 ≻ σ0].
  """
  return jnp.stack([reward0.sum(-1), reward1.sum(-1)], axis=-1)


def bradley_terry_loss(logits: jax.Array, label: jax.Array) -> jax.Array:
  """Per-pair cross-entropy of eq. 2 against a soft label.

  loss = −[(1 − y) log softmax(logits)_0 + y log softmax(logits)_1], where y is
  the probability that segment 1 is preferred (1, 0, or 0.5 for "equal").

  Args:
    logits: (..., 2).
    label: (...).

  Returns:
    (...) losses (not averaged).
  """
  log_p = jax.nn.log_softmax(logits, axis=-1)
  return -((1.0 - label) * log_p[..., 0] + label * log_p[..., 1])


def preference_accuracy(logits: jax.Array, label: jax.Array) -> jax.Array:
  """1.0 where the predicted winner is the labelled one, per pair.

  The prediction is segment 1 iff its logit is strictly larger (argmax with
  ties to 0, as ``torch.max``). As in B-Pref's ``train_soft_reward``, a pair
  labelled 0.5 ("equal") never counts as correct.
  """
  predicted = (logits[..., 1] > logits[..., 0]).astype(jnp.float32)
  return (predicted == label).astype(jnp.float32)

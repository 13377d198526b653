"""QPA's hybrid experience replay: SAC batches that mix in recent data.

A hybrid batch of B transitions holds ``B − round_down(ω·B)`` drawn
uniformly from the whole replay buffer and ``round_down(ω·B)`` drawn
uniformly from its ``window`` most recent transitions (QPA: the last N
episodes' worth, N × episode length, the same near-on-policy data its
queries come from). All on the fixed-capacity ring of :mod:`mrn_jax.replay`,
jittable; ``active`` (traced) false makes it a plain uniform batch.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from mrn_jax import replay
from mrn_jax.rl.sac import Transition


def num_recent(batch_size: int, recent_fraction: float) -> int:
  """The recent transitions of a hybrid batch: ``int(ω · batch_size)``."""
  return int(recent_fraction * batch_size)


def recent_window(buffer: replay.ReplayBuffer, window: int
                  ) -> tuple[jax.Array, jax.Array]:
  """The ring indices of the ``window`` latest transitions, newest first,
  and which of them are stored (the first ``min(window, size)``)."""
  age = jnp.arange(window)
  idx = (buffer.position - 1 - age) % buffer.capacity
  return idx, age < jnp.minimum(buffer.size, window)


def sample_recent_indices(buffer: replay.ReplayBuffer, key: jax.Array, n: int,
                          window: int) -> jax.Array:
  """``n`` uniform indices among the ``min(window, size)`` latest
  transitions (with replacement; wraps round the ring)."""
  eligible = jnp.maximum(jnp.minimum(buffer.size, window), 1)
  age = jax.random.randint(key, (n,), 0, eligible)
  return (buffer.position - 1 - age) % buffer.capacity


def hybrid_indices(buffer: replay.ReplayBuffer, key: jax.Array,
                   batch_size: int, recent_fraction: float, window: int,
                   active=True) -> jax.Array:
  """(batch_size,) indices: the uniform part first, then the recent part
  (:func:`num_recent` of them; uniform too where ``active`` is false)."""
  k = num_recent(batch_size, recent_fraction)
  uniform_key, recent_key = jax.random.split(key)
  idx = replay.sample_indices(buffer, uniform_key, batch_size)
  recent = sample_recent_indices(buffer, recent_key, k, window)
  return idx.at[batch_size - k:].set(
      jnp.where(active, recent, idx[batch_size - k:]))


def sample(buffer: replay.ReplayBuffer, key: jax.Array, batch_size: int,
           discount: float, recent_fraction: float, window: int,
           active=True) -> Transition:
  """A hybrid batch of transitions (:func:`hybrid_indices`)."""
  return replay.gather(buffer, hybrid_indices(
      buffer, key, batch_size, recent_fraction, window, active), discount)

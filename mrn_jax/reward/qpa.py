"""QPA's policy-aligned queries: pairs drawn from the latest episodes only.

QPA (Hu et al., ICLR 2024) draws both segments of every query from the
``num_recent`` most recent episodes the current policy collected, uniformly
(episode, then a random window in it), instead of from the whole episode
store: the labels then describe the behaviour the policy has now. This is
B-Pref's uniform sampling on a store of ``num_recent`` episodes; here the
store keeps its ``reward.num_episodes`` and the window is an argument.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from mrn_jax.reward.episodes import EpisodeStore, SegmentPairs
from mrn_jax.reward.episodes import sample_segment_pairs


def query_window(store: EpisodeStore, num_recent: int
                 ) -> tuple[jax.Array, jax.Array]:
  """The slots queries may come from, newest first, and which exist.

  Args:
    store: the episode store.
    num_recent: N, the episodes of the window (static).

  Returns:
    ``(slots, eligible)``, each (num_recent,): ``slots[i]`` is the ring slot
    of the committed episode ``i`` places before the newest (wrapping round
    the ring), ``eligible[i]`` whether that episode is stored
    (``i < min(num_recent, num_stored)``).
  """
  age = jnp.arange(num_recent)
  slots = (store.write_slot - 1 - age) % store.num_slots
  return slots, age < jnp.minimum(store.num_stored, num_recent)


def sample_policy_aligned_pairs(store: EpisodeStore, key: jax.Array, n: int,
                                segment_length: int,
                                num_recent: int) -> SegmentPairs:
  """``n`` uniform pairs whose segments lie in :func:`query_window`.

  Both segments of a pair are drawn independently (they may share an
  episode), as in QPA's code. Requires ``store.num_stored ≥ 1``.
  """
  return sample_segment_pairs(store, key, n, segment_length, num_recent)

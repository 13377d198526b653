"""Query selection (``feed_type``, REFERENCE §1).

0 uniform: random pairs. 1 disagreement: draw ``num_queries × large_batch``
candidates, keep the ``num_queries`` with the highest ensemble standard
deviation (population std, as numpy in B-Pref) of P[σ1 ≻ σ0]. 2 entropy: the
same candidates, keep the highest entropy of the ensemble-mean P.
(B-Pref's own entropy sampler averages the members' entropies instead; we
follow the reference: entropy of the mean.) The first session of a run should
be uniform; that is the trainer's call.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from mrn_jax.reward import model
from mrn_jax.reward.episodes import EpisodeStore, SegmentPairs
from mrn_jax.reward.episodes import sample_segment_pairs

FEED_TYPES = {0: "uniform", 1: "disagreement", 2: "entropy"}


def validate_feed_type(feed_type) -> int:
  """The feed type as its int code; accepts the code or the name."""
  names = {name: code for code, name in FEED_TYPES.items()}
  if isinstance(feed_type, str) and feed_type in names:
    return names[feed_type]
  if not isinstance(feed_type, bool) and feed_type in FEED_TYPES:
    return int(feed_type)
  valid = ", ".join(f"{code} ({name})" for code, name in FEED_TYPES.items())
  raise ValueError(
      f"unknown feed_type {feed_type!r}; valid feed types: {valid}")


def member_preference_probs(params: dict, pairs: SegmentPairs) -> jax.Array:
  """(n_members, P): each member's P[σ1 ≻ σ0].

  P = softmax([Σ_t r̂(σ0), Σ_t r̂(σ1)])_1 (eq. 1).
  """
  sum0 = model.ensemble_apply(params, pairs.obs0, pairs.action0).sum(-1)
  sum1 = model.ensemble_apply(params, pairs.obs1, pairs.action1).sum(-1)
  return jax.nn.sigmoid(sum1 - sum0)


def disagreement_score(params: dict, pairs: SegmentPairs) -> jax.Array:
  """(P,) ensemble std of P[σ1 ≻ σ0]."""
  return jnp.std(member_preference_probs(params, pairs), axis=0)


def entropy_score(params: dict, pairs: SegmentPairs) -> jax.Array:
  """(P,) binary entropy of the ensemble-mean P[σ1 ≻ σ0]."""
  p = jnp.mean(member_preference_probs(params, pairs), axis=0)
  p = jnp.clip(p, 1e-7, 1.0 - 1e-7)
  return -(p * jnp.log(p) + (1.0 - p) * jnp.log(1.0 - p))


def take_pairs(pairs: SegmentPairs, index: jax.Array) -> SegmentPairs:
  """The pairs at ``index``."""
  return jax.tree.map(lambda x: x[index], pairs)


def select_top(params: dict, candidates: SegmentPairs, num_queries: int,
               feed_type: int) -> SegmentPairs:
  """The ``num_queries`` candidates with the highest score of ``feed_type``."""
  score_fn = {1: disagreement_score, 2: entropy_score}[feed_type]
  _, index = jax.lax.top_k(score_fn(params, candidates), num_queries)
  return take_pairs(candidates, index)


def select_queries(store: EpisodeStore, key: jax.Array, params: dict, *,
                   feed_type: int, num_queries: int, segment_length: int = 50,
                   large_batch: int = 10) -> SegmentPairs:
  """Draws the queries of one feedback session from the episode store.

  Args:
    store: episode store (≥ 1 committed episode).
    key: PRNG key.
    params: reward ensemble parameters (unused for uniform).
    feed_type: 0 uniform, 1 disagreement, 2 entropy (static).
    num_queries: ``reward_batch`` (static).
    segment_length: H (50).
    large_batch: candidate multiplier (10).

  Returns:
    ``num_queries`` segment pairs with their true rewards.
  """
  feed_type = validate_feed_type(feed_type)
  if feed_type == 0:
    return sample_segment_pairs(store, key, num_queries, segment_length)
  candidates = sample_segment_pairs(store, key, num_queries * large_batch,
                                    segment_length)
  return select_top(params, candidates, num_queries, feed_type)

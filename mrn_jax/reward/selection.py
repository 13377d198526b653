"""Query selection (``feed_type``, B-Pref's).

0 uniform: random pairs. 1 disagreement: draw ``num_queries × large_batch``
candidates, keep the ``num_queries`` with the highest ensemble standard
deviation (population std, as numpy in B-Pref) of P[σ1 ≻ σ0]. 2 entropy: the
same candidates, keep the highest entropy of the ensemble-mean P.
(B-Pref's own entropy sampler averages the members' entropies instead; we
follow the reference: entropy of the mean.)

3 k-center, 4 k-center + disagreement, 5 k-center + entropy (B-Pref's
``kcenter_*_sampling``): greedy k-center (:func:`k_center_greedy`) on the
candidates' features, the observations of both segments concatenated (B-Pref
takes ``sa[:, :, :obs_dim]``: states, not actions), against the labelled
pairs' features. 3 runs it on all ``num_queries × large_batch`` candidates;
4 and 5 on the half with the highest disagreement or entropy.

The first session of a run should be uniform; that is the trainer's call.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from mrn_jax.reward import model
from mrn_jax.reward.episodes import EpisodeStore, SegmentPairs
from mrn_jax.reward.episodes import sample_segment_pairs
from mrn_jax.reward.preferences import PreferenceDataset

FEED_TYPES = {0: "uniform", 1: "disagreement", 2: "entropy", 3: "kcenter",
              4: "kcenter_disagreement", 5: "kcenter_entropy"}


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
  """The ``num_queries`` candidates with the highest score of ``feed_type``
  (1 disagreement, 2 entropy)."""
  score_fn = {1: disagreement_score, 2: entropy_score}[feed_type]
  _, index = jax.lax.top_k(score_fn(params, candidates), num_queries)
  return take_pairs(candidates, index)


def pair_features(obs0: jax.Array, obs1: jax.Array) -> jax.Array:
  """(P, 2·H·obs_size): both segments' observations, flattened and
  concatenated (B-Pref's k-center features)."""
  n = obs0.shape[0]
  return jnp.concatenate([obs0.reshape(n, -1), obs1.reshape(n, -1)], axis=1)


def _squared_distances(a: jax.Array, b: jax.Array) -> jax.Array:
  """(A, B) squared L2 distances, ‖a‖² + ‖b‖² − 2 a·b, clipped at 0."""
  d = (jnp.sum(a * a, -1)[:, None] + jnp.sum(b * b, -1)[None]
       - 2.0 * a @ b.T)
  return jnp.maximum(d, 0.0)


def k_center_greedy(candidates: jax.Array, centers: jax.Array,
                    centers_valid: jax.Array, num: int) -> jax.Array:
  """Greedy k-center (farthest-first) selection, B-Pref's ``KCenterGreedy``.

  Repeatedly picks the candidate farthest from its nearest center, then
  makes it a center: the first pick is the candidate farthest from every
  valid center (the labelled set), each later one is farthest from those
  and the picks so far. Ties go to the lowest index.

  Args:
    candidates: (C, D) features.
    centers: (L, D) features of the labelled set.
    centers_valid: (L,) bool, which rows of ``centers`` exist.
    num: picks (static, ≤ C).

  Returns:
    (num,) int32 candidate indices, in the order picked.
  """
  nearest = jnp.min(jnp.where(centers_valid[None],
                              _squared_distances(candidates, centers),
                              jnp.inf), axis=1)

  def pick(nearest, _):
    index = jnp.argmax(nearest)
    to_pick = _squared_distances(candidates, candidates[index][None])[:, 0]
    nearest = jnp.minimum(nearest, to_pick).at[index].set(-jnp.inf)
    return nearest, index.astype(jnp.int32)

  _, picked = jax.lax.scan(pick, nearest, None, length=num)
  return picked


def select_k_center(params: dict, candidates: SegmentPairs,
                    labelled: PreferenceDataset, num_queries: int,
                    feed_type: int) -> SegmentPairs:
  """Feed types 3–5: k-center on all candidates (3), or on the half with
  the highest disagreement (4) or entropy (5), against ``labelled``."""
  if feed_type in (4, 5):
    half = candidates.obs0.shape[0] // 2
    score_fn = disagreement_score if feed_type == 4 else entropy_score
    _, index = jax.lax.top_k(score_fn(params, candidates), half)
    candidates = take_pairs(candidates, index)
  centers_valid = jnp.arange(labelled.capacity) < labelled.count
  index = k_center_greedy(pair_features(candidates.obs0, candidates.obs1),
                          pair_features(labelled.obs0, labelled.obs1),
                          centers_valid, num_queries)
  return take_pairs(candidates, index)


def select_queries(store: EpisodeStore, key: jax.Array, params: dict, *,
                   feed_type: int, num_queries: int, segment_length: int = 50,
                   large_batch: int = 10,
                   labelled: PreferenceDataset | None = None,
                   num_recent: int | None = None) -> SegmentPairs:
  """Draws the queries of one feedback session from the episode store.

  Args:
    store: episode store (≥ 1 committed episode).
    key: PRNG key.
    params: reward ensemble parameters (unused for uniform).
    feed_type: 0–5 (:data:`FEED_TYPES`, static).
    num_queries: ``reward_batch`` (static).
    segment_length: H (50).
    large_batch: candidate multiplier (10).
    labelled: the labelled pairs (feed types 3–5 need them).
    num_recent: candidates come from the latest ``num_recent`` episodes
      (QPA's window, :mod:`mrn_jax.reward.qpa`); None: all stored.

  Returns:
    ``num_queries`` segment pairs with their true rewards.
  """
  feed_type = validate_feed_type(feed_type)
  if feed_type == 0:
    return sample_segment_pairs(store, key, num_queries, segment_length,
                                num_recent)
  candidates = sample_segment_pairs(store, key, num_queries * large_batch,
                                    segment_length, num_recent)
  if feed_type >= 3:
    if labelled is None:
      raise ValueError(f"feed_type {feed_type} ({FEED_TYPES[feed_type]}) "
                       "needs the labelled pairs")
    return select_k_center(params, candidates, labelled, num_queries,
                           feed_type)
  return select_top(params, candidates, num_queries, feed_type)

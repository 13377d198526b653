"""One feedback session, composed from the pure pieces (REFERENCE §1).

select queries → teacher labels them (thresholds from the last 10 training
episodes) → append the non-skipped pairs → supervised reward training. It is
one pure, jittable function; the trainer decides when to call it and tracks
the label budget with the returned ``reward/labelled``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from mrn_jax.reward import episodes, preferences, selection, teachers
from mrn_jax.reward.model import RewardLearnerState
from mrn_jax.reward.training import RewardTrainer


def make_feedback_session(teacher: teachers.Teacher, trainer: RewardTrainer,
                          *, feed_type: int, num_queries: int,
                          segment_length: int = 50, large_batch: int = 10,
                          margin_episodes: int = 10):
  """Builds ``session(reward_state, prefs, store, key, first)``.

  Args:
    teacher: from :func:`make_teacher`.
    trainer: from :func:`make_reward_trainer`.
    feed_type: 0 uniform, 1 disagreement, 2 entropy.
    num_queries: ``reward_batch``.
    segment_length: H (50).
    large_batch: candidate multiplier (10).
    margin_episodes: episodes averaged for the teacher margin (10).

  Returns:
    ``session(reward_state, prefs, store, key, first, budget_left) ->
    (reward_state, prefs, metrics)``; ``first`` (bool, may be traced) forces
    uniform selection, as for the first session of a run; ``budget_left``
    (optional, may be traced) caps the pairs labelled. Metrics: the trainer's plus
    ``reward/labelled`` (pairs the teacher did not skip; charge these to the
    budget) and ``reward/margin``.
  """
  feed_type = selection.validate_feed_type(feed_type)

  def session(reward_state: RewardLearnerState,
              prefs: preferences.PreferenceDataset,
              store: episodes.EpisodeStore, key: jax.Array, first=False,
              budget_left=None):
    select_key, teacher_key, train_key = jax.random.split(key, 3)
    uniform = episodes.sample_segment_pairs(store, select_key, num_queries,
                                            segment_length)
    if feed_type == 0:
      pairs = uniform
    else:
      pairs = jax.lax.cond(
          jnp.asarray(first),
          lambda: uniform,
          lambda: selection.select_queries(
              store, select_key, reward_state.params, feed_type=feed_type,
              num_queries=num_queries, segment_length=segment_length,
              large_batch=large_batch))
    margin = teachers.segment_margin(
        episodes.recent_mean_return(store, margin_episodes), segment_length,
        store.episode_length)
    label, valid = teacher(pairs.reward0, pairs.reward1, teacher_key,
                           teacher.thresholds(margin))
    if budget_left is not None:  # never label more than the budget allows
      valid = valid & (jnp.cumsum(valid) <= budget_left)
    prefs = preferences.append(prefs, pairs.obs0, pairs.action0, pairs.obs1,
                               pairs.action1, label, valid)
    reward_state, metrics = trainer(reward_state, prefs, train_key)
    metrics = dict(metrics, **{"reward/labelled": valid.sum(),
                               "reward/margin": margin})
    return reward_state, prefs, metrics

  return session

"""One feedback session, composed from the pure pieces.

select queries → teacher labels them (thresholds from the last 10 training
episodes) → append the non-skipped pairs → supervised reward training. It is
one pure, jittable function; the trainer decides when to call it and tracks
the label budget with the returned ``reward/labelled``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from mrn_jax.reward import episodes, preferences, selection, surf, teachers
from mrn_jax.reward.model import RewardLearnerState
from mrn_jax.reward.training import RewardTrainer


def make_feedback_session(teacher: teachers.Teacher, trainer: RewardTrainer,
                          *, feed_type: int, num_queries: int,
                          segment_length: int = 50, large_batch: int = 10,
                          margin_episodes: int = 10,
                          num_recent: int | None = None):
  """Builds ``session(reward_state, prefs, store, key, first)``.

  Args:
    teacher: from :func:`make_teacher`.
    trainer: from :func:`make_reward_trainer`.
    feed_type: 0–5 (``selection.FEED_TYPES``).
    num_queries: ``reward_batch``.
    segment_length: H (50).
    large_batch: candidate multiplier (10).
    margin_episodes: episodes averaged for the teacher margin (10).
    num_recent: queries come from the latest ``num_recent`` episodes only
      (QPA's policy-aligned window, :mod:`mrn_jax.reward.qpa`); None: from
      every stored episode.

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
    pairs, label, valid, margin = _labelled_queries(
        teacher, store, select_key, teacher_key, reward_state.params, first,
        prefs, budget_left, feed_type=feed_type, num_queries=num_queries,
        segment_length=segment_length, window=0, large_batch=large_batch,
        margin_episodes=margin_episodes, num_recent=num_recent)
    return _append_and_train(trainer, reward_state, prefs, pairs, label,
                             valid, train_key, margin)

  return session


def make_human_session(trainer: RewardTrainer, *, feed_type: int,
                        num_queries: int, segment_length: int = 50,
                        large_batch: int = 10,
                        num_recent: int | None = None):
  """:func:`make_feedback_session` cut where a person labels: the selection
  and the training, each pure and jittable, with the labels in between
  from the host. With the same key they select and train as the scripted
  session does.

  Returns:
    ``(select, update)``: ``select(reward_state, prefs, store, key, first)
    -> SegmentPairs`` and ``update(reward_state, prefs, pairs, label, valid,
    key) -> (reward_state, prefs, metrics)``, with ``label`` (P,) in {0, 1,
    0.5} (segment 1 preferred) and ``valid`` (P,) false for skipped pairs.
  """
  feed_type = selection.validate_feed_type(feed_type)

  def select(reward_state, prefs, store, key, first=False):
    select_key, _, _ = jax.random.split(key, 3)
    return _select(store, select_key, reward_state.params, first, feed_type,
                   num_queries, segment_length, large_batch, prefs,
                   num_recent)

  def update(reward_state, prefs, pairs, label, valid, key):
    _, _, train_key = jax.random.split(key, 3)
    return _append_and_train(trainer, reward_state, prefs, pairs, label,
                             valid, train_key, jnp.zeros(()))

  return select, update


def _append_and_train(trainer, reward_state, prefs, pairs, label, valid,
                      train_key, margin):
  """Appends the labelled pairs and trains; the session's metrics."""
  prefs = preferences.append(prefs, pairs.obs0, pairs.action0, pairs.obs1,
                             pairs.action1, label, valid)
  reward_state, metrics = trainer(reward_state, prefs, train_key)
  metrics = dict(metrics, **{"reward/labelled": valid.sum(),
                             "reward/margin": margin})
  return reward_state, prefs, metrics


def _labelled_queries(teacher, store, select_key, teacher_key, params, first,
                      labelled, budget_left, *, feed_type, num_queries,
                      segment_length, window, large_batch, margin_episodes,
                      num_recent=None):
  """Selects the session's pairs of ``segment_length + 2·window`` steps and
  has the teacher label their central ``segment_length`` steps (thresholds
  from the last ``margin_episodes`` episodes); never more valid labels than
  ``budget_left``. Returns ``(pairs, label, valid, margin)``."""
  pairs = _select(store, select_key, params, first, feed_type, num_queries,
                  segment_length + 2 * window, large_batch, labelled,
                  num_recent)
  margin = teachers.segment_margin(
      episodes.recent_mean_return(store, margin_episodes), segment_length,
      store.episode_length)
  label, valid = teacher(surf.central(pairs.reward0, window),
                         surf.central(pairs.reward1, window), teacher_key,
                         teacher.thresholds(margin))
  if budget_left is not None:  # never label more than the budget allows
    valid = valid & (jnp.cumsum(valid) <= budget_left)
  return pairs, label, valid, margin


def _select(store, key, params, first, feed_type, num_queries, length,
            large_batch, labelled, num_recent=None):
  """Uniform pairs if ``first`` (traced) or feed_type 0, else selected
  (k-center, feed types 3–5, against the ``labelled`` pairs); from the
  latest ``num_recent`` episodes (None: all stored)."""
  uniform = lambda: episodes.sample_segment_pairs(store, key, num_queries,
                                                  length, num_recent)
  if feed_type == 0:
    return uniform()
  return jax.lax.cond(
      jnp.asarray(first), uniform,
      lambda: selection.select_queries(
          store, key, params, feed_type=feed_type, num_queries=num_queries,
          segment_length=length, large_batch=large_batch,
          labelled=labelled, num_recent=num_recent))


def make_surf_feedback_session(teacher: teachers.Teacher, trainer, *,
                               feed_type: int, num_queries: int,
                               inv_label_ratio: int, reward_update: int,
                               segment_length: int = 50, window: int = 5,
                               large_batch: int = 10, batch_size: int = 128,
                               margin_episodes: int = 10):
  """SURF's session: as :func:`make_feedback_session` on segments of
  segment_length + 2·window steps (the teacher sees the central
  ``segment_length``), plus ``num_queries × inv_label_ratio`` uniform
  unlabelled pairs appended to ``unlabelled`` (a PreferenceDataset whose
  labels are unused), then ceil(reward_update × count / batch_size)
  iterations of ``trainer`` (from :func:`make_surf_trainer`).

  Returns:
    ``session(reward_state, labelled, unlabelled, store, key, first,
    budget_left) -> (reward_state, labelled, unlabelled, metrics)``, with
    ``first`` and ``budget_left`` as in :func:`make_feedback_session`.
  """
  feed_type = selection.validate_feed_type(feed_type)
  stored = segment_length + 2 * window
  num_unlabelled = num_queries * inv_label_ratio

  def session(reward_state, labelled, unlabelled, store, key, first=False,
              budget_left=None):
    select_key, teacher_key, u_key, train_key = jax.random.split(key, 4)
    pairs, label, valid, margin = _labelled_queries(
        teacher, store, select_key, teacher_key, reward_state.params, first,
        labelled, budget_left, feed_type=feed_type, num_queries=num_queries,
        segment_length=segment_length, window=window, large_batch=large_batch,
        margin_episodes=margin_episodes)
    labelled = preferences.append(labelled, pairs.obs0, pairs.action0,
                                  pairs.obs1, pairs.action1, label, valid)
    extra = episodes.sample_segment_pairs(store, u_key, num_unlabelled, stored)
    unlabelled = preferences.append(
        unlabelled, extra.obs0, extra.action0, extra.obs1, extra.action1,
        jnp.zeros((num_unlabelled,)), jnp.ones((num_unlabelled,), bool))
    num_iters = surf.surf_iterations(reward_update, labelled.count, batch_size)
    reward_state, metrics = trainer(reward_state, labelled, unlabelled,
                                    num_iters, train_key)
    metrics = dict(metrics, **{"reward/labelled": valid.sum(),
                               "reward/margin": margin})
    return reward_state, labelled, unlabelled, metrics

  return session

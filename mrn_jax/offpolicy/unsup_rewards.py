"""The intrinsic reward SAC trains on in the unsupervised phase, per row.

Each builder returns ``intrinsic(buffer, batch, stats, learner, key) ->
(reward (B,), stats, learner, metrics)`` for one SAC update's batch, with
``stats`` the k-NN distance's running moments and ``learner`` the reward
learner (None where the phase leaves it alone):

* :func:`pebble_intrinsic`: d / σ (PEBBLE);
* :func:`rime_intrinsic`: clip((d − μ)/(3σ), −1, 1), then RIME's warm start:
  ``updates`` steps of the reward ensemble's regression on the normalised
  entropy of fresh uniform batches (:func:`mrn_jax.pebble.warm_start_target`).
"""

from __future__ import annotations

from typing import Callable

import jax
import jax.numpy as jnp

from mrn_jax import pebble, replay


def pebble_intrinsic(*, k: int) -> Callable:
  """PEBBLE's normalised k-NN state entropy; the learner is untouched."""

  def intrinsic(buffer, batch, stats, learner, key):
    del key
    reward, stats = pebble.state_entropy_reward(batch.obs, buffer.obs,
                                                buffer.size, stats, k=k)
    return reward, stats, learner, {}

  return intrinsic


def rime_intrinsic(warm_start: Callable, *, k: int, batch_size: int,
                   updates: int) -> Callable:
  """RIME's intrinsic reward and warm start (``train_RIME.py``'s phase).

  Args:
    warm_start: ``mrn_jax.reward.make_warm_start_update(optimizer)``.
    k: the k-NN's k.
    batch_size: states per warm-start step (SAC's batch size).
    updates: warm-start steps per SAC update (5).
  """

  def intrinsic(buffer, batch, stats, learner, key):
    distance = pebble.knn_distance(batch.obs, buffer.obs, buffer.size, k=k)
    reward, stats = pebble.rime_entropy_reward(distance, stats)
    seen = learner.rime
    seen = seen.replace(entropy_min=jnp.minimum(seen.entropy_min,
                                                distance.min()),
                        entropy_max=jnp.maximum(seen.entropy_max,
                                                distance.max()))
    learner = learner.replace(rime=seen)

    def one(learner, step_key):
      states = replay.sample(buffer, step_key, batch_size, 1.0)
      target = pebble.warm_start_target(
          pebble.knn_distance(states.obs, buffer.obs, buffer.size, k=k),
          stats, seen.entropy_min, seen.entropy_max)
      return warm_start(learner, states.obs, states.action, target)

    learner, losses = jax.lax.scan(one, learner,
                                   jax.random.split(key, updates))
    loss = losses.mean() if updates else jnp.zeros(())
    return reward, stats, learner, {"rime/warm_start_loss": loss}

  return intrinsic

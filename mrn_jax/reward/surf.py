"""SURF: semi-supervised reward learning with temporal cropping.

Segments are stored with ``window`` = 5 extra steps on each side
(H + 2·window = 60 steps); the teacher labels the central H = 50 steps
(:func:`central`). Every training use of a pair crops both segments to one
random length ℓ ∈ [H − crop_range, H + crop_range] = [45, 55] per pair, at
independent random starts (SURF's ``get_cropping_mask``), by masking the
per-step rewards before the sum. Unlabelled pairs get the member's own hard
pseudo-label from the un-augmented central H steps, kept where its max
probability ≥ ``threshold_u``; their loss (averaged over the whole unlabelled
minibatch, confident or not) is weighted by ``lambda_u``. The unlabelled
minibatch is ``mu`` × the labelled one.

A session is a fixed number of iterations,
ceil(reward_update × labelled_count / batch_size) (:func:`surf_iterations`),
walking per-member shuffles of both datasets and reshuffling whenever one is
exhausted (the last labelled minibatch of a pass may be partial). Unlabelled
pairs live in a second :class:`PreferenceDataset` whose labels are ignored.
"""

from __future__ import annotations

from typing import Callable

import jax
import jax.numpy as jnp
import optax

from mrn_jax import gradients
from mrn_jax.reward import losses, model
from mrn_jax.reward.preferences import PreferenceDataset

SurfTrainer = Callable[
    [model.RewardLearnerState, PreferenceDataset, PreferenceDataset,
     jax.Array, jax.Array],
    tuple[model.RewardLearnerState, dict]]


def central(segment: jax.Array, window: int = 5) -> jax.Array:
  """The un-augmented central steps of stored segments (axis 1 is time)."""
  return segment[:, window:segment.shape[1] - window]


def surf_iterations(reward_update: int, labelled_count, batch_size=128):
  """ceil(reward_update × labelled_count / batch_size)."""
  return -(-(reward_update * labelled_count) // batch_size)


def crop_masks(key: jax.Array, shape: tuple[int, int], segment_length: int,
               crop_range: int) -> tuple[jax.Array, jax.Array]:
  """(mask0, mask1), each (B, S) with one window of a shared random length.

  Args:
    key: PRNG key.
    shape: (B, S), S the stored segment length.
    segment_length: H, the un-augmented length (S − 2·window).
    crop_range: lengths are drawn from [H − crop_range, H + crop_range].
  """
  batch, stored = shape
  length_key, key0, key1 = jax.random.split(key, 3)
  length = jax.random.randint(length_key, (batch, 1),
                              segment_length - crop_range,
                              segment_length + crop_range + 1)
  t = jnp.arange(stored)[None]

  def window(k):
    start = jax.random.randint(k, (batch, 1), 0, stored + 1 - length)
    return ((t >= start) & (t < start + length)).astype(jnp.float32)

  return window(key0), window(key1)


def pseudo_labels(logits: jax.Array, threshold_u: float):
  """Hard pseudo-labels of un-augmented logits (..., 2) and their confidence
  mask (max softmax probability ≥ threshold_u)."""
  confident = jnp.max(jax.nn.softmax(logits, -1), -1) >= threshold_u
  return (logits[..., 1] > logits[..., 0]).astype(jnp.float32), confident


def _walk(key, order, position, count, capacity, batch_size):
  """Indices (M, bs) and mask of the next minibatch; reshuffles at the end."""
  members = order.shape[0]
  pos = position + jnp.arange(batch_size)
  mask = pos < count
  index = jnp.where(mask[None], jnp.take(order, pos, axis=1, mode="clip"), 0)
  position = position + batch_size
  exhausted = position >= count

  def reshuffle(key):
    key, sub = jax.random.split(key)
    u = jax.random.uniform(sub, (members, capacity))
    u = jnp.where(jnp.arange(capacity)[None] < count, u, 2.0)
    return jnp.argsort(u, axis=-1), key

  order, key = jax.lax.cond(exhausted, reshuffle, lambda k: (order, k), key)
  position = jnp.where(exhausted, 0, position)
  return key, order, position, index, jnp.broadcast_to(mask, index.shape)


def make_surf_trainer(optimizer: optax.GradientTransformation, *,
                      batch_size: int = 128, mu: int = 4,
                      threshold_u: float = 0.99, lambda_u: float = 1.0,
                      window: int = 5, crop_range: int = 5) -> SurfTrainer:
  """Builds ``train(state, labelled, unlabelled, num_iters, key)``.

  Args:
    optimizer: the reward optimizer (as for :func:`make_reward_trainer`).
    batch_size: labelled minibatch (128).
    mu: unlabelled minibatch = mu × batch_size (4).
    threshold_u: pseudo-label confidence threshold (0.99).
    lambda_u: unlabelled loss weight (1).
    window: extra steps stored on each side (5).
    crop_range: crop lengths H ± crop_range (5).

  Returns:
    ``train(state, labelled, unlabelled, num_iters, key) -> (state, metrics)``
    with metrics ``reward/loss`` (mean supervised + unlabelled loss),
    ``reward/accuracy`` (labelled training accuracy on cropped segments),
    ``reward/member_accuracy``, ``reward/pseudo_label_fraction`` (confident
    share of the unlabelled pairs seen). ``num_iters`` may be traced.
  """
  u_batch = mu * batch_size
  apply = jax.vmap(model.member_apply)

  def cropped_logits(params, obs0, act0, obs1, act1, key):
    r0, r1 = apply(params, obs0, act0), apply(params, obs1, act1)  # (M, b, S)
    members, b, stored = r0.shape
    keys = jax.random.split(key, members)
    mask0, mask1 = jax.vmap(
        lambda k: crop_masks(k, (b, stored), stored - 2 * window,
                             crop_range))(keys)
    return losses.preference_logits(r0 * mask0, r1 * mask1), (r0, r1)

  def loss_fn(params, labelled_batch, unlabelled_batch, key):
    key_l, key_u = jax.random.split(key)
    obs0, act0, obs1, act1, label, mask = labelled_batch
    logits, _ = cropped_logits(params, obs0, act0, obs1, act1, key_l)
    per_pair = losses.bradley_terry_loss(logits, label)
    n = jnp.maximum(mask.sum(-1), 1.0)
    supervised = jnp.sum(jnp.where(mask, per_pair, 0.0), -1) / n
    correct = jnp.sum(
        jnp.where(mask, losses.preference_accuracy(logits, label), 0.0), -1)

    u_obs0, u_act0, u_obs1, u_act1, u_mask = unlabelled_batch
    u_logits, (u_r0, u_r1) = cropped_logits(params, u_obs0, u_act0, u_obs1,
                                            u_act1, key_u)
    plain = jax.lax.stop_gradient(losses.preference_logits(
        u_r0[..., window:u_r0.shape[-1] - window],
        u_r1[..., window:u_r1.shape[-1] - window]))
    pseudo, confident = pseudo_labels(plain, threshold_u)
    confident = confident & u_mask
    u_loss = jnp.where(confident, losses.bradley_terry_loss(u_logits, pseudo),
                       0.0)
    unsupervised = u_loss.sum(-1) / jnp.maximum(u_mask.sum(-1), 1.0)
    member_loss = supervised + lambda_u * unsupervised
    aux = (member_loss, correct, mask.sum(-1), confident.sum(-1),
           u_mask.sum(-1))
    return jnp.sum(member_loss), aux

  update = gradients.gradient_update(loss_fn, optimizer, has_aux=True)

  def train(state, labelled, unlabelled, num_iters, key):
    members = model.ensemble_size(state.params)
    key, key_l, key_u = jax.random.split(key, 3)
    first_order = lambda k, data: jnp.argsort(jnp.where(
        jnp.arange(data.capacity)[None] < data.count,
        jax.random.uniform(k, (members, data.capacity)), 2.0), axis=-1)

    def iteration(_, carry):
      (params, opt_state, key, order_l, pos_l, order_u, pos_u, sums) = carry
      key, key_walk_l, key_walk_u, key_crop = jax.random.split(key, 4)
      key_walk_l, order_l, pos_l, idx_l, mask_l = _walk(
          key_walk_l, order_l, pos_l, labelled.count, labelled.capacity,
          batch_size)
      key_walk_u, order_u, pos_u, idx_u, mask_u = _walk(
          key_walk_u, order_u, pos_u, unlabelled.count, unlabelled.capacity,
          u_batch)
      labelled_batch = (labelled.obs0[idx_l], labelled.action0[idx_l],
                        labelled.obs1[idx_l], labelled.action1[idx_l],
                        labelled.label[idx_l], mask_l)
      unlabelled_batch = (unlabelled.obs0[idx_u], unlabelled.action0[idx_u],
                          unlabelled.obs1[idx_u], unlabelled.action1[idx_u],
                          mask_u)
      (_, aux), params, opt_state, _ = update(
          params, opt_state, labelled_batch, unlabelled_batch, key_crop)
      sums = jax.tree.map(jnp.add, sums, aux)
      return (params, opt_state, key, order_l, pos_l, order_u, pos_u, sums)

    zeros = jnp.zeros((members,))
    init = (state.params, state.opt_state, key,
            first_order(key_l, labelled), jnp.zeros((), jnp.int32),
            first_order(key_u, unlabelled), jnp.zeros((), jnp.int32),
            (zeros,) * 5)
    num_iters = jnp.where(labelled.count > 0, num_iters, 0)
    params, opt_state, *_, sums = jax.lax.fori_loop(0, num_iters, iteration,
                                                    init)
    loss_sum, correct, seen, confident, u_seen = sums
    accuracy = correct / jnp.maximum(seen, 1.0)
    metrics = {
        "reward/loss": jnp.mean(loss_sum) / jnp.maximum(num_iters, 1),
        "reward/accuracy": jnp.mean(accuracy),
        "reward/member_accuracy": accuracy,
        "reward/pseudo_label_fraction":
            jnp.sum(confident) / jnp.maximum(jnp.sum(u_seen), 1.0),
        "reward/iterations": num_iters,
    }
    return state.replace(params=params, opt_state=opt_state), metrics

  return train

"""Supervised reward training session (B-Pref's ``train_reward``).

One session: up to ``max_epochs`` (``reward_update``) epochs over all
``count`` labelled pairs. Every epoch each member gets its own shuffle of the
pairs; minibatch b of every member is stacked into one Adam step on the sum of
the members' mean losses (eq. 2). The last minibatch of an epoch holds
``count mod batch_size`` pairs when that is not 0. The session stops early
once the members' mean training accuracy of an epoch exceeds
``stop_accuracy``.

Cost per epoch: ceil(count / batch_size) steps of n_members × batch_size × 2 ×
H forward/backward passes, plus one argsort of ``capacity`` keys per member
(the shuffle), so keep ``capacity`` near the label budget. With the paper's
3 × 256 members and H = 50 a minibatch of 128 is ≈ 33 GFLOP (forward and
backward), ≈ 0.3 s at this CPU's matmul floor: a walker session (100 labels,
≤ 50 epochs) is ≤ 15–18 s; a hammer session at 10,000 labels costs about 79
minibatches per epoch (tens of seconds per epoch on CPU, far less on a GPU).
"""

from __future__ import annotations

from typing import Callable

import jax
import jax.numpy as jnp
import optax

from mrn_jax import gradients
from mrn_jax.reward import losses, model
from mrn_jax.reward.preferences import PreferenceDataset

RewardTrainer = Callable[
    [model.RewardLearnerState, PreferenceDataset, jax.Array],
    tuple[model.RewardLearnerState, dict]]


def shuffled_slots(key: jax.Array, kept: jax.Array) -> jax.Array:
  """(S,) int: the kept slots in random order, then the others."""
  u = jnp.where(kept, jax.random.uniform(key, kept.shape), 2.0)
  return jnp.argsort(u)


def member_losses(params, obs0, action0, obs1, action1, label, mask):
  """Per-member mean loss, correct counts; inputs have a leading member axis.

  Args:
    params: ensemble params (M, ...).
    obs0 ... action1: (M, b, H, ·); label, mask: (M, b).

  Returns:
    (loss (M,), correct (M,)).
  """
  apply = jax.vmap(model.member_apply)
  logits = losses.preference_logits(apply(params, obs0, action0),
                                    apply(params, obs1, action1))
  per_pair = losses.bradley_terry_loss(logits, label)
  n = jnp.maximum(mask.sum(-1), 1.0)
  loss = jnp.sum(jnp.where(mask, per_pair, 0.0), -1) / n
  correct = jnp.sum(
      jnp.where(mask, losses.preference_accuracy(logits, label), 0.0), -1)
  return loss, correct


def epoch_pass(step, params, opt_state, dataset: PreferenceDataset,
               label: jax.Array, kept: jax.Array, key: jax.Array,
               batch_size: int):
  """One epoch over the kept slots: every member its own shuffle of them,
  minibatch b of every member stacked into one ``step`` (the last minibatch
  partial).

  Args:
    step: ``step(params, opt_state, obs0, action0, obs1, action1, label,
      mask) -> (params, opt_state, (loss (M,), correct (M,)))``.
    params, opt_state: the ensemble's parameters and optimizer state.
    dataset: the preference dataset; slot s holds its pair s mod capacity.
    label: (capacity,) the labels to train on.
    kept: (S,) bool, the slots this epoch trains on (S a multiple of the
      capacity).
    key: the shuffle's PRNG key.
    batch_size: minibatch size (at most the capacity).

  Returns:
    ``(params, opt_state, loss (M,), accuracy (M,))``: each member's mean
    loss over the minibatches and its accuracy over the kept slots.
  """
  members = model.ensemble_size(params)
  capacity = dataset.capacity
  n_kept = kept.sum()
  order = jax.vmap(shuffled_slots, in_axes=(0, None))(
      jax.random.split(key, members), kept)

  def minibatch(b, carry):
    params, opt_state, loss_sum, correct_sum = carry
    position = b * batch_size + jnp.arange(batch_size)
    mask = position < n_kept
    slot = jnp.take(order, position, axis=1, mode="clip")  # (M, bs)
    index = jnp.where(mask[None], slot % capacity, 0)  # never an unused slot.
    mask = jnp.broadcast_to(mask, (members, batch_size))
    params, opt_state, (loss, correct) = step(
        params, opt_state, dataset.obs0[index], dataset.action0[index],
        dataset.obs1[index], dataset.action1[index], label[index], mask)
    return params, opt_state, loss_sum + loss, correct_sum + correct

  n_batches = (n_kept + batch_size - 1) // batch_size
  zeros = jnp.zeros((members,))
  params, opt_state, loss_sum, correct_sum = jax.lax.fori_loop(
      0, n_batches, minibatch, (params, opt_state, zeros, zeros))
  return (params, opt_state, loss_sum / jnp.maximum(n_batches, 1),
          correct_sum / jnp.maximum(n_kept, 1))


def make_reward_trainer(optimizer: optax.GradientTransformation, *,
                        max_epochs: int, batch_size: int = 128,
                        stop_accuracy: float = 0.97) -> RewardTrainer:
  """Builds ``train(state, dataset, key) -> (state, metrics)``, pure/jittable.

  Args:
    optimizer: the reward model's optimizer (the one ``state.opt_state`` was
      made with and that ``meta_update`` gets).
    max_epochs: ``reward_update`` (50 DMC, 10 or 20 Meta-world).
    batch_size: minibatch size (128).
    stop_accuracy: stop once the epoch's mean accuracy exceeds it (0.97).

  Returns:
    ``train``; its metrics: ``reward/loss`` (last epoch's mean loss over
    minibatches and members), ``reward/accuracy`` (last epoch's mean training
    accuracy), ``reward/member_accuracy`` (n_members,), ``reward/epochs``
    (epochs run; 0 when the dataset is empty).
  """

  batch_size_max = batch_size

  def summed_loss(params, *batch):
    loss, correct = member_losses(params, *batch)
    return jnp.sum(loss), (loss, correct)

  update = gradients.gradient_update(summed_loss, optimizer, has_aux=True)

  def step(params, opt_state, *batch):
    (_, aux), params, opt_state, _ = update(params, opt_state, *batch)
    return params, opt_state, aux

  def train(state: model.RewardLearnerState, dataset: PreferenceDataset,
            key: jax.Array):
    members = model.ensemble_size(state.params)
    batch_size = min(batch_size_max, dataset.capacity)  # no padded rows
    count = dataset.count
    stored = jnp.arange(dataset.capacity) < count

    def epoch(carry):
      params, opt_state, key, n_epochs, _, _ = carry
      key, shuffle_key = jax.random.split(key)
      params, opt_state, loss, accuracy = epoch_pass(
          step, params, opt_state, dataset, dataset.label, stored,
          shuffle_key, batch_size)
      return params, opt_state, key, n_epochs + 1, loss, accuracy

    def keep_going(carry):
      n_epochs, accuracy = carry[3], carry[5]
      return ((n_epochs < max_epochs) & (count > 0)
              & ~(jnp.mean(accuracy) > stop_accuracy))

    zeros = jnp.zeros((members,))
    init = (state.params, state.opt_state, key, jnp.zeros((), jnp.int32),
            zeros, zeros)
    params, opt_state, _, n_epochs, loss, accuracy = jax.lax.while_loop(
        keep_going, epoch, init)
    metrics = {"reward/loss": jnp.mean(loss),
               "reward/accuracy": jnp.mean(accuracy),
               "reward/member_accuracy": accuracy,
               "reward/epochs": n_epochs}
    return state.replace(params=params, opt_state=opt_state), metrics

  return train

"""RIME's reward training session: B-Pref's epochs on the pairs RIME keeps.

Each epoch recomputes the trusted and flipped pairs (:mod:`rime`), trains
one pass over them in minibatches of ``batch_size`` (an independent shuffle
per member, the last minibatch partial, one Adam step on the sum of the
members' mean losses, its update scaled by the warmup factor), then counts
the epoch in ``state.rime.epochs``. The pairs' slots are the 2·capacity
entries [trusted | flipped], so a pair in both is trained on twice.

Cost per epoch: the session's B-Pref cost on the kept pairs, plus one
forward pass of the ensemble over all ``count`` pairs (the KL).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import optax

from mrn_jax.reward import model, rime, training
from mrn_jax.reward.preferences import PreferenceDataset


def make_rime_trainer(optimizer: optax.GradientTransformation, *,
                      max_epochs: int, batch_size: int = 128,
                      min_epochs: int = 15, stop_accuracy: float = 0.98,
                      alpha: float = 0.5, beta_init: float = 3.0,
                      beta_min: float = 1.0, beta_decay_epochs: int = 60,
                      flipping_tau: float = 0.001,
                      warmup_epochs: int = 0) -> training.RewardTrainer:
  """Builds ``train(state, dataset, key) -> (state, metrics)``, pure/jittable.

  Args:
    optimizer: the reward model's optimizer.
    max_epochs: ``reward_update`` (50 DMC, 10 Meta-world in RIME's scripts).
    batch_size: minibatch size (128).
    min_epochs: RIME's ``least_reward_update``: no early stop before more
      than this many epochs (15 DMC, 5 Meta-world).
    stop_accuracy: stop once the epoch's mean accuracy exceeds it (0.98).
    alpha, beta_init, beta_min, beta_decay_epochs, flipping_tau: the trust
      filter's (0.5, 3, 1, k = 60 DMC / 600 Meta-world, 0.001).
    warmup_epochs: epochs of linear learning-rate warmup from 0.

  Returns:
    ``train``; ``state.rime`` must be a :class:`rime.RimeState`. Metrics:
    ``reward/loss``, ``reward/accuracy`` (the last epoch's, on its kept pairs
    with their training labels), ``reward/member_accuracy``,
    ``reward/epochs``, and the last epoch's ``reward/trusted``,
    ``reward/flipped`` (pairs), ``reward/kl_threshold`` (τ_lower plus the
    uncertainty term) and ``reward/lr_factor``.
  """
  batch_size_max = batch_size

  def summed_loss(params, *batch):
    loss, correct = training.member_losses(params, *batch)
    return jnp.sum(loss), (loss, correct)

  value_and_grad = jax.value_and_grad(summed_loss, has_aux=True)

  def step(params, opt_state, factor, *batch):
    (_, aux), grads = value_and_grad(params, *batch)
    updates, opt_state = optimizer.update(grads, opt_state, params)
    updates = jax.tree.map(lambda u: factor * u, updates)
    return optax.apply_updates(params, updates), opt_state, aux

  def train(state: model.RewardLearnerState, dataset: PreferenceDataset,
            key: jax.Array):
    members = model.ensemble_size(state.params)
    capacity = dataset.capacity
    batch_size = min(batch_size_max, capacity)
    count = dataset.count
    stored = jnp.arange(capacity) < count

    def epoch(carry):
      params, opt_state, filters, key, n_epochs = carry[:5]
      key, shuffle_key = jax.random.split(key)
      kl = rime.pair_kl(params, dataset)
      beta = rime.threshold_beta(filters.epochs, beta_init=beta_init,
                                 beta_min=beta_min,
                                 decay_epochs=beta_decay_epochs)
      trusted, flipped = rime.trust_and_flip(
          kl, stored, filters.kl, beta, alpha=alpha,
          flipping_tau=flipping_tau)
      threshold = rime.lower_threshold(filters.kl, beta, alpha=alpha)
      label = rime.training_labels(dataset.label, flipped)
      kept = jnp.concatenate([trusted, flipped])  # slot s is pair s mod C
      factor = rime.warmup_factor(filters.epochs, warmup_epochs)
      params, opt_state, loss, accuracy = training.epoch_pass(
          lambda p, o, *batch: step(p, o, factor, *batch), params,
          opt_state, dataset, label, kept, shuffle_key, batch_size)
      filters = filters.replace(kl=rime.update_kl_stats(filters.kl, kl,
                                                        trusted),
                                epochs=filters.epochs + 1)
      info = {"reward/trusted": trusted.sum().astype(jnp.float32),
              "reward/flipped": flipped.sum().astype(jnp.float32),
              "reward/kl_threshold": threshold,
              "reward/lr_factor": factor}
      return (params, opt_state, filters, key, n_epochs + 1, loss, accuracy,
              info)

    def keep_going(carry):
      n_epochs, accuracy = carry[4], carry[6]
      stop = (jnp.mean(accuracy) > stop_accuracy) & (n_epochs - 1 > min_epochs)
      return (n_epochs < max_epochs) & (count > 0) & ~stop

    zeros = jnp.zeros((members,))
    info = {k: jnp.zeros(()) for k in ("reward/trusted", "reward/flipped",
                                       "reward/kl_threshold",
                                       "reward/lr_factor")}
    init = (state.params, state.opt_state, state.rime, key,
            jnp.zeros((), jnp.int32), zeros, zeros, info)
    params, opt_state, filters, _, n_epochs, loss, accuracy, info = (
        jax.lax.while_loop(keep_going, epoch, init))
    metrics = {"reward/loss": jnp.mean(loss),
               "reward/accuracy": jnp.mean(accuracy),
               "reward/member_accuracy": accuracy,
               "reward/epochs": n_epochs, **info}
    return state.replace(params=params, opt_state=opt_state,
                         rime=filters), metrics

  return train

"""RIME: robust reward learning from noisy preferences (Cheng et al., 2024).

Every epoch of a session (RIME's ``train_reward`` call) first scores each
labelled pair with the current ensemble, without gradient: p̂ is the members'
mean of softmax([Σ r̂(σ0), Σ r̂(σ1)]) and KL_i = −Σ_j y_ij log p̂_ij the
cross-entropy of p̂ against the label y = (1 − label, label). Then

* trusted: KL < τ_lower + min(β_t · var, 3), τ_lower = −log(x + 1e-8) + α·x,
  with x the running max and var the running variance of the trusted pairs'
  KL (:class:`KLStats`), and β_t = max(β_min, β_init − (β_init − β_min)·t/k)
  at epoch t;
* flipped: KL > τ_upper = −log(flipping_tau); their labels are 1 − label for
  this epoch only (the dataset is never written);
* the epoch trains on trusted ∪ flipped, as RIME's concatenation of the two
  index lists: a pair in both is trained on twice, with its flipped label;
* the running statistics then take the trusted pairs' KL.

The learning rate warms up linearly over the first ``warmup_epochs`` epochs
of the run (``get_constant_schedule_with_warmup``: the first epoch's factor
is 0), which scales Adam's update. A session runs up to ``max_epochs`` epochs
and stops once its training accuracy exceeds ``stop_accuracy`` after more
than ``min_epochs`` epochs (RIME's ``least_reward_update``).

The state lives in ``RewardLearnerState.rime`` (:class:`RimeState`), so it
is checkpointed and resumed with the reward model.
"""

from __future__ import annotations

import flax
import jax
import jax.numpy as jnp

from mrn_jax.reward import losses, model
from mrn_jax.reward.preferences import PreferenceDataset

UNCERTAINTY_CAP = 3.0  # the uncertainty term is min(β_t · var, 3.0)
STATS_LR = 0.1  # the step of the running mean and max (mode 'fixed')


@flax.struct.dataclass
class KLStats:
  """Running statistics of the trusted pairs' KL (RIME's ``RunningMeanStd``
  in mode ``'fixed'`` with lr 0.1).

  Attributes:
    mean: exponential moving average, step :data:`STATS_LR`.
    var: count-weighted variance (Chan's merge, against the moving mean).
    max: exponential moving average of each update's largest KL.
    count: KL values merged so far.
  """

  mean: jax.Array
  var: jax.Array
  max: jax.Array
  count: jax.Array


@flax.struct.dataclass
class RimeState:
  """RIME's part of the reward learner's state.

  Attributes:
    kl: the trusted pairs' KL statistics.
    epochs: training epochs run so far (β_t's and the warmup's t).
    entropy_min, entropy_max: smallest and largest k-NN distance of the
      unsupervised phase's SAC batches (the warm start's scale,
      :func:`mrn_jax.pebble.warm_start_target`).
  """

  kl: KLStats
  epochs: jax.Array
  entropy_min: jax.Array
  entropy_max: jax.Array


def init_rime_state() -> RimeState:
  """mean 0, var 1, max 0, count 0 (RIME's initial values), epoch 0."""
  kl = KLStats(mean=jnp.zeros(()), var=jnp.ones(()), max=jnp.zeros(()),
               count=jnp.zeros(()))
  return RimeState(kl=kl, epochs=jnp.zeros((), jnp.int32),
                   entropy_min=jnp.asarray(jnp.inf),
                   entropy_max=jnp.asarray(-jnp.inf))


def update_kl_stats(stats: KLStats, kl: jax.Array,
                    mask: jax.Array) -> KLStats:
  """Merges the values ``kl[mask]``; with none, ``stats`` unchanged.

  mean += 0.1 (batch mean − mean); max += 0.1 (batch max − max);
  var = (var·count + batch var·n + δ²·count·n / (count + n)) / (count + n),
  δ = batch mean − mean and the batch variance the biased one (``np.var``).
  """
  n = mask.sum().astype(jnp.float32)
  safe_n = jnp.maximum(n, 1.0)
  batch_mean = jnp.sum(jnp.where(mask, kl, 0.0)) / safe_n
  batch_var = jnp.sum(jnp.where(mask, (kl - batch_mean)**2, 0.0)) / safe_n
  batch_max = jnp.max(jnp.where(mask, kl, -jnp.inf))
  delta = batch_mean - stats.mean
  total = stats.count + n
  var = (stats.var * stats.count + batch_var * n
         + delta**2 * stats.count * n / jnp.maximum(total, 1.0)) / (
             jnp.maximum(total, 1.0))
  new = KLStats(mean=stats.mean + STATS_LR * delta,
                var=var, max=stats.max + STATS_LR * (batch_max - stats.max),
                count=total)
  return jax.tree.map(lambda a, b: jnp.where(n > 0, a, b), new, stats)


def threshold_beta(epoch, *, beta_init: float = 3.0, beta_min: float = 1.0,
                   decay_epochs: int = 60) -> jax.Array:
  """β_t = max(β_min, β_init − (β_init − β_min) · t / k), k = decay_epochs."""
  t = jnp.asarray(epoch, jnp.float32)
  return jnp.maximum(beta_min,
                     beta_init - (beta_init - beta_min) / decay_epochs * t)


def lower_threshold(stats: KLStats, beta, *, alpha: float = 0.5) -> jax.Array:
  """τ_lower + uncertainty = −log(x + 1e-8) + α·x + min(β·var, 3), x the
  running max."""
  x = stats.max
  return (-jnp.log(x + 1e-8) + alpha * x
          + jnp.minimum(beta * stats.var, UNCERTAINTY_CAP))


def trust_and_flip(kl: jax.Array, stored: jax.Array, stats: KLStats, beta, *,
                   alpha: float = 0.5, flipping_tau: float = 0.001):
  """The epoch's (trusted, flipped) masks over the pairs.

  Args:
    kl: (C,) per-pair KL.
    stored: (C,) bool, the pairs that exist (index < count).
    stats: the running statistics (before this epoch's update).
    beta: β_t.
    alpha: α of τ_lower.
    flipping_tau: τ of τ_upper = −log τ.

  Returns:
    ``(trusted, flipped)``, each (C,) bool; a pair may be in both.
  """
  trusted = stored & (kl < lower_threshold(stats, beta, alpha=alpha))
  flipped = stored & (kl > -jnp.log(flipping_tau))
  return trusted, flipped


def training_labels(label: jax.Array, flipped: jax.Array) -> jax.Array:
  """The epoch's labels: 1 − label where flipped (0.5 stays 0.5)."""
  return jnp.where(flipped, 1.0 - label, label)


def warmup_factor(epoch, warmup_epochs: int) -> jax.Array:
  """t / W for t < W, then 1 (``get_constant_schedule_with_warmup``)."""
  t = jnp.asarray(epoch, jnp.float32)
  return jnp.where(t < warmup_epochs, t / max(1.0, warmup_epochs), 1.0)


def pair_kl(params: dict, dataset: PreferenceDataset,
            block: int = 256) -> jax.Array:
  """(C,) KL of every pair below ``count`` against its label (0 beyond).

  log p̂ is computed as logsumexp over members of log-softmax − log M. Pairs
  are scored ``block`` at a time, ``ceil(count / block)`` blocks (the last
  one shifted back to fit).
  """
  capacity = dataset.capacity
  block = min(block, capacity)
  members = model.ensemble_size(params)

  def score(start):
    take = lambda x: jax.lax.dynamic_slice_in_dim(x, start, block, axis=0)
    logits = losses.preference_logits(
        model.ensemble_apply(params, take(dataset.obs0), take(dataset.action0)),
        model.ensemble_apply(params, take(dataset.obs1), take(dataset.action1)))
    log_p = (jax.nn.logsumexp(jax.nn.log_softmax(logits, -1), axis=0)
             - jnp.log(members))  # (block, 2)
    label = take(dataset.label)
    return -((1.0 - label) * log_p[:, 0] + label * log_p[:, 1])

  def body(i, kl):
    start = jnp.minimum(i * block, capacity - block)
    return jax.lax.dynamic_update_slice_in_dim(kl, score(start), start, 0)

  n_blocks = (dataset.count + block - 1) // block
  kl = jax.lax.fori_loop(0, n_blocks, body, jnp.zeros((capacity,)))
  return jnp.where(jnp.arange(capacity) < dataset.count, kl, 0.0)

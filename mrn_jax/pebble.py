"""PEBBLE's unsupervised phase: the state-entropy (k-NN) intrinsic reward.

For each batch state s the reward is the distance to its k-th nearest
neighbour among the states stored in the replay buffer (k = 5; like B-Pref's
``compute_state_entropy`` we take the (k+1)-th smallest L2 distance, the
first being s itself when s was sampled from the buffer), divided by a running
standard deviation of that distance (B-Pref ``update_state_ent``).

The search is exact and memory-bounded: a loop over ``ceil(count / chunk)``
buffer chunks (entries ≥ ``count`` are never read into the result) keeps a
running (k+1)-smallest list per batch state.

Cost: per call B × count × (2d + 3) flops for the distance matmul (squared
distances |x|² + |y|² − 2x·y at HIGHEST matmul precision, so TF32 on GPUs
cannot spoil them), then a few memory passes over B × chunk values (mask,
group minima, a top-(k+1) over those, a top-(k+1) over the k+1 best groups);
memory O(B × chunk). The loop bound follows ``count``, so early calls are
cheaper. Measured (``python -m mrn_jax.reward.benchmark``, 2-core CPU shared
with other jobs, matmul at ~30 of its ~110 GFLOP/s): B = 1024, d = 24,
count = 10,000 (the end of a 9,000-step unsupervised phase): 73–197 ms;
B = 512: 60 ms; count = 100,000: 0.72 s. B-Pref's PyTorch code takes
0.31–0.67 s per step for the same job on this kind of machine.
"""

from __future__ import annotations

import flax
import jax
import jax.numpy as jnp


@flax.struct.dataclass
class RunningMeanStd:
  """Running mean/variance (B-Pref's ``TorchRunningMeanStd``).

  Attributes:
    mean, var: running moments (shape of one sample).
    count: effective number of samples (starts at ``epsilon``).
  """

  mean: jax.Array
  var: jax.Array
  count: jax.Array

  @property
  def std(self) -> jax.Array:
    return jnp.sqrt(self.var)


def init_running_stats(shape=(), epsilon: float = 1e-4) -> RunningMeanStd:
  """mean 0, var 1, count ε, as B-Pref."""
  return RunningMeanStd(mean=jnp.zeros(shape), var=jnp.ones(shape),
                        count=jnp.asarray(epsilon, jnp.float32))


def update_running_stats(stats: RunningMeanStd,
                         x: jax.Array) -> RunningMeanStd:
  """Merges a batch x (N, ...) (parallel-variance formula of Chan et al.).

  The batch variance is the unbiased one (``torch.var`` default), as B-Pref.
  """
  n = x.shape[0]
  batch_mean = jnp.mean(x, axis=0)
  batch_var = jnp.var(x, axis=0, ddof=1 if n > 1 else 0)
  delta = batch_mean - stats.mean
  total = stats.count + n
  mean = stats.mean + delta * n / total
  m2 = (stats.var * stats.count + batch_var * n
        + delta**2 * stats.count * n / total)
  return RunningMeanStd(mean=mean, var=m2 / total, count=total)


def _smallest(sq: jax.Array, n: int, group: int) -> jax.Array:
  """The n smallest values per row of sq (B, C), ascending; exact.

  The n smallest values lie in the n groups (of ``group`` columns) with the
  smallest minima, so a top-n over group minima, then over those n groups'
  n × group values, replaces a top-n over all C columns (faster on CPU).
  """
  rows, cols = sq.shape
  pad = (-cols) % group
  if pad:
    sq = jnp.pad(sq, ((0, 0), (0, pad)), constant_values=jnp.inf)
  groups = sq.reshape(rows, -1, group)
  n_groups = groups.shape[1]
  if n_groups <= n:
    candidates = sq
  else:
    _, best_groups = jax.lax.top_k(-groups.min(-1), n)
    candidates = jnp.take_along_axis(groups, best_groups[:, :, None], axis=1)
    candidates = candidates.reshape(rows, n * group)
  return -jax.lax.top_k(-candidates, n)[0]


def knn_distance(obs: jax.Array, buffer_obs: jax.Array, count: jax.Array, *,
                 k: int = 5, chunk_size: int = 4096,
                 group_size: int = 64) -> jax.Array:
  """(k+1)-th smallest L2 distance from each batch state to the buffer's.

  Args:
    obs: (B, d) batch states.
    buffer_obs: (capacity, d) replay-buffer states; rows ≥ ``count`` ignored.
    count: () number of valid rows.
    k: neighbours (the result is the (k+1)-th smallest distance).
    chunk_size: rows per chunk (memory B × chunk_size).
    group_size: column group of the exact two-stage selection.

  Returns:
    (B,) distances; 0 where fewer than k + 1 states are stored.
  """
  capacity = buffer_obs.shape[0]
  chunk = min(chunk_size, capacity)
  n_keep = k + 1
  obs = obs.astype(jnp.float32)
  obs_sq = jnp.sum(obs**2, axis=-1, keepdims=True)
  n_chunks = (jnp.minimum(count, capacity) + chunk - 1) // chunk

  def body(i, best):
    # The last chunk is shifted back to fit; rows an earlier chunk covered
    # (index < i·chunk) are masked so no state counts twice.
    start = jnp.minimum(i * chunk, capacity - chunk)
    rows = jax.lax.dynamic_slice_in_dim(buffer_obs, start, chunk, axis=0)
    rows = rows.astype(jnp.float32)
    index = start + jnp.arange(chunk)
    valid = (index >= i * chunk) & (index < count)
    cross = jnp.matmul(obs, rows.T, precision=jax.lax.Precision.HIGHEST)
    sq = jnp.maximum(obs_sq + jnp.sum(rows**2, -1)[None] - 2.0 * cross, 0.0)
    sq = jnp.where(valid[None], sq, jnp.inf)
    chunk_best = _smallest(sq, n_keep, group_size)
    return _smallest(jnp.concatenate([best, chunk_best], -1), n_keep, n_keep)

  init = jnp.full((obs.shape[0], n_keep), jnp.inf)
  best = jax.lax.fori_loop(0, n_chunks, body, init)
  kth = best[:, -1]
  return jnp.where(jnp.isfinite(kth), jnp.sqrt(kth), 0.0)


def state_entropy_reward(obs: jax.Array, buffer_obs: jax.Array,
                         count: jax.Array, stats: RunningMeanStd, *,
                         k: int = 5, chunk_size: int = 4096):
  """PEBBLE's intrinsic reward for a batch, and the updated normaliser.

  The running statistics are updated with this batch first, then the
  distances are divided by the running std (B-Pref order).

  Returns:
    (reward (B,), new stats).
  """
  distance = knn_distance(obs, buffer_obs, count, k=k, chunk_size=chunk_size)
  stats = update_running_stats(stats, distance)
  return distance / stats.std, stats


def rime_entropy_reward(distance: jax.Array, stats: RunningMeanStd):
  """RIME's intrinsic reward for SAC from k-NN distances (B,): the stats
  take the batch first, then clip((d − μ) / (3σ), −1, 1).

  Returns:
    (reward (B,), new stats).
  """
  stats = update_running_stats(stats, distance)
  reward = jnp.clip((distance - stats.mean) / (3.0 * stats.std), -1.0, 1.0)
  return reward, stats


def warm_start_target(distance: jax.Array, stats: RunningMeanStd,
                      low: jax.Array, high: jax.Array) -> jax.Array:
  """RIME's regression target for the reward model during the phase:
  ((d − μ)/σ) / max(|low − μ|, |high − μ|)/σ, with [low, high] the range of
  distances the SAC batches have seen, so the target of a state inside the
  range lies in [−1, 1] like r̂. σ cancels: (d − μ) / max(|low − μ|,
  |high − μ|) (floored at 1e-8)."""
  scale = jnp.maximum(jnp.abs(low - stats.mean), jnp.abs(high - stats.mean))
  return (distance - stats.mean) / jnp.maximum(scale, 1e-8)

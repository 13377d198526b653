"""Fixed-capacity replay buffer in JAX: jittable insert, sample and relabel.

The buffer stores the true reward (for the SAC upper bound and for analysis)
and a separate ``reward`` slot that a learned reward overwrites in place
(:func:`relabel`) whenever the reward model changes.
"""

from __future__ import annotations

from typing import Callable

import flax
import jax
import jax.numpy as jnp

from mrn_jax.rl.sac import Transition


@flax.struct.dataclass
class ReplayBuffer:
  """Ring buffer of transitions; entries at index ≥ ``size`` are unused.

  Attributes:
    obs, action, next_obs: (capacity, ·) arrays.
    true_reward: (capacity,) the environment's reward.
    reward: (capacity,) the reward SAC learns from (relabelled in place).
    terminal: (capacity,) 1 where the episode truly terminated.
    truncation: (capacity,) 1 where it hit the time limit (bootstraps).
    position: next write index.
    size: number of valid entries (≤ capacity).
  """

  obs: jax.Array
  action: jax.Array
  next_obs: jax.Array
  true_reward: jax.Array
  reward: jax.Array
  terminal: jax.Array
  truncation: jax.Array
  position: jax.Array
  size: jax.Array

  @property
  def capacity(self) -> int:
    return self.obs.shape[0]


def init(capacity: int, obs_size: int, action_size: int) -> ReplayBuffer:
  """An empty buffer of ``capacity`` transitions."""
  if capacity < 1:
    raise ValueError(f"replay capacity must be >= 1, got {capacity}")
  zeros = lambda *shape: jnp.zeros(shape, jnp.float32)
  return ReplayBuffer(
      obs=zeros(capacity, obs_size), action=zeros(capacity, action_size),
      next_obs=zeros(capacity, obs_size), true_reward=zeros(capacity),
      reward=zeros(capacity), terminal=zeros(capacity),
      truncation=zeros(capacity), position=jnp.zeros((), jnp.int32),
      size=jnp.zeros((), jnp.int32))


def insert(buffer: ReplayBuffer, obs, action, next_obs, true_reward, reward,
           terminal, truncation, valid=True) -> ReplayBuffer:
  """Writes a batch of N transitions (leading axis N) at the ring position;
  with ``valid`` (traced) false, writes nothing."""
  n = obs.shape[0]
  idx = (buffer.position + jnp.arange(n)) % buffer.capacity
  if valid is True:
    put = lambda dst, src: dst.at[idx].set(src.astype(dst.dtype))
  else:
    put = lambda dst, src: dst.at[idx].set(
        jnp.where(valid, src.astype(dst.dtype), dst[idx]))
    n = jnp.where(valid, n, 0)
  return buffer.replace(
      obs=put(buffer.obs, obs), action=put(buffer.action, action),
      next_obs=put(buffer.next_obs, next_obs),
      true_reward=put(buffer.true_reward, true_reward),
      reward=put(buffer.reward, reward), terminal=put(buffer.terminal, terminal),
      truncation=put(buffer.truncation, truncation),
      position=(buffer.position + n) % buffer.capacity,
      size=jnp.minimum(buffer.size + n, buffer.capacity))


def sample_indices(buffer: ReplayBuffer, key, batch_size: int) -> jax.Array:
  """Uniform indices over the valid entries (with replacement)."""
  return jax.random.randint(key, (batch_size,), 0, jnp.maximum(buffer.size, 1))


def gather(buffer: ReplayBuffer, idx, discount: float,
           use_true_reward: bool = False) -> Transition:
  """The transitions at ``idx``; ``discount`` = γ·(1 − terminal)."""
  reward = buffer.true_reward if use_true_reward else buffer.reward
  return Transition(obs=buffer.obs[idx], action=buffer.action[idx],
                    next_obs=buffer.next_obs[idx], reward=reward[idx],
                    discount=discount * (1.0 - buffer.terminal[idx]))


def sample(buffer: ReplayBuffer, key, batch_size: int, discount: float,
           use_true_reward: bool = False) -> Transition:
  """A uniform batch of transitions."""
  return gather(buffer, sample_indices(buffer, key, batch_size), discount,
                use_true_reward)


def relabel(buffer: ReplayBuffer, reward_fn: Callable, chunk_size: int = 4096,
            active=True) -> ReplayBuffer:
  """Recomputes ``buffer.reward`` with ``reward_fn(obs, action) -> (n,)``.

  Runs ``ceil(size / chunk_size)`` chunks in a ``fori_loop`` of dynamic
  slices, so memory stays bounded and the cost grows with the stored
  transitions, not the capacity (no copy of the buffer either). The last
  chunk is moved back to end at the capacity when it would run past it; it
  then recomputes a few entries, to the same values. With ``active``
  (traced) false the loop runs no chunk: inside a ``lax.scan`` this is a
  relabel "only where due" that keeps the buffer in place, where a
  ``lax.cond`` or ``lax.switch`` branch that writes it makes XLA copy the
  whole reward column every iteration.
  """
  capacity = buffer.capacity
  chunk = min(chunk_size, capacity)

  def one(i, rewards):
    start = jnp.minimum(i * chunk, capacity - chunk)
    obs = jax.lax.dynamic_slice_in_dim(buffer.obs, start, chunk)
    action = jax.lax.dynamic_slice_in_dim(buffer.action, start, chunk)
    new = reward_fn(obs, action).astype(rewards.dtype)
    return jax.lax.dynamic_update_slice_in_dim(rewards, new, start, 0)

  num_chunks = jnp.where(active, (buffer.size + chunk - 1) // chunk, 0)
  with jax.named_scope("relabel"):
    rewards = jax.lax.fori_loop(0, num_chunks, one, buffer.reward)
  return buffer.replace(reward=rewards)

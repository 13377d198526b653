"""Episode store: the last ``max_episodes`` episodes, queries are drawn from it.

Fixed-length episodes only (all ``num_envs`` envs start and end together, as
with the registry's time-limit wrapper and no early termination). Every env
step writes the transition of each env straight into that env's slot of the
ring; the slots being written are not counted until the episode ends. The ring
has ``max_episodes + num_envs`` slots, so the episodes being written never
overwrite one of the ``max_episodes`` committed ones that can be sampled.
"""

from __future__ import annotations

import flax
import jax
import jax.numpy as jnp


@flax.struct.dataclass
class EpisodeStore:
  """Ring of whole episodes.

  Attributes:
    obs: (slots, episode_length, obs_size) observation each action was taken in.
    action: (slots, episode_length, action_size).
    reward: (slots, episode_length) true reward (read only by the teacher).
    render_state: (slots, episode_length, k) what rendering the step each
      action was taken in needs (``mrn_jax.human.teacher.render_state``:
      qpos, then Meta-world's scene), for a person to see segments; None
      when not recorded.
    write_slot: () int32, first slot of the episodes being written.
    step: () int32, time index within the episodes being written.
    num_committed: () int32, episodes ever completed.
    max_episodes: how many of the latest episodes are kept (static).
    num_envs: envs written per step (static).
  """

  obs: jax.Array
  action: jax.Array
  reward: jax.Array
  write_slot: jax.Array
  step: jax.Array
  num_committed: jax.Array
  max_episodes: int = flax.struct.field(pytree_node=False)
  num_envs: int = flax.struct.field(pytree_node=False)
  render_state: jax.Array | None = None

  @property
  def episode_length(self) -> int:
    return self.obs.shape[1]

  @property
  def num_slots(self) -> int:
    return self.obs.shape[0]

  @property
  def num_stored(self) -> jax.Array:
    """Committed episodes available for sampling (≤ max_episodes)."""
    return jnp.minimum(self.num_committed, self.max_episodes)


@flax.struct.dataclass
class SegmentPairs:
  """P pairs of H-step segments with their true rewards.

  Attributes:
    obs0, obs1: (P, H, obs_size).
    action0, action1: (P, H, action_size).
    reward0, reward1: (P, H) true rewards (for the teacher).
    render_state0, render_state1: (P, H, k) what rendering them needs, or
      None when the store does not record it.
  """

  obs0: jax.Array
  action0: jax.Array
  reward0: jax.Array
  obs1: jax.Array
  action1: jax.Array
  reward1: jax.Array
  render_state0: jax.Array | None = None
  render_state1: jax.Array | None = None


def init_episode_store(num_envs: int, episode_length: int, obs_size: int,
                       action_size: int, max_episodes: int = 100,
                       render_size: int = 0) -> EpisodeStore:
  """An empty store (memory: (max_episodes + num_envs) × episode_length ×
  (obs_size + action_size + 1 + render_size) floats); ``render_size`` > 0
  also records what rendering each step needs."""
  if min(num_envs, episode_length, max_episodes) < 1:
    raise ValueError("num_envs, episode_length and max_episodes must be >= 1")
  slots = max_episodes + num_envs
  return EpisodeStore(
      obs=jnp.zeros((slots, episode_length, obs_size)),
      action=jnp.zeros((slots, episode_length, action_size)),
      reward=jnp.zeros((slots, episode_length)),
      write_slot=jnp.zeros((), jnp.int32),
      step=jnp.zeros((), jnp.int32),
      num_committed=jnp.zeros((), jnp.int32),
      max_episodes=max_episodes, num_envs=num_envs,
      render_state=(jnp.zeros((slots, episode_length, render_size))
                    if render_size
            else None))


def add_step(store: EpisodeStore, obs: jax.Array, action: jax.Array,
             true_reward: jax.Array, render_state: jax.Array | None = None
             ) -> EpisodeStore:
  """Records one env step of every env; commits the episodes at their end.

  Args:
    store: the store.
    obs: (num_envs, obs_size), the observation the action was taken in.
    action: (num_envs, action_size).
    true_reward: (num_envs,).
    render_state: (num_envs, k) what rendering ``obs``'s state needs;
      required when the store records it, ignored otherwise.

  Returns:
    The updated store. After ``episode_length`` calls since the last commit the
    ``num_envs`` episodes become sampleable.
  """
  slots = (store.write_slot + jnp.arange(store.num_envs)) % store.num_slots
  t = store.step
  ends = t + 1 >= store.episode_length
  if store.render_state is not None:
    if render_state is None:
      raise ValueError("this episode store records render states: pass "
                       "add_step(render_state=)")
    store = store.replace(
        render_state=store.render_state.at[slots, t].set(render_state))
  return store.replace(
      obs=store.obs.at[slots, t].set(obs),
      action=store.action.at[slots, t].set(action),
      reward=store.reward.at[slots, t].set(true_reward),
      step=jnp.where(ends, 0, t + 1),
      write_slot=jnp.where(
          ends, (store.write_slot + store.num_envs) % store.num_slots,
          store.write_slot),
      num_committed=store.num_committed + jnp.where(ends, store.num_envs, 0))


def _recent_slots(store: EpisodeStore, age: jax.Array) -> jax.Array:
  """Slot of the committed episode ``age`` places before the newest (age 0)."""
  return (store.write_slot - 1 - age) % store.num_slots


def recent_mean_return(store: EpisodeStore, n: int = 10) -> jax.Array:
  """Mean true return of the last ``min(n, num_stored)`` episodes (0 if none).

  This feeds the teacher's margin (B-Pref's: the last 10 training episodes).
  """
  age = jnp.arange(n)
  returns = store.reward[_recent_slots(store, age)].sum(-1)
  used = age < store.num_stored
  return jnp.sum(jnp.where(used, returns, 0.0)) / jnp.maximum(used.sum(), 1)


def sample_segments(store: EpisodeStore, key: jax.Array, n: int,
                    segment_length: int, num_recent: int | None = None):
  """``n`` random windows of ``segment_length`` steps from stored episodes.

  Episode and start are drawn uniformly and independently per segment, the
  episode among the latest ``min(num_recent, num_stored)`` (all stored ones
  for ``num_recent`` None). Requires ``store.num_stored ≥ 1`` (otherwise the
  windows are empty slots).

  Returns:
    (obs (n, H, d), action (n, H, a), reward (n, H), render_state (n, H, k)
    or None).
  """
  if segment_length > store.episode_length:
    raise ValueError(f"segment_length {segment_length} > episode length "
                     f"{store.episode_length}")
  ep_key, start_key = jax.random.split(key)
  eligible = store.num_stored if num_recent is None else jnp.minimum(
      store.num_stored, num_recent)
  age = jax.random.randint(ep_key, (n,), 0, jnp.maximum(eligible, 1))
  episode = _recent_slots(store, age)
  start = jax.random.randint(start_key, (n,), 0,
                             store.episode_length - segment_length + 1)
  t = start[:, None] + jnp.arange(segment_length)[None, :]
  e = episode[:, None]
  render = None if store.render_state is None else store.render_state[e, t]
  return store.obs[e, t], store.action[e, t], store.reward[e, t], render


def sample_segment_pairs(store: EpisodeStore, key: jax.Array, n: int,
                         segment_length: int,
                         num_recent: int | None = None) -> SegmentPairs:
  """``n`` pairs of independent random windows (B-Pref ``get_queries``),
  from the latest ``num_recent`` episodes (None: all stored)."""
  key0, key1 = jax.random.split(key)
  obs0, action0, reward0, render0 = sample_segments(store, key0, n,
                                                     segment_length,
                                                     num_recent)
  obs1, action1, reward1, render1 = sample_segments(store, key1, n,
                                                     segment_length,
                                                     num_recent)
  return SegmentPairs(obs0=obs0, action0=action0, reward0=reward0,
                      obs1=obs1, action1=action1, reward1=reward1,
                      render_state0=render0, render_state1=render1)

"""Training wrappers: episode limit with truncation, vmap, auto-reset.

All three keep MuJoCo Playground's ``MjxEnv`` interface (they subclass its
``Wrapper``), so a wrapped env is still a Playground env.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from mujoco_playground._src import wrapper as playground_wrapper


class EpisodeWrapper(playground_wrapper.Wrapper):
  """Ends episodes after ``episode_length`` env steps and repeats actions.

  ``state.done`` is 1 when the episode ended (termination or time limit);
  ``state.info["truncation"]`` is 1 when it ended by the time limit only, so
  learners bootstrap through truncation but not through termination.
  """

  def __init__(self, env, episode_length: int, action_repeat: int = 1):
    super().__init__(env)
    if episode_length < 1 or action_repeat < 1:
      raise ValueError("episode_length and action_repeat must be >= 1")
    self.episode_length = episode_length
    self.action_repeat = action_repeat

  def reset(self, rng):
    state = self.env.reset(rng)
    info = dict(state.info, steps=jnp.zeros((), jnp.int32),
                truncation=jnp.zeros(()))
    return state.replace(info=info, done=jnp.zeros(()))

  def step(self, state, action):
    # The episode being stepped is live: the inner env's ``done`` must mean
    # "terminated in this step", never an earlier step's end (after an
    # auto-reset the incoming state still carries the last episode's done).
    state = state.replace(done=jnp.zeros_like(state.done))

    def repeat(carry, _):
      s, total = carry
      s = self.env.step(s, action)
      return (s, total + s.reward), None

    if self.action_repeat == 1:
      inner = self.env.step(state, action)
      reward = inner.reward
    else:
      (inner, reward), _ = jax.lax.scan(
          repeat, (state, jnp.zeros(())), None, length=self.action_repeat)
    steps = state.info["steps"] + 1
    terminated = inner.done.astype(jnp.float32)
    truncated = jnp.where(steps >= self.episode_length, 1.0 - terminated, 0.0)
    info = dict(inner.info, steps=steps, truncation=truncated)
    return inner.replace(reward=reward, done=jnp.maximum(terminated, truncated),
                         info=info)


class VmapWrapper(playground_wrapper.Wrapper):
  """Steps ``num_envs`` copies in one ``vmap``; ``reset`` takes one key.

  With ``group_size < num_envs`` the envs step as a ``lax.map`` over groups
  of ``group_size`` (a divisor of ``num_envs``), each group one ``vmap``. On
  CPU the registry uses this to keep MJX's batched Cholesky below the batch
  that jaxlib 0.10.2 fans out into XLA's thread pool (see
  :mod:`mrn_jax.lapack_check`), where concurrent calls can deadlock.

  The batched reset and step are each one ``jax.jit``: a program calls them
  at several sites (the first reset, the auto-reset inside every step), and
  MJX's physics is most of a task's trace and compile time. Under ``jit``
  each is traced once per shape and lowered as one function that every site
  calls, not inlined once per site.
  """

  def __init__(self, env, num_envs: int, group_size: int | None = None):
    super().__init__(env)
    self.num_envs = num_envs
    self.group_size = num_envs if group_size is None else group_size
    if self.group_size < 1 or num_envs % self.group_size:
      raise ValueError(f"group_size {group_size} must divide num_envs "
                       f"{num_envs}")
    self._reset = jax.jit(lambda keys: self._map(self.env.reset, keys))
    self._step = jax.jit(lambda s, a: self._map(self.env.step, s, a))

  def reset(self, rng):
    return self._reset(jax.random.split(rng, self.num_envs))

  def step(self, state, action):
    return self._step(state, action)

  def _map(self, fn, *args):
    if self.group_size == self.num_envs:
      return jax.vmap(fn)(*args)
    groups = self.num_envs // self.group_size
    split = lambda x: x.reshape((groups, self.group_size) + x.shape[1:])
    out = jax.lax.map(lambda a: jax.vmap(fn)(*a),
                      jax.tree.map(split, args))
    return jax.tree.map(lambda x: x.reshape((self.num_envs,) + x.shape[2:]),
                        out)


class AutoResetWrapper(playground_wrapper.Wrapper):
  """Resets finished episodes with a fresh random draw.

  The reset runs under a batch-level ``lax.cond``, so it costs nothing on the
  steps where no episode ended (with fixed-length episodes all envs end
  together). The last observation of a finished episode is kept in
  ``info["terminal_obs"]`` for the replay buffer; ``reward``, ``done``,
  ``metrics`` and ``info["truncation"]`` stay those of the transition that
  ended it.

  Under an enclosing ``vmap`` (the trainer's seed axis) that predicate is
  batched, and a ``cond`` with a batched predicate becomes a ``select`` that
  computes the reset on every step: 20× slower for cheetah_run, whose reset
  runs 200 physics steps. ``shared_axes`` names such vmap axes: the
  predicate is reduced over them (``lax.psum``), so the ``cond`` stays a
  ``cond`` and resets all members when any member's episode ended. A member
  whose envs did not finish keeps its state and its reset key, so each
  member's trajectory is the one it would have had alone.
  """

  def __init__(self, env, shared_axes: tuple[str, ...] = ()):
    super().__init__(env)
    self.shared_axes = tuple(shared_axes)

  def reset(self, rng):
    rng, reset_rng = jax.random.split(rng)
    state = self.env.reset(rng)
    info = dict(state.info, terminal_obs=state.obs, reset_rng=reset_rng)
    return state.replace(info=info)

  def step(self, state, action):
    reset_rng = state.info["reset_rng"]
    inner_info = {k: v for k, v in state.info.items()
                  if k not in ("terminal_obs", "reset_rng")}
    stepped = self.env.step(state.replace(info=inner_info), action)
    done = stepped.done > 0

    def fresh(rng):
      rng, sub = jax.random.split(rng)
      return self.env.reset(sub), rng

    def keep(rng):
      return stepped, rng

    any_done = jnp.any(done)
    shared = any_done
    if self.shared_axes:  # unbatched over the named vmap axes
      shared = jax.lax.psum(any_done.astype(jnp.int32), self.shared_axes) > 0
    first, next_rng = jax.lax.cond(shared, fresh, keep, reset_rng)
    reset_rng = jnp.where(any_done, next_rng, reset_rng)

    def pick(new, old):
      mask = done.reshape(done.shape + (1,) * (old.ndim - done.ndim))
      return jnp.where(mask, new, old)

    data = jax.tree.map(pick, first.data, stepped.data)
    obs = jax.tree.map(pick, first.obs, stepped.obs)
    info = jax.tree.map(pick, first.info, stepped.info)
    info = dict(info, truncation=stepped.info["truncation"],
                terminal_obs=stepped.obs, reset_rng=reset_rng)
    return stepped.replace(data=data, obs=obs, info=info)

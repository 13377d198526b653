"""What both trainer families build alike from a config: the envs and their
sizes, the seeds, the placement over devices, and the jitted chunk and
evaluation over them."""

from __future__ import annotations

import dataclasses
from typing import Any, Callable

import jax
import jax.numpy as jnp
import numpy as np

from mrn_jax import chunks, devices as devices_lib, envs
from mrn_jax import seeds as seeds_lib

EVAL_SEED_OFFSET = 1_000_003


def eval_key(seed: int, step: int) -> jax.Array:
  """The key of the evaluation at ``step``: a pure function of (seed, step),
  so a resumed run evaluates exactly like an uninterrupted one."""
  return jax.random.fold_in(jax.random.PRNGKey(seed + EVAL_SEED_OFFSET), step)


@dataclasses.dataclass(frozen=True, eq=False)
class RunShape:
  """What a run's parts built beside the learner (its reward phases) need
  to know of it, handed to them instead of the trainer.

  Attributes:
    config: the experiment config.
    obs_size, action_size: the task's sizes.
    episode_length: the task's episode length.
    seeds: the seeds trained side by side in one program, ``config.seed``
      upwards.
    placement: the seed (or env) axis over the local devices.
  """

  config: Any
  obs_size: int
  action_size: int
  episode_length: int
  seeds: list[int]
  placement: devices_lib.Placement

  @property
  def num_seeds(self) -> int:
    return len(self.seeds)


class RunSetup:
  """The envs, sizes, seeds and placement of a run; a family's trainer
  builds on it and installs its programs with :meth:`install_programs`.

  The trainer adds what the host loop (:mod:`mrn_jax.runner`) and rendering
  call: ``init_state(key)``, ``eval_args(ts, keys)`` (the arguments of
  :attr:`evaluate`, policy parameters first), ``eval_policy(params, obs)``
  and ``reward_phases`` (:mod:`mrn_jax.reward_phases`).

  Attributes:
    shape: the run's :class:`RunShape`; its fields (``config``,
      ``obs_size``, ``action_size``, ``episode_length``, ``seeds``,
      ``placement``) and ``num_seeds`` read as the setup's own.
    env: the ``num_envs`` training envs (auto-reset; seeds share its
      decision, so its cond stays a cond under the seed vmap: a select would
      run cheetah_run's 200-step reset on every step).
    eval_env: the ``num_eval_episodes`` evaluation envs (no auto-reset).
  """

  def __init__(self, config):
    overrides = dict(config.env_overrides)
    num_seeds = int(config.get("num_seeds", 1))
    self.env = envs.make(
        config.task, num_envs=config.num_envs,
        reset_shared_axes=(seeds_lib.SEED_AXIS,) if num_seeds > 1 else (),
        **overrides)
    self.eval_env = envs.make(config.task, num_envs=config.num_eval_episodes,
                              auto_reset=False, **overrides)
    self.shape = RunShape(
        config=config, obs_size=int(np.prod(self.env.observation_size)),
        action_size=int(self.env.action_size),
        episode_length=int(
            envs.task_config(config.task, **overrides).episode_length),
        seeds=[config.seed + i for i in range(num_seeds)],
        placement=devices_lib.Placement(
            num_seeds, config.num_envs,
            devices_lib.local_devices(config.get("num_devices", 0))))

  config = property(lambda self: self.shape.config)
  obs_size = property(lambda self: self.shape.obs_size)
  action_size = property(lambda self: self.shape.action_size)
  episode_length = property(lambda self: self.shape.episode_length)
  seeds = property(lambda self: self.shape.seeds)
  num_seeds = property(lambda self: self.shape.num_seeds)
  placement = property(lambda self: self.shape.placement)

  def install_programs(self, chunk: Callable, evaluate: Callable) -> None:
    """Sets :attr:`train_chunk` (``chunk(ts) -> (ts, metrics)``, jitted over
    the placement, its state donated) and :attr:`evaluate` (jitted), each
    vmapped over the seed axis when there are several seeds."""
    seeded = self.num_seeds > 1  # one program over a leading seed axis
    self.evaluate = jax.jit(jax.vmap(evaluate) if seeded else evaluate)
    chunk = seeds_lib.over_seeds(chunk) if seeded else chunk
    self.train_chunk = jax.jit(self.placement.wrap(chunk), donate_argnums=0)

  def init_run_state(self):
    """The run's initial state: ``init_state`` of ``config.seed``, or with
    ``num_seeds`` > 1 those of every seed, stacked on a leading axis
    (:mod:`mrn_jax.seeds`), each the state a separate run would start from,
    placed on the devices."""
    states = [self.init_state(jax.random.PRNGKey(s)) for s in self.seeds]
    ts = states[0] if self.num_seeds == 1 else seeds_lib.stack(states)
    return self.placement.put(ts)

  def eval_keys(self, step: int):
    """The key(s) of the evaluation at ``step`` (one per seed if seeded)."""
    keys = [eval_key(s, step) for s in self.seeds]
    return keys[0] if self.num_seeds == 1 else jnp.stack(keys)

  def run_eval(self, ts, step: int) -> list[dict]:
    """The evaluation at ``step``: one host metrics dict per seed."""
    metrics = self.evaluate(*self.eval_args(ts, self.eval_keys(step)))
    return chunks.host_metrics(metrics, self.num_seeds)

"""The trainer: phases, jitted chunks, evaluation, logging, checkpoints.

The whole run is one pytree, :class:`TrainState`. Each jitted chunk is a
``lax.scan`` over ``log_frequency / num_envs`` iterations of
(act → env step → insert → update); Python only drives phases (feedback
sessions), evaluation, logging and checkpoints. The update an iteration runs
is chosen inside the scan by ``lax.switch`` on the step count (seed: none;
PEBBLE's unsupervised phase: state-entropy SAC; then SAC on the buffer's
reward, or MRN's bilevel step every ``num_meta_steps``), so one program is
compiled per run.
"""

from __future__ import annotations

import os
import time
from typing import Any, Callable

import flax
import jax
import jax.numpy as jnp
import numpy as np

from mrn_jax import config as config_lib
from mrn_jax import envs, evaluation, replay
from mrn_jax.rl import sac as sac_lib

NUM_RECENT_RETURNS = 10  # training episodes averaged for the teacher's margin


@flax.struct.dataclass
class TrainState:
  """Everything a run carries; checkpointed and resumed whole.

  Attributes:
    sac: the SAC learner.
    buffer: the replay buffer.
    env_state: the batched environment state.
    key: the run's PRNG key.
    env_steps: environment steps taken so far (all envs together).
    episode_return: (num_envs,) true return of the running episodes.
    recent_returns: true returns of the last finished training episodes.
    num_episodes: finished training episodes.
    pbrl: the preference learner (PEBBLE/MRN), ``None`` for SAC.
  """

  sac: sac_lib.SACState
  buffer: replay.ReplayBuffer
  env_state: Any
  key: jax.Array
  env_steps: jax.Array
  episode_return: jax.Array
  recent_returns: jax.Array
  num_episodes: jax.Array
  pbrl: Any = None


def switch_with_metrics(index, branches, *operands):
  """``lax.switch`` whose branches may return different metric keys.

  Each branch returns ``(state, metrics)``. Returns ``(state, metrics,
  present)``: missing keys are filled with 0 and ``present[k]`` is 1 where
  the taken branch produced ``k``, so means count only those iterations.
  """
  shapes = [jax.eval_shape(b, *operands)[1] for b in branches]
  keys = sorted(set().union(*[s.keys() for s in shapes]))

  def full(branch, produced):
    def run(*args):
      state, metrics = branch(*args)
      values = {k: jnp.asarray(metrics.get(k, 0.0), jnp.float32) for k in keys}
      present = {k: jnp.float32(k in produced) for k in keys}
      return state, values, present
    return run

  return jax.lax.switch(
      index, [full(b, set(s)) for b, s in zip(branches, shapes)], *operands)


def present_mean(metrics, present):
  """Means of stacked per-iteration metrics over the iterations that
  produced them."""
  return {k: (v * present[k]).sum() / jnp.maximum(present[k].sum(), 1.0)
          for k, v in metrics.items()}


class Trainer:
  """Builds every pure function of a run from a validated config."""

  def __init__(self, config):
    config_lib.validate(config)
    self.config = config
    self.task_config = envs.task_config(config.task,
                                        **dict(config.env_overrides))
    self.episode_length = int(self.task_config.episode_length)
    self.env = envs.make(config.task, num_envs=config.num_envs,
                         **dict(config.env_overrides))
    self.eval_env = envs.make(config.task, num_envs=config.num_eval_episodes,
                              auto_reset=False, **dict(config.env_overrides))
    self.obs_size = int(np.prod(self.env.observation_size))
    self.action_size = int(self.env.action_size)
    s = config.sac
    self.sac = sac_lib.SAC(sac_lib.SACConfig(
        obs_size=self.obs_size, action_size=self.action_size,
        hidden_sizes=(s.hidden_dim,) * s.hidden_depth, actor_lr=s.actor_lr,
        critic_lr=s.critic_lr, alpha_lr=s.alpha_lr,
        init_temperature=s.init_temperature, discount=s.discount, tau=s.tau,
        target_update_period=s.target_update_period,
        actor_update_period=s.actor_update_period, log_std_min=s.log_std_min,
        log_std_max=s.log_std_max))
    self.capacity = config_lib.replay_capacity(config)
    self.iterations_per_chunk = config.log_frequency // config.num_envs
    self.evaluate = jax.jit(evaluation.make_evaluator(
        self.eval_env, self.sac.deterministic_action, self.episode_length))
    self.train_chunk = jax.jit(self._chunk, donate_argnums=0)
    self.pbrl = None
    if config_lib.is_pbrl(config):
      from mrn_jax import pbrl_trainer  # the preference learning phases
      self.pbrl = pbrl_trainer.PbRLPhases(self)

  # -- state ---------------------------------------------------------------
  def init_state(self, key) -> TrainState:
    sac_key, env_key, pbrl_key, key = jax.random.split(key, 4)
    n = self.config.num_envs
    ts = TrainState(
        sac=self.sac.init(sac_key),
        buffer=replay.init(self.capacity, self.obs_size, self.action_size),
        env_state=jax.jit(self.env.reset)(env_key),
        key=key,
        env_steps=jnp.zeros((), jnp.int32),
        episode_return=jnp.zeros((n,)),
        recent_returns=jnp.zeros((NUM_RECENT_RETURNS,)),
        num_episodes=jnp.zeros((), jnp.int32),
        pbrl=None if self.pbrl is None else self.pbrl.init(pbrl_key))
    # Distinct, strongly typed buffers for every leaf (target = critic at
    # init; weakly typed env fields), so the chunk can donate the whole state
    # and its output matches its input without a recompile.
    return jax.tree.map(lambda x: jnp.array(x, dtype=x.dtype, copy=True), ts)

  # -- one iteration -------------------------------------------------------
  def _act(self, ts: TrainState, key):
    """Uniform random actions during seed steps, then the stochastic policy."""
    act_key, rand_key = jax.random.split(key)
    obs = ts.env_state.obs
    policy_action, _ = self.sac.sample_action(ts.sac.actor_params, obs,
                                              act_key)
    random_action = jax.random.uniform(rand_key, policy_action.shape,
                                       minval=-1.0, maxval=1.0)
    seeding = ts.env_steps < self.config.num_seed_steps
    return jnp.where(seeding, random_action, policy_action)

  def _env_step(self, ts: TrainState, key) -> TrainState:
    obs = ts.env_state.obs
    action = self._act(ts, key)
    env_state = self.env.step(ts.env_state, action)
    truncation = env_state.info["truncation"]
    terminal = env_state.done * (1.0 - truncation)
    true_reward = env_state.reward
    if self.pbrl is None:
      stored_reward = true_reward
    else:
      stored_reward = self.pbrl.reward_for_insert(ts, obs, action)
    buffer = replay.insert(ts.buffer, obs, action,
                           env_state.info["terminal_obs"], true_reward,
                           stored_reward, terminal, truncation)
    # Episode bookkeeping for logging and the teacher's margin.
    episode_return = ts.episode_return + true_reward
    done = env_state.done > 0
    finished = jnp.where(done, episode_return, 0.0).sum()
    num_done = done.sum()

    def push(recent):
      return jnp.roll(recent, 1).at[0].set(finished / num_done)

    recent = jax.lax.cond(num_done > 0, push, lambda r: r, ts.recent_returns)
    pbrl = ts.pbrl
    if self.pbrl is not None:
      pbrl = self.pbrl.record_step(pbrl, obs, action, true_reward, done)
    return ts.replace(
        env_state=env_state, buffer=buffer,
        episode_return=jnp.where(done, 0.0, episode_return),
        recent_returns=recent, num_episodes=ts.num_episodes + num_done,
        pbrl=pbrl)

  def sac_updates(self, ts: TrainState, key, use_true_reward: bool,
                  num_updates: int | None = None):
    """``num_updates`` (default ``updates_per_step``) ordinary SAC updates."""
    cfg = self.config

    def one(sac_state, k):
      sample_key, update_key = jax.random.split(k)
      batch = replay.sample(ts.buffer, sample_key, cfg.batch_size,
                            cfg.sac.discount, use_true_reward)
      return self.sac.update(sac_state, batch, update_key)

    keys = jax.random.split(key, num_updates or cfg.updates_per_step)
    sac_state, metrics = jax.lax.scan(one, ts.sac, keys)
    return ts.replace(sac=sac_state), jax.tree.map(jnp.mean, metrics)

  def _update(self, ts: TrainState, key):
    """The update of this iteration, chosen by phase; returns a mask too."""
    step = ts.env_steps
    seeding = step < self.config.num_seed_steps
    if self.pbrl is None:
      branches = [lambda t, k: (t, {}),
                  lambda t, k: self.sac_updates(t, k, use_true_reward=True)]
      index = jnp.where(seeding, 0, 1)
    else:
      branches, index = self.pbrl.update_branches(ts)
    ts, metrics, present = switch_with_metrics(index, branches, ts, key)
    return ts, metrics, present, (index > 0).astype(jnp.float32)

  def _iteration(self, ts: TrainState, _):
    key, env_key, update_key = jax.random.split(ts.key, 3)
    ts = self._env_step(ts.replace(key=key), env_key)
    ts, metrics, present, updated = self._update(ts, update_key)
    ts = ts.replace(env_steps=ts.env_steps + self.config.num_envs)
    return ts, (metrics, present, updated)

  def _chunk(self, ts: TrainState):
    ts, (metrics, present, updated) = jax.lax.scan(
        self._iteration, ts, None, length=self.iterations_per_chunk)
    metrics = present_mean(metrics, present)
    if "meta/outer_loss" in present:
      metrics["meta/steps"] = present["meta/outer_loss"].sum()
    metrics["training/updates_fraction"] = updated.mean()
    metrics["training/episode_return_recent"] = ts.recent_returns[0]
    if ts.pbrl is not None:
      metrics.update(self.pbrl.chunk_metrics(ts))
    return ts, metrics

  # -- evaluation ----------------------------------------------------------
  def run_eval(self, ts: TrainState, key) -> dict:
    return self.evaluate(ts.sac.actor_params, key)


def _host(metrics) -> dict:
  return {k: float(v) for k, v in jax.device_get(metrics).items()}


def train(config, workdir: str, *, progress_bar=None,
          on_log: Callable | None = None) -> dict:
  """Runs a whole experiment and writes its run directory.

  Args:
    config: an experiment config (``experiments/configs/*.py``).
    workdir: run directory (config.json, metrics.csv, tb/, checkpoints/).
    progress_bar: overrides ``config.progress_bar``.
    on_log: optional callback ``(step, metrics)`` after every log row.

  Returns:
    The last logged metrics (with the final evaluation).
  """
  from mrn_jax import checkpoint, logger as logger_lib

  trainer = Trainer(config)
  bar = config.progress_bar if progress_bar is None else progress_bar
  ckpt = checkpoint.Checkpointer(os.path.join(workdir, "checkpoints"))
  ts = trainer.init_state(jax.random.PRNGKey(config.seed))
  eval_key = jax.random.PRNGKey(config.seed + 1_000_003)
  restored = ckpt.restore_latest(ts)
  if restored is not None:
    ts = restored
  step = int(ts.env_steps)
  log = logger_lib.RunLogger(workdir, config, config.num_train_steps, bar,
                             resume_step=step if restored is not None else None)
  eval_key = jax.random.fold_in(eval_key, step)
  last = {}
  if step == 0:
    last = _host(trainer.run_eval(ts, eval_key))
    log.write(0, last)
  try:
    while step < config.num_train_steps:
      extra = {}
      if trainer.pbrl is not None:
        ts, extra = trainer.pbrl.before_chunk(ts, step)
      start = time.perf_counter()
      ts, metrics = trainer.train_chunk(ts)
      metrics = _host(metrics)
      elapsed = time.perf_counter() - start
      step += config.log_frequency
      metrics["training/steps_per_s"] = config.log_frequency / elapsed
      metrics.update(extra)
      if step % config.eval_frequency == 0 or step == config.num_train_steps:
        eval_key, k = jax.random.split(eval_key)
        metrics.update(_host(trainer.run_eval(ts, k)))
      log.write(step, metrics)
      log.advance(config.log_frequency, metrics["training/steps_per_s"])
      last = metrics
      if on_log is not None:
        on_log(step, metrics)
      if (config.checkpoint_frequency and
          step % config.checkpoint_frequency == 0):
        ckpt.save(step, ts)
  finally:
    log.close()
  ckpt.save(step, ts)
  return last

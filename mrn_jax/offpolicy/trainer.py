"""The SAC family's trainer: its state, its jitted chunk and evaluation.

The whole run is one pytree, :class:`TrainState`. Each jitted chunk is a
``lax.scan`` over ``log_frequency / num_envs`` iterations of
(update → act → env step → insert), the official scripts' order; the host
loop (:mod:`mrn_jax.runner`) only drives phases (feedback sessions),
evaluation, logging and checkpoints. The update an iteration runs is chosen
inside the scan by ``lax.switch`` on the step count (seed: none; then SAC,
on PEBBLE's state-entropy reward in its unsupervised phase and on the
buffer's reward after it), so one program is compiled per run. MRN's
bilevel step, due every ``num_meta_steps``, runs before the scan of each
block of that many steps (``Trainer._iterations``).
"""

from __future__ import annotations

from typing import Any, Callable

import flax
import jax
import jax.numpy as jnp
import optax

from mrn_jax import config as config_lib, evaluation, replay
from mrn_jax.offpolicy import reward_hooks
from mrn_jax.chunks import (NUM_RECENT_RETURNS, PRESENT_KEY, present_mean,
                            record_episodes, switch_with_metrics)
from mrn_jax.rl import sac as sac_lib
from mrn_jax.run_setup import RunSetup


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
    pbrl: the preference learner's state (PEBBLE/MRN; ``reward_phases``),
      ``None`` for SAC.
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


def _merge_first_row(rows, first, length: int):
  """Per-iteration ``(metrics, present, updated)`` (each (length,)) with
  the first iteration's update run before the scan (``first``: one row of
  each, where present) merged into their first row."""
  metrics, present, updated = rows
  first_metrics, first_present, first_updated = first
  metrics, present = dict(metrics), dict(present)
  for k, value in first_metrics.items():
    taken = first_present[k] > 0
    zeros = jnp.zeros((length,), jnp.float32)
    column, seen = metrics.get(k, zeros), present.get(k, zeros)
    metrics[k] = column.at[0].set(jnp.where(taken, value, column[0]))
    present[k] = seen.at[0].set(jnp.maximum(seen[0], first_present[k]))
  updated = updated.at[0].set(jnp.maximum(updated[0], first_updated))
  return metrics, present, updated


class Trainer(RunSetup):
  """Builds every pure function of a SAC-family run from a validated config
  (:func:`mrn_jax.train.make_trainer` validates it)."""

  def __init__(self, config):
    super().__init__(config)
    s = config.sac
    self.sac = sac_lib.SAC(sac_lib.SACConfig(
        obs_size=self.obs_size, action_size=self.action_size,
        hidden_sizes=(s.hidden_dim,) * s.hidden_depth, actor_lr=s.actor_lr,
        critic_lr=s.critic_lr, alpha_lr=s.alpha_lr,
        init_temperature=s.init_temperature, discount=s.discount, tau=s.tau,
        target_update_period=s.target_update_period,
        actor_update_period=s.actor_update_period, log_std_min=s.log_std_min,
        log_std_max=s.log_std_max,
        matmul_dtype=s.get("matmul_dtype", "auto")))
    self.capacity = config_lib.replay_capacity(config)
    self.iterations_per_chunk = config.log_frequency // config.num_envs
    # config.update_to_data × num_envs: the ratio stays per env step.
    self.updates_per_step = config_lib.updates_per_vectorised_step(config)
    self.install_programs(self._chunk, evaluation.make_evaluator(
        self.eval_env, self.sac.deterministic_action, self.episode_length,
        q_value=lambda params, obs, action: self.sac.critic_apply(
            params, obs, action).min(0),  # the twin minimum SAC acts on
        discount=s.discount))
    row = config_lib.algorithm(config)
    if row.learns_reward:
      self.reward_phases = reward_hooks.PbRLPhases(
          self.shape, sac=self.sac, sac_updates=self.sac_updates,
          updates_per_step=self.updates_per_step, surf=row.surf,
          rune=row.rune, meta=row.meta, rime=row.rime, qpa=row.qpa)
    else:
      self.reward_phases = reward_hooks.TrueReward(self.shape,
                                          sac_updates=self.sac_updates)

  # -- state ---------------------------------------------------------------
  def init_state(self, key) -> TrainState:
    sac_key, env_key, pbrl_key, key = jax.random.split(key, 4)
    n = self.config.num_envs
    ts = TrainState(
        sac=jax.jit(self.sac.init)(sac_key),  # one compile, not op by op
        buffer=replay.init(self.capacity, self.obs_size, self.action_size),
        env_state=jax.jit(self.env.reset)(env_key),
        key=key,
        env_steps=jnp.zeros((), jnp.int32),
        episode_return=jnp.zeros((n,)),
        recent_returns=jnp.zeros((NUM_RECENT_RETURNS,)),
        num_episodes=jnp.zeros((), jnp.int32),
        pbrl=self.reward_phases.init(pbrl_key))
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

  def _env_step(self, ts: TrainState, key):
    """The second half of the iteration at ``env_steps`` t: the env step.
    Returns the state and the transitions it made (t + 1 .. t + num_envs)
    for the replay buffer, which the next iteration inserts
    (:meth:`_run_iterations`)."""
    obs = ts.env_state.obs
    action = self._act(ts, key)
    env_state = self.env.step(ts.env_state, action)
    truncation = env_state.info["truncation"]
    terminal = env_state.done * (1.0 - truncation)
    true_reward = env_state.reward
    stored_reward = self.reward_phases.reward_for_insert(ts, obs, action,
                                                         true_reward)
    transitions = (obs, action, env_state.info["terminal_obs"], true_reward,
                   stored_reward, terminal, truncation)
    # Episode bookkeeping for logging and the teacher's margin.
    episode_return, recent, num_episodes = record_episodes(
        ts.episode_return, ts.recent_returns, ts.num_episodes, true_reward,
        env_state.done)
    pbrl = self.reward_phases.record_step(ts.pbrl, obs, action, true_reward,
                                 env_state.done > 0, ts.env_state)
    return ts.replace(
        env_state=env_state, episode_return=episode_return,
        recent_returns=recent, num_episodes=num_episodes, pbrl=pbrl,
        env_steps=ts.env_steps + self.config.num_envs), transitions

  def sac_updates(self, ts: TrainState, key, use_true_reward: bool,
                  num_updates: int | None = None,
                  batch_reward: Callable | None = None):
    """``num_updates`` (default :attr:`updates_per_step`) ordinary SAC updates;
    with ``batch_reward(batch)``, on that reward instead of the stored
    one. Beside SAC's metrics, the mean and std over the batch of the reward
    the updates saw (``training/batch_reward``, ``training/batch_reward_std``).
    """
    cfg = self.config

    def one(sac_state, k):
      sample_key, update_key = jax.random.split(k)
      batch = replay.sample(ts.buffer, sample_key, cfg.batch_size,
                            cfg.sac.discount, use_true_reward)
      if batch_reward is not None:
        batch = batch._replace(reward=batch_reward(batch))
      sac_state, metrics = self.sac.update(sac_state, batch, update_key)
      return sac_state, {
          **metrics, **reward_hooks.batch_reward_metrics(batch.reward)}

    keys = jax.random.split(key, num_updates or self.updates_per_step)
    sac_state, metrics = jax.lax.scan(one, ts.sac, keys)
    return ts.replace(sac=sac_state), jax.tree.map(jnp.mean, metrics)

  def _update(self, ts: TrainState, key, peeled=None):
    """The update of this iteration, chosen by phase; returns a mask too.

    With ``peeled`` true and MRN's bilevel step due, it runs none: the
    block's bilevel step takes its place (:meth:`_run_iterations`).
    """
    branches, index = self.reward_phases.update_branches(ts)
    if peeled is not None:
      index = jnp.where(peeled & self.reward_phases.meta_due(ts), 0, index)
    ts, metrics, present = switch_with_metrics(index, branches, ts, key)
    return ts, metrics, present, (index > 0).astype(jnp.float32)

  @staticmethod
  def _iteration_keys(ts: TrainState):
    """An iteration's (next state key, env step key, update key)."""
    return jax.random.split(ts.key, 3)

  def _update_half(self, ts: TrainState, peeled=None):
    """The first half of the iteration at ``env_steps`` t: the update on the
    t transitions stored. Returns the env step's key too."""
    key, env_key, update_key = self._iteration_keys(ts)
    ts, metrics, present, updated = self._update(ts.replace(key=key),
                                                 update_key, peeled)
    return ts, env_key, (metrics, present, updated)

  def _run_iterations(self, ts: TrainState, length: int, bilevel: bool):
    """``length`` iterations, each in the official scripts' order: the
    update at t on the t transitions stored, then the env step. A feedback
    session at t runs before them (between chunks), so the update at t sees
    its labels.

    Each iteration first inserts the previous one's transitions into the
    replay buffer (none in the first; the last one's go in after the scan):
    an insert after the update's switch, which reads the buffer, made XLA
    copy the buffer's columns in every iteration. With ``bilevel`` (a block
    of MRN's chunk, :meth:`PbRLPhases.meta_block_iterations`), the first
    update is the bilevel step where one is due
    (:meth:`PbRLPhases.bilevel_update`), run before the scan with the key
    its iteration would have had.
    """
    def body(carry, peeled):
      ts, transitions, valid = carry
      ts = ts.replace(buffer=replay.insert(ts.buffer, *transitions,
                                           valid=valid))
      ts, env_key, row = self._update_half(ts, peeled)
      ts, transitions = self._env_step(ts, env_key)
      return (ts, transitions, jnp.asarray(True)), row

    peeled = None
    if bilevel:
      _, _, update_key = self._iteration_keys(ts)  # the first iteration's
      ts, *meta = self.reward_phases.bilevel_update(ts, update_key)
      peeled = jnp.arange(length) == 0
    none = jax.tree.map(
        lambda x: jnp.zeros(x.shape, x.dtype),
        jax.eval_shape(lambda t, k: self._env_step(t, k)[1], ts, ts.key))
    (ts, transitions, _), rows = jax.lax.scan(
        body, (ts, none, jnp.asarray(False)), peeled, length=length)
    ts = ts.replace(buffer=replay.insert(ts.buffer, *transitions))
    if bilevel:
      rows = _merge_first_row(rows, meta, length)
    return ts, rows

  def _iterations(self, ts: TrainState):
    """The chunk's iterations; per-iteration (metrics, present, updated).

    For MRN, a scan over blocks of :meth:`PbRLPhases.meta_block_iterations`
    iterations: a block's scan has no bilevel branch, and where the bilevel
    step is due in its first iteration, that update runs before the scan.
    """
    n = self.iterations_per_chunk
    block = self.reward_phases.meta_block_iterations()
    if block is None:
      return self._run_iterations(ts, n, bilevel=False)
    ts, rows = jax.lax.scan(
        lambda ts, _: self._run_iterations(ts, block, bilevel=True), ts,
        None, length=n // block)
    return ts, jax.tree.map(lambda x: x.reshape((n,) + x.shape[2:]), rows)

  def _chunk(self, ts: TrainState):
    ts, (metrics, present, updated) = self._iterations(ts)
    counts = {k: p.sum() for k, p in present.items()}
    metrics = present_mean(metrics, present)
    if "meta/outer_loss" in present:
      metrics["meta/steps"] = counts["meta/outer_loss"]
    metrics["training/updates_fraction"] = updated.mean()
    metrics["training/episode_return_recent"] = ts.recent_returns[0]
    metrics.update(self.reward_phases.chunk_metrics(ts))
    # Health, checked on the host once per chunk (train()'s NaN/Inf guard).
    metrics["health/actor_param_norm"] = optax.tree.norm(ts.sac.actor_params)
    metrics["health/critic_param_norm"] = optax.tree.norm(
        ts.sac.critic_params)
    metrics["health/target_critic_param_norm"] = optax.tree.norm(
        ts.sac.target_critic_params)
    metrics.update(self.reward_phases.health_metrics(ts))
    metrics[PRESENT_KEY] = counts
    return ts, metrics

  # -- evaluation ----------------------------------------------------------
  @property
  def eval_policy(self):
    """The deterministic policy, ``eval_policy(actor_params, obs)``."""
    return self.sac.deterministic_action

  def eval_args(self, ts: TrainState, keys):
    """The arguments of :attr:`evaluate` for evaluation keys ``keys``."""
    return ts.sac.actor_params, keys, ts.sac.critic_params

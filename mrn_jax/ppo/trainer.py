"""The on-policy PPO trainer, driven by the host loop (:mod:`mrn_jax.runner`).

One jitted chunk (``log_frequency`` env steps) is a ``lax.scan`` over
iterations of: a rollout of ``ppo.unroll_length`` vectorised env steps
(auto-reset envs, the stochastic policy on normalised observations), GAE
(:func:`mrn_jax.ppo.losses.gae`; time limits bootstrap from the value of the
episode's last observation), an update of the running observation statistics
with the rollout, and ``ppo.num_epochs`` epochs of minibatch Adam steps
(:class:`mrn_jax.ppo.learner.PPO`). Observations are normalised with the
statistics of the rollout's start everywhere that rollout is used (acting,
values, update), so the behaviour log-probabilities stay exact.

The reward PPO learns from is ``reward_fn(ts, obs, action, next_state)``,
the reward phases' ``step_reward`` (or passed in): the env's true reward for
``ppo``, the learned reward for ``prefppo``, whose preference learning
(episode store, state-entropy phase, feedback sessions between chunks) is
``self.reward_phases``: :class:`mrn_jax.ppo.prefppo.PrefPPOPhases` for the
rows that learn their reward, else :class:`mrn_jax.ppo.prefppo.TrueReward`.
Episode bookkeeping
always uses the true reward. With ``num_seeds`` > 1 the chunk, the
evaluation and the feedback sessions are vmapped over a leading seed axis
(:mod:`mrn_jax.seeds`).
"""

from __future__ import annotations

from typing import Any, Callable

import flax
import jax
import jax.numpy as jnp
import optax

from mrn_jax import config as config_lib, evaluation
from mrn_jax.chunks import (NUM_RECENT_RETURNS, PRESENT_KEY, present_mean,
                            record_episodes)
from mrn_jax.ppo import learner as learner_lib
from mrn_jax.ppo import losses, networks, prefppo
from mrn_jax.ppo.rollout import Transition
from mrn_jax.run_setup import RunSetup


@flax.struct.dataclass
class PPOState:
  """Everything a PPO run carries; checkpointed and resumed whole.

  Attributes:
    params: ``{"policy": ..., "value": ...}`` network parameters.
    opt_state: their Adam state (with gradient clipping).
    obs_stats: running observation statistics (:class:`RunningStats`).
    env_state: the batched environment state.
    key: the run's PRNG key.
    env_steps: environment steps taken so far (all envs together).
    episode_return: (num_envs,) true return of the running episodes.
    recent_returns: true returns of the last finished training episodes.
    num_episodes: finished training episodes.
    pbrl: the preference learner's state (PrefPPO; ``reward_phases``),
      ``None`` for PPO.
  """

  params: Any
  opt_state: Any
  obs_stats: networks.RunningStats
  env_state: Any
  key: jax.Array
  env_steps: jax.Array
  episode_return: jax.Array
  recent_returns: jax.Array
  num_episodes: jax.Array
  pbrl: Any = None


class PPOTrainer(RunSetup):
  """Builds every pure function of a PPO run from a validated config
  (:func:`mrn_jax.train.make_trainer` validates it).

  Gives the host loop (:mod:`mrn_jax.runner`) what the SAC family's trainer
  gives it: ``init_run_state``, ``train_chunk``, ``evaluate`` /
  ``eval_args`` / ``eval_keys`` / ``run_eval``, ``placement``, ``seeds``,
  ``reward_phases``.

  Args:
    config: an experiment config with a ``ppo`` section
      (``experiments/configs/ppo.py``).
    reward_fn: overrides the reward phases' ``step_reward``.
  """

  def __init__(self, config, reward_fn: Callable | None = None):
    super().__init__(config)
    p = config.ppo
    row = config_lib.algorithm(config)
    learns_reward = row.learns_reward
    self.learner = learner_lib.PPO(learner_lib.PPOConfig(
        obs_size=self.obs_size, action_size=self.action_size,
        hidden_sizes=(p.hidden_dim,) * p.hidden_depth,
        activation=p.activation, init_log_std=p.init_log_std, lr=p.lr,
        max_grad_norm=p.max_grad_norm, value_coef=p.value_coef,
        entropy_coef=p.entropy_coef,
        # PrefPPO: the most epochs of either phase (PrefPPOPhases.num_epochs)
        num_epochs=(max(p.num_epochs, p.unsup_num_epochs) if learns_reward
                    else p.num_epochs),
        minibatch_size=p.minibatch_size,
        normalize_advantages=p.normalize_advantages))
    # Jitted once here: a fresh jax.jit per state would recompile each time.
    self._init_learner = learner_lib.jitted_init(self.learner.config)
    self._reset_envs = jax.jit(self.env.reset)
    self.steps_per_iteration = config.num_envs * p.unroll_length
    self.iterations_per_chunk = (config.log_frequency //
                                 self.steps_per_iteration)
    self.install_programs(self._chunk, evaluation.make_evaluator(
        self.eval_env, self.eval_policy, self.episode_length))
    if learns_reward:
      self.reward_phases = prefppo.PrefPPOPhases(
          self.shape, reset_value_head=self.learner.reset_value_head,
          surf=row.surf)
      # one compile, not op by op
      self._init_pbrl = jax.jit(self.reward_phases.init)
    else:
      self.reward_phases = prefppo.TrueReward(self.shape)
      self._init_pbrl = self.reward_phases.init
    self.reward_fn = reward_fn or self.reward_phases.step_reward

  # -- state ---------------------------------------------------------------
  def init_state(self, key) -> PPOState:
    params_key, env_key, key, *pbrl_key = jax.random.split(
        key, 4 if self.reward_phases.learns else 3)
    params, opt_state = self._init_learner(params_key)
    ts = PPOState(
        params=params, opt_state=opt_state,
        obs_stats=networks.init_stats(self.obs_size),
        env_state=self._reset_envs(env_key), key=key,
        env_steps=jnp.zeros((), jnp.int32),
        episode_return=jnp.zeros((self.config.num_envs,)),
        recent_returns=jnp.zeros((NUM_RECENT_RETURNS,)),
        num_episodes=jnp.zeros((), jnp.int32),
        pbrl=self._init_pbrl(pbrl_key[0] if pbrl_key else None))
    # Distinct, strongly typed buffers, so the chunk can donate the state
    # and its output matches its input without a recompile.
    return jax.tree.map(lambda x: jnp.array(x, dtype=x.dtype, copy=True), ts)

  # -- one iteration -------------------------------------------------------
  def _normalize(self, stats, obs):
    p = self.config.ppo
    if not p.normalize_observations:
      return obs
    return networks.normalize(stats, obs, p.obs_clip)

  def _env_step(self, ts: PPOState, key):
    obs = ts.env_state.obs
    action, log_prob = self.learner.sample_action(
        ts.params["policy"], self._normalize(ts.obs_stats, obs), key)
    env_action = jnp.clip(action, -1.0, 1.0)
    env_state = self.env.step(ts.env_state, env_action)
    truncation = env_state.info["truncation"]
    step = Transition(
        obs=obs, action=action, log_prob=log_prob,
        reward=self.reward_fn(ts, obs, env_action, env_state),
        termination=env_state.done * (1.0 - truncation),
        truncation=truncation, next_obs=env_state.info["terminal_obs"])
    episode_return, recent, num_episodes = record_episodes(
        ts.episode_return, ts.recent_returns, ts.num_episodes,
        env_state.reward, env_state.done)  # true reward, for logging
    # queries are drawn from these episodes
    pbrl = self.reward_phases.record_step(
        ts.pbrl, obs, env_action, env_state.reward, env_state.done,
        ts.env_state)
    ts = ts.replace(env_state=env_state, episode_return=episode_return,
                    recent_returns=recent, num_episodes=num_episodes,
                    env_steps=ts.env_steps + self.config.num_envs, pbrl=pbrl)
    return ts, step

  def _clip(self, env_steps):
    """The surrogate's ε now: constant, or linearly decayed to 0 at
    ``num_train_steps`` (SB3's schedule of B-Pref's ``clip_init``)."""
    p = self.config.ppo
    if p.clip_schedule == "constant":
      return jnp.asarray(p.clip, jnp.float32)
    remaining = 1.0 - env_steps / self.config.num_train_steps
    return p.clip * jnp.clip(remaining, 0.0, 1.0).astype(jnp.float32)

  def _iteration(self, ts: PPOState, _):
    """One rollout and its update; returns the metrics and which of them
    this iteration produced (``present``, for PrefPPO's phase metrics)."""
    p = self.config.ppo
    start = ts.env_steps
    key, update_key = jax.random.split(ts.key)
    step_keys = jax.random.split(key, p.unroll_length + 1)
    ts, rollout = jax.lax.scan(self._env_step, ts.replace(key=step_keys[0]),
                               step_keys[1:])
    # PrefPPO: the unsupervised phase's reward and epochs
    rewards, ts, phase_metrics, present = self.reward_phases.rollout_rewards(
        ts, rollout.obs, rollout.reward, start)
    rollout = rollout._replace(reward=rewards)
    num_epochs = self.reward_phases.num_epochs(start)
    stats, params = ts.obs_stats, ts.params
    value = lambda obs: self.learner.value(params["value"],
                                           self._normalize(stats, obs))
    values = value(rollout.obs)
    advantages, targets = losses.gae(
        rollout.reward, values, value(ts.env_state.obs), rollout.termination,
        rollout.truncation, value(rollout.next_obs), lam=p.gae_lambda,
        gamma=p.discount)
    flat = lambda x: x.reshape((-1,) + x.shape[2:])
    batch = learner_lib.Batch(
        obs=flat(self._normalize(stats, rollout.obs)),
        action=flat(rollout.action), log_prob=flat(rollout.log_prob),
        advantage=flat(advantages), target=flat(targets))
    clip = self._clip(ts.env_steps)
    params, opt_state, metrics = self.learner.update(
        params, ts.opt_state, batch, update_key, clip, num_epochs)
    if p.normalize_observations:
      stats = networks.update_stats(stats, rollout.obs)
    metrics.update({
        "training/clip": clip,
        "training/explained_variance": losses.explained_variance(values,
                                                                 targets),
        "training/reward_mean": rollout.reward.mean(),
        "training/action_std": jnp.exp(params["policy"]["params"]["log_std"]
                                       ).mean(), **phase_metrics})
    return ts.replace(params=params, opt_state=opt_state,
                      obs_stats=stats), (metrics, present)

  def _chunk(self, ts: PPOState):
    ts, (metrics, present) = jax.lax.scan(self._iteration, ts, None,
                                          length=self.iterations_per_chunk)
    # Metrics in ``present`` count only the iterations that produced them.
    metrics = {**jax.tree.map(jnp.mean, metrics),
               **present_mean(
                   {k: metrics[k] for k in present}, present)}
    metrics["training/episode_return_recent"] = ts.recent_returns[0]
    metrics.update(self.reward_phases.chunk_metrics(ts))
    # Health, checked on the host once per chunk (train()'s NaN/Inf guard).
    metrics["health/policy_param_norm"] = optax.tree.norm(ts.params["policy"])
    metrics["health/value_param_norm"] = optax.tree.norm(ts.params["value"])
    metrics.update(self.reward_phases.health_metrics(ts))
    metrics[PRESENT_KEY] = {k: p.sum() for k, p in present.items()}
    return ts, metrics

  # -- evaluation ----------------------------------------------------------
  def eval_policy(self, policy_args, obs):
    """The deterministic action on normalised observations."""
    policy_params, stats = policy_args
    return self.learner.deterministic_action(policy_params,
                                             self._normalize(stats, obs))

  def eval_args(self, ts: PPOState, keys):
    """The arguments of :attr:`evaluate` for the state ``ts``."""
    return (ts.params["policy"], ts.obs_stats), keys


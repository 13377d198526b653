"""The trainer: phases, jitted chunks, evaluation, logging, checkpoints.

The whole run is one pytree, :class:`TrainState`. Each jitted chunk is a
``lax.scan`` over ``log_frequency / num_envs`` iterations of
(update → act → env step → insert), the official scripts' order; Python
only drives phases (feedback sessions), evaluation, logging and
checkpoints. The update an iteration runs
is chosen inside the scan by ``lax.switch`` on the step count (seed: none;
then SAC, on PEBBLE's state-entropy reward in its unsupervised phase and on
the buffer's reward after it), so one program is compiled per run. MRN's
bilevel step, due every ``num_meta_steps``, runs before the scan of each
block of that many steps (``Trainer._iterations``).

``train`` is built to be trusted unattended: every key is a function of
(seed, step) or lives in the checkpointed state, so a run killed at any
moment and relaunched on its workdir ends bit-identical to an uninterrupted
one; a NaN/Inf in a chunk's metrics or parameter norms stops it before the
bad state is saved; SIGINT/SIGTERM checkpoint at the next chunk boundary;
a watchdog thread (:mod:`mrn_jax.watchdog`) dumps all stacks and exits when a
chunk, evaluation or feedback session stalls.
"""

from __future__ import annotations

import contextlib
import functools
import json
import math
import os
import signal
import sys
import threading
import time
from typing import Any, Callable

import flax
import jax
import jax.numpy as jnp
import numpy as np
import optax

from mrn_jax import config as config_lib
from mrn_jax import devices as devices_lib, envs, evaluation, replay
from mrn_jax import seeds as seeds_lib
from mrn_jax.human.teacher import LabellingFailed, LabellingInterrupted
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


def record_episodes(episode_return, recent_returns, num_episodes, reward,
                    done):
  """Adds a step's true ``reward`` to the running episode returns and, where
  episodes ended (``done``), pushes their mean onto ``recent_returns``.
  Returns the three updated (the SAC and PPO trainers' bookkeeping)."""
  episode_return = episode_return + reward
  ended = done > 0
  num_ended = ended.sum()
  finished = jnp.where(ended, episode_return, 0.0).sum()
  recent_returns = jax.lax.cond(
      num_ended > 0,
      lambda r: jnp.roll(r, 1).at[0].set(finished / num_ended),
      lambda r: r, recent_returns)
  return (jnp.where(ended, 0.0, episode_return), recent_returns,
          num_episodes + num_ended)


def switch_with_metrics(index, branches, *operands):
  """``lax.switch`` whose branches may return different metric keys.

  Each branch returns ``(state, metrics)``, or ``(state, metrics, present)``
  (a nested ``switch_with_metrics``). Returns ``(state, metrics, present)``:
  missing keys are filled with 0 and ``present[k]`` is 1 where the taken
  branch produced ``k``, so means count only those iterations.
  """
  shapes = [jax.eval_shape(b, *operands)[1] for b in branches]
  keys = sorted(set().union(*[s.keys() for s in shapes]))

  def full(branch, produced):
    def run(*args):
      state, metrics, *given = branch(*args)
      given = given[0] if given else {}
      values = {k: jnp.asarray(metrics.get(k, 0.0), jnp.float32) for k in keys}
      present = {k: jnp.asarray(given.get(k, float(k in produced)),
                                jnp.float32) for k in keys}
      return state, values, present
    return run

  return jax.lax.switch(
      index, [full(b, set(s)) for b, s in zip(branches, shapes)], *operands)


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


def present_mean(metrics, present):
  """Means of stacked per-iteration metrics over the iterations that
  produced them (0 where none did; see :data:`PRESENT_KEY`)."""
  return {k: (v * present[k]).sum() / jnp.maximum(present[k].sum(), 1.0)
          for k, v in metrics.items()}


# A chunk's metrics dict holds, under this key, how many iterations produced
# each metric of ``switch_with_metrics``; ``host_metrics`` drops those with 0,
# so a metric the chunk did not produce is left empty in metrics.csv and absent
# from TensorBoard instead of logged as 0.
PRESENT_KEY = "_present"


class Trainer:
  """Builds every pure function of a run from a validated config."""

  def __init__(self, config):
    config_lib.validate(config)
    self.config = config
    self.task_config = envs.task_config(config.task,
                                        **dict(config.env_overrides))
    self.episode_length = int(self.task_config.episode_length)
    self.num_seeds = int(config.get("num_seeds", 1))
    # Seeds share the auto-reset's decision, so its cond stays a cond under
    # the seed vmap (a select would run cheetah_run's 200-step reset on
    # every step).
    self.env = envs.make(
        config.task, num_envs=config.num_envs,
        reset_shared_axes=(seeds_lib.SEED_AXIS,) if self.num_seeds > 1 else (),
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
        log_std_max=s.log_std_max,
        matmul_dtype=s.get("matmul_dtype", "auto")))
    self.capacity = config_lib.replay_capacity(config)
    self.iterations_per_chunk = config.log_frequency // config.num_envs
    # config.update_to_data × num_envs: the ratio stays per env step.
    self.updates_per_step = config_lib.updates_per_vectorised_step(config)
    self.seeds = [config.seed + i for i in range(self.num_seeds)]
    seeded = self.num_seeds > 1  # one program over a leading seed axis
    evaluate = evaluation.make_evaluator(
        self.eval_env, self.sac.deterministic_action, self.episode_length,
        q_value=lambda params, obs, action: self.sac.critic_apply(
            params, obs, action).min(0),  # the twin minimum SAC acts on
        discount=s.discount)
    self.evaluate = jax.jit(jax.vmap(evaluate) if seeded else evaluate)
    chunk = seeds_lib.over_seeds(self._chunk) if seeded else self._chunk
    # The seed axis (or with one seed the env axis) over the local devices.
    self.placement = devices_lib.Placement(
        self.num_seeds, config.num_envs,
        devices_lib.local_devices(config.get("num_devices", 0)))
    self.train_chunk = jax.jit(self.placement.wrap(chunk), donate_argnums=0)
    self.pbrl = None
    if config_lib.is_pbrl(config):
      from mrn_jax import pbrl_trainer  # the preference learning phases
      self.pbrl = pbrl_trainer.PbRLPhases(self)

  # -- state ---------------------------------------------------------------
  def init_run_state(self) -> TrainState:
    """The run's initial state: :meth:`init_state` of ``config.seed``, or
    with ``num_seeds`` > 1 those of every seed, stacked on a leading axis
    (:mod:`mrn_jax.seeds`), each the state a separate run would start from."""
    states = [self.init_state(jax.random.PRNGKey(s)) for s in self.seeds]
    ts = states[0] if self.num_seeds == 1 else seeds_lib.stack(states)
    return self.placement.put(ts)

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
    if self.pbrl is None:
      stored_reward = true_reward
    else:
      stored_reward = self.pbrl.reward_for_insert(ts, obs, action)
    transitions = (obs, action, env_state.info["terminal_obs"], true_reward,
                   stored_reward, terminal, truncation)
    # Episode bookkeeping for logging and the teacher's margin.
    episode_return, recent, num_episodes = record_episodes(
        ts.episode_return, ts.recent_returns, ts.num_episodes, true_reward,
        env_state.done)
    pbrl = ts.pbrl
    if self.pbrl is not None:
      pbrl = self.pbrl.record_step(pbrl, obs, action, true_reward,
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
    one."""
    cfg = self.config

    def one(sac_state, k):
      sample_key, update_key = jax.random.split(k)
      batch = replay.sample(ts.buffer, sample_key, cfg.batch_size,
                            cfg.sac.discount, use_true_reward)
      if batch_reward is not None:
        batch = batch._replace(reward=batch_reward(batch))
      return self.sac.update(sac_state, batch, update_key)

    keys = jax.random.split(key, num_updates or self.updates_per_step)
    sac_state, metrics = jax.lax.scan(one, ts.sac, keys)
    return ts.replace(sac=sac_state), jax.tree.map(jnp.mean, metrics)

  def _update(self, ts: TrainState, key, peeled=None):
    """The update of this iteration, chosen by phase; returns a mask too.

    With ``peeled`` true and MRN's bilevel step due, it runs none: the
    block's bilevel step takes its place (:meth:`_run_iterations`).
    """
    step = ts.env_steps
    seeding = step <= self.config.num_seed_steps
    if self.pbrl is None:
      branches = [lambda t, k: (t, {}),
                  lambda t, k: self.sac_updates(t, k, use_true_reward=True)]
      index = jnp.where(seeding, 0, 1)
    else:
      branches, index = self.pbrl.update_branches(ts)
    if peeled is not None:
      index = jnp.where(peeled & self.pbrl.meta_due(ts), 0, index)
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
      ts, *meta = self.pbrl.bilevel_update(ts, update_key)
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
    block = None if self.pbrl is None else self.pbrl.meta_block_iterations()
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
    if ts.pbrl is not None:
      metrics.update(self.pbrl.chunk_metrics(ts))
    # Health, checked on the host once per chunk (train()'s NaN/Inf guard).
    metrics["health/actor_param_norm"] = optax.tree.norm(ts.sac.actor_params)
    metrics["health/critic_param_norm"] = optax.tree.norm(
        ts.sac.critic_params)
    metrics["health/target_critic_param_norm"] = optax.tree.norm(
        ts.sac.target_critic_params)
    if ts.pbrl is not None:
      metrics["health/reward_param_norm"] = optax.tree.norm(
          ts.pbrl.reward.params)
    metrics[PRESENT_KEY] = counts
    return ts, metrics

  # -- evaluation ----------------------------------------------------------
  def eval_keys(self, step: int):
    """The key(s) of the evaluation at ``step`` (one per seed if seeded)."""
    keys = [eval_key(s, step) for s in self.seeds]
    return keys[0] if self.num_seeds == 1 else jnp.stack(keys)

  def eval_args(self, ts: TrainState, keys):
    """The arguments of :attr:`evaluate` for evaluation keys ``keys``."""
    return ts.sac.actor_params, keys, ts.sac.critic_params

  def run_eval(self, ts: TrainState, step: int) -> list[dict]:
    """The evaluation at ``step``: one host metrics dict per seed."""
    metrics = self.evaluate(*self.eval_args(ts, self.eval_keys(step)))
    return host_metrics(metrics, self.num_seeds)


EVAL_SEED_OFFSET = 1_000_003


def eval_key(seed: int, step: int) -> jax.Array:
  """The key of the evaluation at ``step``: a pure function of (seed, step),
  so a resumed run evaluates exactly like an uninterrupted one."""
  return jax.random.fold_in(jax.random.PRNGKey(seed + EVAL_SEED_OFFSET), step)


def host_metrics(metrics, num_seeds: int = 1) -> list[dict]:
  """Host floats of a metrics dict (leading seed axis if ``num_seeds`` > 1),
  one dict per seed, without the metrics no iteration of the chunk produced
  (:data:`PRESENT_KEY`)."""
  metrics = dict(jax.device_get(metrics))
  counts = metrics.pop(PRESENT_KEY, {})
  flat = lambda v: np.reshape(np.asarray(v, np.float64), (num_seeds,))
  metrics = {k: flat(v) for k, v in metrics.items()}
  counts = {k: flat(v) for k, v in counts.items()}
  return [{k: float(v[i]) for k, v in metrics.items()
           if k not in counts or counts[k][i] > 0} for i in range(num_seeds)]


class NonFiniteError(RuntimeError):
  """A NaN/Inf in a chunk's metrics or parameter norms; the run stopped
  without checkpointing the bad state."""


class Interrupted(Exception):
  """SIGINT/SIGTERM: a checkpoint was written at a chunk boundary."""

  def __init__(self, signum: int, step: int, checkpoint_dir: str):
    self.signum, self.step = signum, step
    name = signal.Signals(signum).name
    saved = (f"checkpoint saved in {checkpoint_dir}" if step else
             "nothing trained yet, nothing saved")
    super().__init__(f"{name}: stopped at step {step}, {saved}; relaunch "
                     "the same command to resume")


class Stopped(Exception):
  """``train``'s ``stop_when`` gave a reason: a checkpoint was written at a
  chunk boundary."""

  def __init__(self, reason: str, step: int, checkpoint_dir: str):
    self.reason, self.step = reason, step
    saved = (f"checkpoint of step {step} in {checkpoint_dir}" if step else
             "nothing trained yet, nothing saved")
    super().__init__(f"{reason}; stopped here with a {saved}" if step else
                     f"{reason}; stopped, {saved}")


class _StopSignals:
  """Turns the first SIGINT/SIGTERM into a flag the loop reads at the next
  chunk boundary; a second one stops at once (the default action)."""

  SIGNALS = (signal.SIGINT, signal.SIGTERM)

  def __init__(self):
    self.received: int | None = None
    self._old: dict = {}

  def __enter__(self):
    if threading.current_thread() is threading.main_thread():
      for sig in self.SIGNALS:
        self._old[sig] = signal.signal(sig, self._handle)
    return self

  def _handle(self, signum, frame):
    del frame
    if self.received is not None:
      self.__exit__()
      if signum == signal.SIGINT:
        raise KeyboardInterrupt
      os.kill(os.getpid(), signum)
      return
    self.received = signum
    print(f"\n{signal.Signals(signum).name} received: stopping at the next "
          "chunk boundary with a checkpoint (send it again to stop now)",
          file=sys.stderr, flush=True)

  def __exit__(self, *exc):
    for sig, old in self._old.items():
      signal.signal(sig, old)
    self._old = {}


def _say(message: str, **kwargs) -> None:
  print(message, flush=True, **kwargs)


def _non_finite(metrics: dict) -> list[str]:
  """``name=value`` of the non-finite metrics, losses before param norms."""
  bad = [k for k in metrics
         if k != "training/steps_per_s" and not math.isfinite(metrics[k])]
  return [f"{k}={metrics[k]}"
          for k in sorted(bad, key=lambda k: (k.startswith("health/"), k))]


def _chunk_kind(config, step: int) -> str:
  """The watchdog's kind of the chunk starting at ``step`` (its phase), so a
  slow update chunk is not measured against fast seed-phase ones."""
  end = step + config.log_frequency
  if end <= config.num_seed_steps:
    return "chunk:seed"
  if (config_lib.is_pbrl(config) and
      end <= config.num_seed_steps + config.unsup.num_unsup_steps):
    return "chunk:unsup"
  return "chunk:update"


@functools.lru_cache(maxsize=4)
def _unbatched_env(task: str, overrides_json: str):
  """One unbatched env per task and overrides, so every video of a run
  reuses one compiled rollout."""
  return envs.make(task, **json.loads(overrides_json))


def write_video(trainer, ts, workdir: str, step: int, log) -> str | None:
  """``<workdir>/videos/step_<step>.mp4``: ``video_episodes`` episodes of
  seed 0's deterministic policy, the true return (and success) on each
  frame; a preview (every 4th frame, half size) goes to TensorBoard.

  Returns the video's path, or ``None`` when it could not be written: that
  is a one-line warning, and the run goes on (:func:`train` checked that a
  renderer can be made before it compiled anything).
  """
  try:
    return _write_video(trainer, ts, workdir, step, log)
  except Exception as e:  # pylint: disable=broad-except
    cause = " ".join(str(e).split())
    print(f"warning: no video at step {step} ({type(e).__name__}: {cause});"
          " training goes on", file=sys.stderr, flush=True)
    return None


def _write_video(trainer, ts, workdir: str, step: int, log) -> str:
  from mrn_jax import render
  config = trainer.config
  env = _unbatched_env(config.task, json.dumps(
      dict(config.env_overrides), sort_keys=True))
  state = seeds_lib.unstack(ts, 0) if trainer.num_seeds > 1 else ts
  policy_fn, params = render.policy_of(trainer, state)
  path = os.path.join(workdir, "videos", f"step_{step}.mp4")
  _, preview = render.policy_video(
      config.task, env, policy_fn, params, path,
      episodes=config.video_episodes, episode_length=trainer.episode_length,
      header=[f"{config.algo} {config.task} step {step}"],
      key=jax.random.PRNGKey(config.seed), keep_every=4)
  if preview is not None:
    log.add_video(step, "eval/video", preview[:, ::2, ::2],
                  render.control_fps(env) / 4)
  return path


def _feedback_watch(trainer, watchdog, step: int):
  """The watchdog's deadline on a feedback session; none while a person
  labels (that takes as long as it takes), and none between sessions (those
  calls return at once: timed, their zeros would set the sessions'
  deadline to the floor ``watchdog_min_s``)."""
  if trainer.pbrl.waits_for_human or not trainer.pbrl.session_due(step):
    return contextlib.nullcontext()
  return watchdog.watch("feedback", step, f"feedback session at step {step}")


def _compile(trainer: Trainer, ts: TrainState, step: int, watchdog) -> None:
  """Compiles the run's programs ahead of time, saying so, and installs the
  compiled executables on ``trainer``."""
  config = trainer.config
  keys = trainer.eval_keys(0)
  programs = [("train chunk", "train_chunk", trainer, (ts,)),
              ("evaluation", "evaluate", trainer, trainer.eval_args(ts, keys))]
  if (trainer.pbrl is not None and step < config.num_train_steps
      and not trainer.pbrl.waits_for_human):  # a person's: two programs
    programs.append(("feedback session", "feedback", trainer.pbrl,
                     trainer.pbrl.feedback_args(ts, 0)))
  names = ", ".join(p[0] for p in programs)
  _say(f"compiling {len(programs)} programs ({names})…", end="")
  start = time.perf_counter()
  with watchdog.watch("compile", step, f"compiling {names}"):
    for _, attr, owner, args in programs:
      setattr(owner, attr, getattr(owner, attr).lower(*args).compile())
  _say(f" done in {time.perf_counter() - start:.1f} s")


def check_machine(config, workdir: str) -> None:
  """What a run needs beyond its config, checked before anything is built
  or compiled: an off-screen renderer (``video_frequency``, a person's
  pairs) and, for a person's run, a readable label log and a free port.

  Raises:
    render.RenderError: no renderer can be made (the message says what to
      install).
    logger.RunDirError: the run directory's labels.jsonl is damaged.
    config.ConfigError: ``human.port`` is taken.
  """
  from mrn_jax import logger as logger_lib
  human = (config_lib.is_pbrl(config) and
           config.reward.teacher == config_lib.HUMAN_TEACHER)
  if config.get("video_frequency") or human:
    from mrn_jax import render
    render.check_renderer(config.task)
  if not human:
    return
  from mrn_jax.human import labels, server
  try:
    labels.LabelLog(labels.log_path(workdir))  # reads every record
  except (OSError, labels.LabelLogError) as e:
    raise logger_lib.RunDirError(
        f"{e}; fix that line or move the file away") from None
  try:
    server.check_address(config.human.host, config.human.port)
  except OSError as e:
    raise config_lib.ConfigError(port_error(config, e)) from None


def port_error(config, error: OSError) -> str:
  """The one line for a label server's address that cannot be bound."""
  h = config.human
  return (f"config.human.port: {h.host}:{h.port} cannot be bound "
          f"({error.strerror or error}); choose another port, or 0 for any "
          "free one")


def train(config, workdir: str, *, progress_bar=None,
          on_log: Callable | None = None,
          stop_when: Callable[[], str | None] | None = None) -> dict:
  """Runs a whole experiment and writes its run directory.

  A relaunch on the same workdir resumes from the last readable checkpoint
  and ends bit-identical to an uninterrupted run (every key is a function of
  the seed and the step, or lives in the checkpointed state).

  Args:
    config: an experiment config (``experiments/configs/*.py``).
    workdir: run directory (config.json, metrics.csv, tb/, checkpoints/).
    progress_bar: overrides ``config.progress_bar``.
    on_log: optional callback ``(step, metrics)`` after every log row.
    stop_when: optional, polled at every chunk boundary; a reason (a
      string) stops the run there with a checkpoint (:class:`Stopped`).

  Returns:
    The last logged metrics (with the final evaluation); with ``num_seeds``
    > 1 their mean over seeds (each seed's rows are in metrics.csv).

  Raises:
    config.ConfigError, logger.RunDirError, checkpoint.CheckpointError: bad
      input, before anything is compiled or written.
    render.RenderError: no renderer for the run's videos or a person's
      pairs, before anything is compiled.
    NonFiniteError: a NaN/Inf; the last good checkpoint is kept.
    LabellingFailed: a person's pairs could not be rendered; a checkpoint
      was written, the labels given are kept.
    Stopped: ``stop_when`` gave a reason; a checkpoint was written.
    Interrupted: SIGINT/SIGTERM, after writing a checkpoint.
  """
  from mrn_jax import checkpoint, logger as logger_lib, watchdog as wd_lib

  config_lib.validate(config)
  logger_lib.check_workdir(workdir, config, config_lib.horizon_users(config),
                           config_lib.auto_fields(config))
  check_machine(config, workdir)
  config = config_lib.resolved(config)  # trained with and stored resolved
  if config_lib.algorithm(config).on_policy:
    from mrn_jax.ppo.trainer import PPOTrainer  # lazy: it imports this
    trainer = PPOTrainer(config)
  else:
    envs_ = "env" if config.num_envs == 1 else "envs"
    _say(f"update-to-data ratio {config.update_to_data:g} (SAC updates per "
         f"env step): {config_lib.updates_per_vectorised_step(config)} per "
         f"vectorised step of {config.num_envs} {envs_}")
    trainer = Trainer(config)
  _say(f"placement: {trainer.placement.describe()}")
  idle = trainer.placement.idle_warning()
  if idle:
    print(f"warning: {idle}", file=sys.stderr, flush=True)
  bar = config.progress_bar if progress_bar is None else progress_bar
  ckpt = checkpoint.Checkpointer(os.path.join(workdir, "checkpoints"))
  ts = trainer.init_run_state()
  restored = ckpt.restore_latest(ts)
  if restored is not None:
    ts = trainer.placement.put(restored)
  step = int(ts.env_steps)
  if restored is not None:
    _say(f"resuming from the checkpoint at step {step} "
         f"({ckpt.directory}/{ckpt.restored_step})")
    if step > config.num_train_steps:
      raise logger_lib.RunDirError(
          f"workdir {workdir} holds a run at step {step}, past "
          f"num_train_steps={config.num_train_steps}")
  watchdog = wd_lib.Watchdog(workdir, config.get("watchdog_factor", 20.0),
                             config.get("watchdog_min_s", 600.0))
  log = None
  stop = _StopSignals().__enter__()  # a signal while compiling waits too
  try:
    complete = restored is not None and step == config.num_train_steps
    if trainer.pbrl is not None and not complete:  # a person's label server,
      # first, so its URL is printed before the minutes of compiling
      trainer.pbrl.open(workdir, should_stop=lambda: stop.received is not None,
                        before_session=lambda: log is not None and log.flush())
    if not complete:
      _compile(trainer, ts, step, watchdog)
    log = logger_lib.RunLogger(
        workdir, config, config.num_train_steps, bar,
        resume_step=step if restored is not None else None,
        seeds=trainer.seeds)
    watchdog.on_fire.append(log.flush)
    last = log.last_rows()
    if complete:
      _say(f"the run in {workdir} is complete ({step} steps)")
      return logger_lib.seed_mean(last)
    if restored is None:
      with watchdog.watch("eval", 0, "evaluation at step 0"):
        last = trainer.run_eval(ts, 0)
      log.write_seeds(0, last)
    while step < config.num_train_steps:
      if stop.received is not None:
        if step > 0:
          ckpt.save(step, ts)
        raise Interrupted(stop.received, step, ckpt.directory)
      reason = None if stop_when is None else stop_when()
      if reason:
        if step > 0:
          ckpt.save(step, ts)
        raise Stopped(reason, step, ckpt.directory)
      extra = [{} for _ in trainer.seeds]
      if trainer.pbrl is not None:
        try:
          with _feedback_watch(trainer, watchdog, step):
            ts, extra = trainer.pbrl.before_chunk(ts, step)
        except LabellingInterrupted:
          continue  # the stop above saves the checkpoint; labels are kept
        except LabellingFailed as e:  # the page and the console were told
          if step > 0:
            ckpt.save(step, ts)
          raise LabellingFailed(
              f"{e}; checkpoint of step {step} in {ckpt.directory}, the "
              "labels given are in labels.jsonl; relaunch to resume") from None
      start = time.perf_counter()
      end = step + config.log_frequency
      with watchdog.watch(_chunk_kind(config, step), step,
                          f"train chunk of steps {step}-{end}"):
        ts, metrics = trainer.train_chunk(ts)
        per_seed = host_metrics(metrics, trainer.num_seeds)
      elapsed = time.perf_counter() - start
      first, step = step, end
      evaluated = (step % config.eval_frequency == 0 or
                   step == config.num_train_steps)
      if evaluated:
        with watchdog.watch("eval", step, f"evaluation at step {step}"):
          evals = trainer.run_eval(ts, step)
      if config.get("video_frequency") and (
          step % config.video_frequency == 0):
        with watchdog.watch("video", step, f"video at step {step}"):
          write_video(trainer, ts, workdir, step, log)
      for i, metrics in enumerate(per_seed):
        metrics["training/steps_per_s"] = config.log_frequency / elapsed
        metrics.update(extra[i])
        if evaluated:
          metrics.update(evals[i])
      log.write_seeds(step, per_seed)
      for seed, metrics in zip(trainer.seeds, per_seed):
        bad = _non_finite(metrics)
        if bad:
          good = ckpt.steps()
          raise NonFiniteError(
              f"non-finite values in steps {first}-{step}"
              + (f" of seed {seed}" if trainer.num_seeds > 1 else "") + ": "
              + ", ".join(bad[:6]) + ("" if len(bad) <= 6 else ", ...")
              + "; stopped without saving this state; last good checkpoint: "
              + (f"step {good[-1]} in {ckpt.directory}" if good else "none"))
      log.advance(config.log_frequency, config.log_frequency / elapsed)
      last = per_seed
      if on_log is not None:
        on_log(step, logger_lib.seed_mean(per_seed))
      if (config.checkpoint_frequency and
          step % config.checkpoint_frequency == 0):
        ckpt.save(step, ts)
    ckpt.save(step, ts)
  finally:
    stop.__exit__()
    watchdog.stop()
    if trainer.pbrl is not None:
      trainer.pbrl.close()
    if log is not None:
      log.close()
  return logger_lib.seed_mean(last)

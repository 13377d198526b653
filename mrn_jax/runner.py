"""The host loop of a run: chunks, evaluation, logging, checkpoints.

:func:`run` drives a family's trainer, whose jitted chunk advances the whole
run state (one pytree) by ``log_frequency`` env steps. It is built to be
trusted unattended: every key is a function of (seed, step) or lives in the
checkpointed state, so a run killed at any moment and relaunched on its
workdir ends bit-identical to an uninterrupted one; a NaN/Inf in a chunk's
metrics or parameter norms stops it before the bad state is saved;
SIGINT/SIGTERM checkpoint at the next chunk boundary; a watchdog thread
(:mod:`mrn_jax.watchdog`) dumps all stacks and exits when a chunk,
evaluation or feedback session stalls.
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
from typing import Callable

import jax

from mrn_jax import chunks, config as config_lib, envs
from mrn_jax import seeds as seeds_lib
from mrn_jax.human.teacher import LabellingFailed, LabellingInterrupted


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


def _stamp_wall(per_seed: list[dict], since: float) -> float:
  """Sets ``time/wall_s`` of a log row, the wall seconds since ``since``
  (the previous row, or the start of this process's run, its compile
  included), on every seed's metrics; returns now. A run's wall time is the
  sum of one seed's column."""
  now = time.perf_counter()
  for metrics in per_seed:
    metrics["time/wall_s"] = now - since
  return now


def _chunk_kind(config, step: int, learns_reward: bool) -> str:
  """The watchdog's kind of the chunk starting at ``step`` (its phase), so a
  slow update chunk is not measured against fast seed-phase ones."""
  end = step + config.log_frequency
  if end <= config.num_seed_steps:
    return "chunk:seed"
  if (learns_reward and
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
  size = {k: config[f"video_{k}"] for k in ("width", "height")
          if f"video_{k}" in config}
  _, preview = render.policy_video(
      config.task, env, policy_fn, params, path,
      episodes=config.video_episodes, episode_length=trainer.episode_length,
      header=[f"{config.algo} {config.task} step {step}"],
      key=jax.random.PRNGKey(config.seed), keep_every=4, **size)
  if preview is not None:
    log.add_video(step, "eval/video", preview[:, ::2, ::2],
                  render.control_fps(env) / 4)
  return path


def _feedback_watch(trainer, watchdog, step: int):
  """The watchdog's deadline on a feedback session; none while a person
  labels (that takes as long as it takes), and none between sessions (those
  calls return at once: timed, their zeros would set the sessions'
  deadline to the floor ``watchdog_min_s``)."""
  phases = trainer.reward_phases
  if phases.waits_for_human or not phases.session_due(step):
    return contextlib.nullcontext()
  return watchdog.watch("feedback", step, f"feedback session at step {step}")


def _compile(trainer, ts, step: int, watchdog) -> None:
  """Compiles the run's programs ahead of time, saying so, and installs the
  compiled executables on ``trainer``."""
  config = trainer.config
  keys = trainer.eval_keys(0)
  programs = [("train chunk", "train_chunk", trainer, (ts,)),
              ("evaluation", "evaluate", trainer, trainer.eval_args(ts, keys))]
  phases = trainer.reward_phases
  if (phases.learns and step < config.num_train_steps
      and not phases.waits_for_human):  # a person's: two programs
    programs.append(("feedback session", "feedback", phases,
                     phases.feedback_args(ts, 0)))
  names = ", ".join(p[0] for p in programs)
  _say(f"compiling {len(programs)} programs ({names})…", end="")
  start = time.perf_counter()
  with watchdog.watch("compile", step, f"compiling {names}"):
    for _, attr, owner, args in programs:
      setattr(owner, attr, getattr(owner, attr).lower(*args).compile())
  _say(f" done in {time.perf_counter() - start:.1f} s")


def check_machine(config, workdir: str, learns_reward: bool) -> None:
  """What a run needs beyond its config, checked before anything is built
  or compiled: an off-screen renderer (``video_frequency``, a person's
  pairs) and, for a person's run (``learns_reward`` with the ``human``
  teacher), a readable label log and a free port.

  Raises:
    render.RenderError: no renderer can be made (the message says what to
      install).
    logger.RunDirError: the run directory's labels.jsonl is damaged.
    config.ConfigError: ``human.port`` is taken.
  """
  from mrn_jax import logger as logger_lib
  human = (learns_reward and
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
    raise config_lib.ConfigError(
        server.port_error(config.human.host, config.human.port, e)) from None


def run(trainer, workdir: str, *, progress_bar=None,
        on_log: Callable | None = None,
        stop_when: Callable[[], str | None] | None = None) -> dict:
  """Runs a built trainer's experiment and writes its run directory
  (:func:`mrn_jax.train.train` builds the trainer from a config).

  A relaunch on the same workdir resumes from the last readable checkpoint
  and ends bit-identical to an uninterrupted run (every key is a function of
  the seed and the step, or lives in the checkpointed state).

  Args:
    trainer: a family's trainer (``mrn_jax.offpolicy.trainer.Trainer``,
      ``mrn_jax.ppo.trainer.PPOTrainer``) of a validated, resolved config.
    workdir: run directory (config.json, metrics.csv, tb/, checkpoints/).
    progress_bar: overrides ``config.progress_bar``.
    on_log: optional callback ``(step, metrics)`` after every log row.
    stop_when: optional, polled at every chunk boundary; a reason (a
      string) stops the run there with a checkpoint (:class:`Stopped`).

  Returns:
    The last logged metrics (with the final evaluation); with ``num_seeds``
    > 1 their mean over seeds (each seed's rows are in metrics.csv).

  Raises:
    logger.RunDirError, checkpoint.CheckpointError: bad input, before
      anything is compiled or written.
    NonFiniteError: a NaN/Inf; the last good checkpoint is kept.
    LabellingFailed: a person's pairs could not be rendered; a checkpoint
      was written, the labels given are kept.
    Stopped: ``stop_when`` gave a reason; a checkpoint was written.
    Interrupted: SIGINT/SIGTERM, after writing a checkpoint.
  """
  from mrn_jax import checkpoint, logger as logger_lib, watchdog as wd_lib

  config = trainer.config
  clock = time.perf_counter()  # time/wall_s of the first row counts from here
  _say(f"placement: {trainer.placement.describe()}")
  idle = trainer.placement.idle_warning()
  if idle:
    print(f"warning: {idle}", file=sys.stderr, flush=True)
  bar = config.progress_bar if progress_bar is None else progress_bar
  ckpt = checkpoint.Checkpointer(os.path.join(workdir, "checkpoints"),
                                 max_to_keep=config.get("checkpoints_kept",
                                                        checkpoint.MAX_TO_KEEP))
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
    if not complete:  # a person's label server (if one labels),
      # first, so its URL is printed before the minutes of compiling
      trainer.reward_phases.open(
          workdir, should_stop=lambda: stop.received is not None,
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
      clock = _stamp_wall(last, clock)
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
      try:
        with _feedback_watch(trainer, watchdog, step):
          ts, extra = trainer.reward_phases.before_chunk(ts, step)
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
      kind = _chunk_kind(config, step, trainer.reward_phases.learns)
      with watchdog.watch(kind, step, f"train chunk of steps {step}-{end}"):
        ts, metrics = trainer.train_chunk(ts)
        per_seed = chunks.host_metrics(metrics, trainer.num_seeds)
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
      clock = _stamp_wall(per_seed, clock)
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
    trainer.reward_phases.close()
    if log is not None:
      log.close()
  return logger_lib.seed_mean(last)

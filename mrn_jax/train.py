"""The entry of a run: validate the config once, build the trainer of its
algorithm's family, and hand it to the host loop.

* :func:`make_trainer`: the config's trainer, for code that drives the pure
  functions itself (rendering, benchmarks, tests);
* :func:`train`: a whole experiment, with its run directory
  (:func:`mrn_jax.runner.run`).

The families are the rows' ``family`` column of
:data:`mrn_jax.config.ALGORITHMS`: ``offpolicy`` (SAC, PEBBLE, SURF, RUNE,
MRN, RIME; :mod:`mrn_jax.offpolicy`) and ``ppo`` (PPO, PrefPPO;
:mod:`mrn_jax.ppo`). Nothing below this module imports a family's trainer.
"""

from __future__ import annotations

from typing import Callable

from mrn_jax import config as config_lib, runner
from mrn_jax.human.teacher import LabellingFailed
from mrn_jax.offpolicy.trainer import Trainer
from mrn_jax.ppo.trainer import PPOTrainer
from mrn_jax.runner import Interrupted, NonFiniteError, Stopped

FAMILIES = {"offpolicy": Trainer, "ppo": PPOTrainer}

__all__ = ["FAMILIES", "Interrupted", "LabellingFailed", "NonFiniteError",
           "Stopped", "make_trainer", "train"]


def _build(config):
  """The trainer of ``config``'s family, from a validated config."""
  return FAMILIES[config_lib.algorithm(config).family](config)


def make_trainer(config):
  """Validates ``config`` and builds the trainer of its algorithm's family.

  Raises:
    config.ConfigError: naming the first bad field, before anything is
      built.
  """
  config_lib.validate(config)
  return _build(config)


def train(config, workdir: str, *, progress_bar=None,
          on_log: Callable | None = None,
          stop_when: Callable[[], str | None] | None = None) -> dict:
  """Runs a whole experiment and writes its run directory.

  Validates ``config`` (``experiments/configs/*.py``), checks the run
  directory and the machine, builds the trainer of its family and runs it
  with :func:`mrn_jax.runner.run`, whose arguments, return value and
  exceptions these are. A relaunch on the same ``workdir`` resumes and ends
  bit-identical to an uninterrupted run.

  Raises:
    config.ConfigError, logger.RunDirError: bad input, before anything is
      built.
    render.RenderError: no renderer for the run's videos or a person's
      pairs, before anything is compiled.
    Any exception of :func:`mrn_jax.runner.run`.
  """
  from mrn_jax import logger as logger_lib  # pylint: disable=g-import-not-at-top

  config_lib.validate(config)
  logger_lib.check_workdir(workdir, config, config_lib.horizon_users(config),
                           config_lib.auto_fields(config))
  row = config_lib.algorithm(config)
  runner.check_machine(config, workdir, row.learns_reward)
  config = config_lib.resolved(config)  # trained with and stored resolved
  if not row.on_policy:
    envs_ = "env" if config.num_envs == 1 else "envs"
    print(f"update-to-data ratio {config.update_to_data:g} (SAC updates per "
          f"env step): {config_lib.updates_per_vectorised_step(config)} per "
          f"vectorised step of {config.num_envs} {envs_}", flush=True)
  return runner.run(_build(config), workdir, progress_bar=progress_bar,
                    on_log=on_log, stop_when=stop_when)

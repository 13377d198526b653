"""Validation of a PPO experiment config (the ``ppo`` section and the
general fields the on-policy trainer reads); every error names its field."""

from __future__ import annotations

import math

from mrn_jax.checks import check, positive_int
from mrn_jax.ppo import networks

CLIP_SCHEDULES = ("constant", "linear")


def horizon_users(config) -> list[str]:
  """The PPO fields scheduled by ``num_train_steps``: the linear clip
  schedule (ε decays to 0 there, :meth:`PPOTrainer._clip`)."""
  if config.ppo.clip_schedule == "linear":
    return ["ppo.clip_schedule='linear' (the clip ε decays to 0 at "
            "num_train_steps)"]
  return []


def _number(config, field: str, ok, expected: str):
  value = config.ppo[field]
  good = (isinstance(value, (int, float)) and not isinstance(value, bool)
          and math.isfinite(value) and ok(value))
  check(good, f"ppo.{field}", f"must be {expected}, got {value!r}")


def validate_ppo(config, learns_reward: bool) -> None:
  """Raises :class:`mrn_jax.checks.ConfigError` naming the first bad field.

  Checks the ``ppo`` section and how it fits the run: a chunk
  (``log_frequency``) is whole iterations of ``num_envs × unroll_length``
  steps, and a minibatch fits in a rollout (an epoch drops the remainder of
  a rollout that is not whole minibatches: a different random remainder
  each epoch). For PrefPPO also its own fields (the PbRL ones are checked
  by ``mrn_jax.config._validate_pbrl``).

  Args:
    config: the experiment config.
    learns_reward: whether its row of ``mrn_jax.config.ALGORITHMS`` learns
      the reward from preferences (PrefPPO).
  """
  check("ppo" in config, "ppo", "missing: a PPO config needs a ppo section "
        "(experiments/configs/ppo.py::add_ppo_fields)")
  for field in ("num_envs", "num_train_steps", "eval_frequency",
                "num_eval_episodes", "log_frequency", "ppo.unroll_length",
                "ppo.minibatch_size", "ppo.num_epochs", "ppo.hidden_dim",
                "ppo.hidden_depth"):
    positive_int(config, field)
  p = config.ppo
  rollout = config.num_envs * p.unroll_length
  check(config.log_frequency % rollout == 0, "log_frequency",
        f"{config.log_frequency} must be a multiple of num_envs × "
        f"ppo.unroll_length ({config.num_envs} × {p.unroll_length} = "
        f"{rollout}): a chunk is whole PPO iterations")
  check(p.minibatch_size <= rollout, "ppo.minibatch_size",
        f"{p.minibatch_size} is larger than a rollout (num_envs × "
        f"ppo.unroll_length = {rollout})")
  for field in ("eval_frequency", "num_train_steps"):
    check(config[field] % config.log_frequency == 0, field,
          f"{config[field]} must be a multiple of log_frequency "
          f"({config.log_frequency})")
  _number(config, "lr", lambda v: v > 0, "a finite number > 0")
  _number(config, "clip", lambda v: 0 < v < 1, "in (0, 1)")
  _number(config, "gae_lambda", lambda v: 0 <= v <= 1, "in [0, 1]")
  _number(config, "discount", lambda v: 0 < v <= 1, "in (0, 1]")
  for field in ("entropy_coef", "value_coef"):
    _number(config, field, lambda v: v >= 0, "a finite number >= 0")
  _number(config, "max_grad_norm", lambda v: v > 0, "a finite number > 0")
  _number(config, "obs_clip", lambda v: v > 0, "a finite number > 0")
  _number(config, "init_log_std", lambda v: True, "a finite number")
  for field in ("normalize_observations", "normalize_advantages"):
    check(isinstance(p[field], bool), f"ppo.{field}",
          f"must be True or False, got {p[field]!r}")
  check(p.clip_schedule in CLIP_SCHEDULES, "ppo.clip_schedule",
        f"unknown schedule {p.clip_schedule!r}; valid: "
        f"{', '.join(CLIP_SCHEDULES)}")
  check(p.activation in networks.ACTIVATIONS, "ppo.activation",
        f"unknown activation {p.activation!r}; valid: "
        f"{', '.join(networks.ACTIVATIONS)}")
  if learns_reward:
    _validate_prefppo(config)


def _validate_prefppo(config) -> None:
  """PrefPPO's fields beyond the PbRL ones (``config._validate_pbrl``)."""
  check(config.num_seed_steps == 0, "num_seed_steps",
        f"must be 0 for PrefPPO (PPO has no random-action phase; its "
        f"unsupervised phase starts at step 0), got {config.num_seed_steps!r}")
  check("unsup_num_epochs" in config.ppo, "ppo.unsup_num_epochs",
        "missing: PrefPPO's epochs per rollout in the unsupervised phase "
        "(experiments/configs/prefppo.py)")
  positive_int(config, "ppo.unsup_num_epochs")

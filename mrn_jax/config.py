"""Experiment config validation, run before anything is compiled.

Every error names the field at fault, so a bad command line fails in
milliseconds instead of after a compile.
"""

from __future__ import annotations

import dataclasses
import math

from mrn_jax.checks import ConfigError, check as _check
from mrn_jax.checks import positive_int as _positive_int
from mrn_jax.envs import registry
from mrn_jax.ppo import config as ppo_config
from mrn_jax.reward import teachers
from mrn_jax.reward.selection import FEED_TYPES
from mrn_jax.rl import networks


@dataclasses.dataclass(frozen=True)
class Algorithm:
  """What a config's ``algo`` plugs into the trainer: one row per algorithm
  of :data:`ALGORITHMS`. Only this module, the entry (:mod:`mrn_jax.train`)
  and the families' trainer constructors read a row; they hand its flags on
  as arguments (``tests/test_imports.py`` checks it)."""

  learns_reward: bool  # from preferences (PbRL); else the true reward
  family: str = "offpolicy"  # the trainer: SAC's (mrn_jax.offpolicy) or "ppo"
  meta: bool = False  # MRN's bilevel step (mrn_jax.meta)
  surf: bool = False  # SURF's semi-supervised, cropped reward training
  rune: bool = False  # RUNE's ensemble-std bonus on the SAC reward
  rime: bool = False  # RIME's trust filter, label flips and warm start
  qpa: bool = False  # QPA's policy-aligned queries and hybrid replay

  @property
  def on_policy(self) -> bool:
    """Whether the row trains with PPO (:mod:`mrn_jax.ppo`)."""
    return self.family == "ppo"


ALGORITHMS = {
    "sac": Algorithm(learns_reward=False),  # true reward, the upper bound
    "pebble": Algorithm(learns_reward=True),
    "surf": Algorithm(learns_reward=True, surf=True),
    "rune": Algorithm(learns_reward=True, rune=True),
    "mrn": Algorithm(learns_reward=True, meta=True),
    "rime": Algorithm(learns_reward=True, rime=True),
    "qpa": Algorithm(learns_reward=True, qpa=True),
    "ppo": Algorithm(learns_reward=False, family="ppo"),  # true reward
    "prefppo": Algorithm(learns_reward=True, family="ppo"),
}
ALGOS = tuple(ALGORITHMS)


def algos_of(family: str) -> tuple[str, ...]:
  """The algorithms a family trains (``"offpolicy"`` or ``"ppo"``)."""
  return tuple(a for a, row in ALGORITHMS.items() if row.family == family)

TEACHERS = tuple(teachers.TEACHERS)  # the scripted B-Pref teachers
HUMAN_TEACHER = "human"  # a person labels in a browser (mrn_jax.human)


def algorithm(config) -> Algorithm:
  """The config's row of :data:`ALGORITHMS`; ``reward.surf = True`` adds
  SURF's reward training to any preference-learning row (e.g. MRN)."""
  row = ALGORITHMS[config.algo]
  if row.learns_reward and config.reward.get("surf", False):
    row = dataclasses.replace(row, surf=True)
  return row


def rime_warmup_epochs(config) -> int:
  """RIME's learning-rate warmup in epochs: ``rime.num_warmup_steps``, or
  for -1 the official int(max_feedback / reward_batch × least_reward_update
  / 3 + 0.5) (a third of the sessions' least epochs)."""
  if config.rime.num_warmup_steps >= 0:
    return config.rime.num_warmup_steps
  r = config.reward
  return int(r.max_feedback / r.reward_batch
             * config.rime.least_reward_update / 3 + 0.5)


def replay_capacity(config) -> int:
  return config.replay_capacity or config.num_train_steps


def updates_per_vectorised_step(config) -> int:
  """SAC updates per step of the ``num_envs`` vectorised envs:
  ``update_to_data × num_envs`` (validated to be a whole number, so raising
  ``num_envs`` keeps the updates per env step, the algorithm, unchanged)."""
  return int(round(config.update_to_data * config.num_envs))


def horizon_users(config) -> list[str]:
  """What in the run is sized or scheduled by ``num_train_steps``, each as
  the field that makes it so and what it does; a resume may not change
  ``num_train_steps`` when this is not empty
  (:func:`mrn_jax.logger.check_workdir`).

  Off-policy: ``replay_capacity = 0`` sizes the replay buffer by it. PPO:
  the linear clip schedule decays ε to 0 at it, so a new horizon would make
  ε jump.
  """
  if algorithm(config).on_policy:
    return ppo_config.horizon_users(config)
  if config.replay_capacity == 0:
    return ["replay_capacity=0 (the replay buffer holds num_train_steps "
            "transitions)"]
  return []


def validate(config) -> None:
  """Raises :class:`ConfigError` naming the first bad field."""
  _check(config.algo in ALGOS, "algo",
         f"unknown algorithm {config.algo!r}; valid: {', '.join(ALGOS)}")
  try:
    task = registry.resolve_name(config.task)
  except ValueError as e:
    raise ConfigError(f"config.task: {e}") from None
  try:
    task_config = registry.task_config(task, **dict(config.env_overrides))
  except ValueError as e:
    raise ConfigError(f"config.env_overrides: {e}") from None
  if "physics_options" in task_config:
    from mrn_jax.envs import dmc  # pylint: disable=import-outside-toplevel
    try:
      dmc.check_physics_options(task_config.physics_options)
    except ValueError as e:
      raise ConfigError(f"config.env_overrides.physics_options: {e}") from None
  if "num_seeds" in config:
    _positive_int(config, "num_seeds")
  if "num_devices" in config:
    _check(isinstance(config.num_devices, int) and config.num_devices >= 0,
           "num_devices", "must be an int >= 0 (0: all local devices)")
  for field in ("num_envs", "num_train_steps", "eval_frequency",
                "num_eval_episodes", "log_frequency"):
    _positive_int(config, field)
  _check(config.log_frequency % config.num_envs == 0, "log_frequency",
         f"{config.log_frequency} must be a multiple of num_envs "
         f"({config.num_envs})")
  for field in ("eval_frequency", "num_train_steps"):
    _check(config[field] % config.log_frequency == 0, field,
           f"{config[field]} must be a multiple of log_frequency "
           f"({config.log_frequency})")
  _check(config.checkpoint_frequency >= 0 and
         config.checkpoint_frequency % config.log_frequency == 0,
         "checkpoint_frequency",
         "must be 0 or a non-negative multiple of log_frequency")
  if "checkpoints_kept" in config:  # else the Checkpointer's default
    kept = config.checkpoints_kept
    _check(isinstance(kept, int) and kept >= 1, "checkpoints_kept",
           f"{kept!r} must be a whole number of at least 1")
  video_frequency = config.get("video_frequency", 0)
  _check(isinstance(video_frequency, int) and video_frequency >= 0 and
         video_frequency % config.log_frequency == 0, "video_frequency",
         "must be 0 (no videos) or a non-negative multiple of log_frequency")
  if video_frequency:
    _check(registry.get_spec(config.task).family != "probe",
           "video_frequency", f"{config.task!r} is a probe: nothing to render")
    _positive_int(config, "video_episodes")
    for field in ("video_width", "video_height"):
      if field in config:  # else the renderer's default size
        _positive_int(config, field)
        _check(config[field] % 2 == 0, field,
               f"H.264 needs even sizes, got {config[field]}")
  for field in ("watchdog_factor", "watchdog_min_s"):
    value = config.get(field, 1.0)  # configs without it get the default
    _check(isinstance(value, (int, float)) and not isinstance(value, bool)
           and math.isfinite(value) and value >= 0, field,
           f"must be a finite number >= 0 (0 disables the watchdog), got "
           f"{value!r}")
  row = algorithm(config)
  if row.on_policy:
    ppo_config.validate_ppo(config, row.learns_reward)
  else:
    _validate_offpolicy(config)
  if row.learns_reward:
    _validate_pbrl(config, task_config)


def _validate_offpolicy(config) -> None:
  """The SAC family's fields: the learner, its replay buffer and how many
  updates it runs per env step."""
  for field in ("batch_size", "sac.hidden_dim", "sac.hidden_depth",
                "sac.target_update_period", "sac.actor_update_period"):
    _positive_int(config, field)
  _validate_update_to_data(config)
  _check(isinstance(config.num_seed_steps, int) and config.num_seed_steps >= 0,
         "num_seed_steps", f"must be >= 0, got {config.num_seed_steps!r}")
  _check(config.replay_capacity >= 0, "replay_capacity",
         f"must be >= 0 (0 means num_train_steps), got {config.replay_capacity}")
  _check(config.batch_size <= replay_capacity(config), "batch_size",
         f"{config.batch_size} is larger than the replay buffer "
         f"({replay_capacity(config)} transitions)")
  for field in ("discount", "tau"):
    value = config.sac[field]
    _check(0.0 < value <= 1.0, f"sac.{field}", f"must be in (0, 1], got {value}")
  for field in ("actor_lr", "critic_lr", "alpha_lr", "init_temperature"):
    _check(math.isfinite(config.sac[field]) and config.sac[field] > 0,
           f"sac.{field}", f"must be finite and > 0, got {config.sac[field]}")
  matmul_dtype = config.sac.get("matmul_dtype", "auto")
  _check(matmul_dtype in networks.MATMUL_DTYPES, "sac.matmul_dtype",
         f"unknown dtype {matmul_dtype!r}; valid: "
         f"{', '.join(networks.MATMUL_DTYPES)}")


def _validate_update_to_data(config) -> None:
  """``update_to_data`` (SAC updates per env step, all envs together) must
  give a whole number of updates per vectorised step at ``num_envs``."""
  ratio = config.update_to_data
  _check(isinstance(ratio, (int, float)) and not isinstance(ratio, bool)
         and math.isfinite(ratio) and ratio > 0, "update_to_data",
         f"must be a finite number > 0 (SAC updates per env step; 1.0 is the "
         f"paper's), got {ratio!r}")
  per_step = ratio * config.num_envs
  if per_step < 0.5 or abs(per_step - round(per_step)) > 1e-9:
    raise ConfigError(
        f"config.update_to_data={ratio:g} with config.num_envs="
        f"{config.num_envs} asks for {per_step:g} SAC updates per vectorised "
        f"step; update_to_data × num_envs must be a whole number >= 1")


def auto_fields(config) -> dict:
  """The fields ``config`` leaves to the machine (``'auto'``), each with
  what it resolves to here: ``{'sac.matmul_dtype': 'bfloat16'}`` on a CPU
  with native bf16 matmuls (:func:`networks.matmul_dtype_name`); empty when
  the dtype is set explicitly."""
  if config.sac.get("matmul_dtype", "auto") != "auto":
    return {}
  return {"sac.matmul_dtype": networks.matmul_dtype_name("auto")}


def resolved(config):
  """A copy of ``config`` with each of its :func:`auto_fields` set to what
  it resolves to here. A run trains on, and stores, the resolved config, so
  a resume elsewhere keeps its precision (``logger.check_workdir``)."""
  out = config.copy_and_resolve_references()
  with out.unlocked():
    for field, value in auto_fields(config).items():
      section, name = field.split(".")
      out[section][name] = value
  return out


def _validate_human(config) -> None:
  """A person labels one run, from rendered MuJoCo segments."""
  _check(config.get("num_seeds", 1) == 1, "num_seeds",
         f"reward.teacher='human' labels one seed's queries; got num_seeds="
         f"{config.get('num_seeds')}")
  _check(not algorithm(config).surf, "reward.teacher",
         "'human' does not run with SURF (its sessions label inside the "
         "compiled program)")
  _check(registry.get_spec(config.task).family != "probe", "reward.teacher",
         f"'human' needs a rendered task; {config.task!r} is a probe")
  h = config.human
  for field in ("video_width", "video_height", "fps"):
    _positive_int(config, f"human.{field}")
  _check(h.video_width % 2 == 0 and h.video_height % 2 == 0,
         "human.video_width",
         "H.264 needs even sizes: video_width and video_height must be even")
  _check(isinstance(h.port, int) and 0 <= h.port < 65536, "human.port",
         f"must be 0 (any free port) or a port number, got {h.port!r}")


def _validate_pbrl(config, task_config) -> None:
  r = config.reward
  for field in ("ensemble_size", "hidden_dim", "hidden_depth", "batch_size",
                "segment_length", "max_feedback", "reward_batch",
                "num_interact", "reward_update", "large_batch",
                "num_episodes"):
    _positive_int(config, f"reward.{field}")
  _check(r.max_feedback >= r.reward_batch, "reward.max_feedback",
         f"{r.max_feedback} is smaller than reward.reward_batch "
         f"({r.reward_batch}): not even one feedback session fits")
  _check(r.feed_type in FEED_TYPES, "reward.feed_type",
         f"unknown feed_type {r.feed_type!r}; valid: "
         + ", ".join(f"{k} ({v})" for k, v in FEED_TYPES.items()))
  _check(r.teacher in TEACHERS + (HUMAN_TEACHER,), "reward.teacher",
         f"unknown teacher {r.teacher!r}; valid: "
         f"{', '.join(TEACHERS + (HUMAN_TEACHER,))}")
  eps = r.teacher_eps_mistake
  _check(_is_number(eps) and 0 <= eps <= 1, "reward.teacher_eps_mistake",
         f"must be a probability, a number in [0, 1], got {eps!r}")
  if r.teacher == HUMAN_TEACHER:
    _validate_human(config)
  episode_length = int(task_config.episode_length)
  stored = r.segment_length + (2 * config.surf.window
                                if algorithm(config).surf else 0)
  _check(stored <= episode_length, "reward.segment_length",
         f"{r.segment_length} (stored with SURF's 2·surf.window extra: "
         f"{stored}) is longer than an episode ({episode_length} steps)"
         if stored != r.segment_length else
         f"{r.segment_length} is longer than an episode ({episode_length} "
         "steps)")
  _check(r.dataset_capacity == 0 or r.dataset_capacity >= r.max_feedback,
         "reward.dataset_capacity", "must be 0 or >= reward.max_feedback")
  _check(r.lr > 0, "reward.lr", "must be > 0")
  u = config.unsup
  _check(u.num_unsup_steps >= 0, "unsup.num_unsup_steps", "must be >= 0")
  _positive_int(config, "unsup.knn_k")
  _check(u.reset_update >= 0, "unsup.reset_update", "must be >= 0")
  start = config.num_seed_steps + u.num_unsup_steps
  _check(start % config.log_frequency == 0, "unsup.num_unsup_steps",
         f"num_seed_steps + num_unsup_steps ({start}) must be a multiple of "
         f"log_frequency ({config.log_frequency}): feedback happens between "
         "chunks")
  _check(start >= episode_length * config.num_envs, "unsup.num_unsup_steps",
         f"num_seed_steps + num_unsup_steps ({start}) must cover at least one "
         f"episode per env ({episode_length} × {config.num_envs} steps): "
         "queries are drawn from stored episodes")
  _check(r.num_interact % config.log_frequency == 0, "reward.num_interact",
         f"{r.num_interact} must be a multiple of log_frequency "
         f"({config.log_frequency})")
  row = algorithm(config)
  if row.surf:
    _validate_surf(config)
  if row.rune:
    _check(config.rune.beta0 >= 0, "rune.beta0", "must be >= 0")
    _check(0 <= config.rune.decay < 1, "rune.decay", "must be in [0, 1)")
  if row.rime:
    _validate_rime(config, row)
  if row.qpa:
    _validate_qpa(config)
  if row.meta:
    _positive_int(config, "meta.num_meta_steps")
    n, chunk = config.meta.num_meta_steps, config.log_frequency
    _check(n % config.num_envs == 0, "meta.num_meta_steps",
           f"{n} must be a multiple of num_envs ({config.num_envs})")
    _check(n % chunk == 0 or chunk % n == 0, "meta.num_meta_steps",
           f"{n} must divide or be a multiple of log_frequency ({chunk}): a "
           "bilevel step runs at the end of a block of the chunk")
    _check(config.meta.outer_weight >= 0, "meta.outer_weight", "must be >= 0")


def _validate_surf(config) -> None:
  s = config.surf
  for field in ("mu", "inv_label_ratio", "reward_update"):
    _positive_int(config, f"surf.{field}")
  _check(isinstance(s.window, int) and s.window >= 0, "surf.window",
         f"must be an int >= 0, got {s.window!r}")
  _check(isinstance(s.crop_range, int) and 0 <= s.crop_range <= s.window,
         "surf.crop_range",
         f"must be an int in [0, surf.window = {s.window}] (a crop stays "
         f"inside the stored segment), got {s.crop_range!r}")
  _check(0.5 <= s.threshold_u <= 1.0, "surf.threshold_u",
         f"must be in [0.5, 1], got {s.threshold_u}")
  _check(s.lambda_u >= 0, "surf.lambda_u", "must be >= 0")
  _check(s.unlabelled_capacity >= 0, "surf.unlabelled_capacity",
         "must be >= 0 (0: ten sessions' unlabelled pairs)")


def _validate_rime(config, row) -> None:
  m = config.rime
  _check(not row.surf, "reward.surf",
         "RIME's sessions do not combine with SURF's reward training")
  _check(_is_number(m.threshold_alpha) and m.threshold_alpha >= 0,
         "rime.threshold_alpha", f"must be a number >= 0, got "
         f"{m.threshold_alpha!r}")
  _check(_is_number(m.threshold_beta_min) and m.threshold_beta_min >= 0,
         "rime.threshold_beta_min", f"must be a number >= 0, got "
         f"{m.threshold_beta_min!r}")
  _check(_is_number(m.threshold_beta_init)
         and m.threshold_beta_init >= m.threshold_beta_min,
         "rime.threshold_beta_init",
         f"must be a number >= rime.threshold_beta_min "
         f"({m.threshold_beta_min}), got {m.threshold_beta_init!r}")
  _positive_int(config, "rime.beta_decay_epochs")
  _check(_is_number(m.flipping_tau) and 0 < m.flipping_tau < 1,
         "rime.flipping_tau", f"must be in (0, 1), got {m.flipping_tau!r}")
  _check(_is_number(m.stop_accuracy) and 0 <= m.stop_accuracy <= 1,
         "rime.stop_accuracy", f"must be in [0, 1], got {m.stop_accuracy!r}")
  for field, low in (("least_reward_update", 0), ("num_warmup_steps", -1),
                     ("warm_start_updates", 0)):
    value = m[field]
    _check(isinstance(value, int) and not isinstance(value, bool)
           and value >= low, f"rime.{field}",
           f"must be an int >= {low}, got {value!r}")


def _validate_qpa(config) -> None:
  q = config.qpa
  _check(not algorithm(config).surf, "reward.surf",
         "QPA's sessions do not combine with SURF's reward training")
  _positive_int(config, "qpa.num_recent_episodes")
  _check(q.num_recent_episodes <= config.reward.num_episodes,
         "qpa.num_recent_episodes",
         f"{q.num_recent_episodes} is more than the episode store keeps "
         f"(reward.num_episodes = {config.reward.num_episodes})")
  _check(_is_number(q.recent_fraction) and 0 <= q.recent_fraction <= 1,
         "qpa.recent_fraction",
         f"must be a number in [0, 1], got {q.recent_fraction!r}")


def _is_number(value) -> bool:
  return (isinstance(value, (int, float)) and not isinstance(value, bool)
          and math.isfinite(value))

"""Every config file loads and validates; bad values fail naming the field."""

import importlib
import pathlib

import pytest

from experiments.configs import tasks
from mrn_jax import config as config_lib
from mrn_jax import envs

CONFIG_DIR = pathlib.Path(__file__).parents[1] / "experiments" / "configs"
VARIANTS = ("sac", "pebble", "surf", "rune", "mrn", "rime", "qpa")
ON_POLICY = ("ppo", "prefppo")  # tests/test_ppo.py, tests/test_prefppo.py
NOT_VARIANTS = ("__init__", "default", "tasks")  # shared by the variants


def _load(variant, arg):
  return importlib.import_module(f"experiments.configs.{variant}").get_config(arg)


@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize("arg", ["tiny", "probe", "demo", *tasks.TASKS,
                                 *(f"{t}_cpu" for t in tasks.TASKS)])
def test_config_loads_and_validates(variant, arg):
  config = _load(variant, arg)
  assert config.algo == variant
  assert config.task in envs.list_tasks(), config.task  # every task exists
  config_lib.validate(config)


def test_every_config_file_is_a_tested_variant():
  """A new ``experiments/configs/<algo>.py`` must join :data:`VARIANTS` (or
  the on-policy ones), so the test above loads it for every task."""
  files = {p.stem for p in CONFIG_DIR.glob("*.py")} - set(NOT_VARIANTS)
  assert files == set(VARIANTS) | set(ON_POLICY), files
  assert set(VARIANTS) | set(ON_POLICY) == set(config_lib.ALGOS)


def test_a_missing_task_family_module_is_an_error(monkeypatch):
  """A family module that is not installed is named, not skipped (its
  tasks would be "unknown" with no word why)."""
  from mrn_jax.envs import registry
  monkeypatch.setattr(registry, "_FAMILY_MODULES",
                      registry._FAMILY_MODULES + ("mrn_jax.envs.nope",))
  monkeypatch.setattr(registry, "_loaded", False)
  with pytest.raises(registry.MissingFamilyError,
                     match="task family module mrn_jax.envs.nope is missing"):
    envs.list_tasks()


def test_paper_values():
  walker = _load("mrn", "walker_walk")
  assert (walker.sac.hidden_dim, walker.sac.hidden_depth, walker.batch_size) == (
      1024, 2, 1024)
  assert walker.meta.num_meta_steps == 1000 and walker.reward.max_feedback == 100
  assert walker.num_seed_steps == 1000 and walker.unsup.num_unsup_steps == 9000
  hammer = _load("pebble", "hammer")
  assert (hammer.sac.hidden_dim, hammer.sac.hidden_depth, hammer.batch_size) == (
      256, 3, 512)
  assert hammer.sac.critic_lr == 3e-4 and hammer.reward.max_feedback == 10_000
  assert _load("sac", "cheetah_run").num_seed_steps == 5000
  assert _load("mrn", "sweep-into").meta.num_meta_steps == 10_000


def test_every_field_is_commented():
  for path in CONFIG_DIR.glob("default.py"):
    for line in path.read_text().splitlines():
      if line.strip().startswith("c.") and "=" in line and "ConfigDict()" not in line:
        assert "#" in line, f"uncommented field in {path.name}: {line.strip()}"


@pytest.mark.parametrize("field,value,match", [
    ("num_train_steps", -5, "config.num_train_steps"),
    ("task", "nope", "config.task: unknown task 'nope'"),
    ("algo", "ppo2", "config.algo"),
    ("batch_size", 10_000, "config.batch_size: 10000 is larger than the replay"),
    ("reward.max_feedback", 2, "config.reward.max_feedback: 2 is smaller"),
    ("reward.feed_type", 7, "config.reward.feed_type: unknown feed_type 7"),
    ("reward.surf", True, None),  # valid: SURF's reward training on MRN
    ("surf.crop_range", 6, "config.surf.crop_range: must be an int in"),
    ("surf.threshold_u", 1.5, "config.surf.threshold_u: must be in"),
    ("surf.mu", 0, "config.surf.mu: must be a positive integer"),
    ("reward.teacher", "sloppy", "config.reward.teacher: unknown teacher"),
    ("reward.teacher_eps_mistake", 1.5, "config.reward.teacher_eps_mistake: "
     "must be a probability"),
    ("reward.teacher_eps_mistake", -0.1, "config.reward.teacher_eps_mistake: "
     "must be a probability"),
    ("reward.segment_length", 5000, "config.reward.segment_length: 5000 is longer"),
    ("sac.matmul_dtype", "float16", "config.sac.matmul_dtype: unknown dtype"),
    ("checkpoints_kept", 0, "config.checkpoints_kept: 0 must be a whole"),
    ("rime.flipping_tau", 1.0, "config.rime.flipping_tau: must be in"),
    ("rime.threshold_beta_init", 0.5, "config.rime.threshold_beta_init: "
     "must be a number >= rime.threshold_beta_min"),
    ("rime.threshold_alpha", -1.0, "config.rime.threshold_alpha: must be"),
    ("rime.beta_decay_epochs", 0, "config.rime.beta_decay_epochs: must be a"),
    ("rime.stop_accuracy", 1.5, "config.rime.stop_accuracy: must be in"),
    ("rime.num_warmup_steps", -2, "config.rime.num_warmup_steps: must be an"),
    ("rime.least_reward_update", -1, "config.rime.least_reward_update: must"),
    ("rime.warm_start_updates", -1, "config.rime.warm_start_updates: must"),
    ("qpa.num_recent_episodes", 0, "config.qpa.num_recent_episodes: must be"),
    ("qpa.num_recent_episodes", 101, "config.qpa.num_recent_episodes: 101 is "
     "more than the episode store keeps"),
    ("qpa.recent_fraction", 1.5, "config.qpa.recent_fraction: must be a"),
    ("qpa.recent_fraction", -0.1, "config.qpa.recent_fraction: must be a"),
])
def test_bad_values_name_the_field(field, value, match):
  variant = field.split(".")[0] if field.startswith(
      ("surf.", "rime.", "qpa.")) else "mrn"
  config = _load(variant, "tiny")
  section = config
  *parents, leaf = field.split(".")
  for p in parents:
    section = section[p]
  section[leaf] = value
  if match is None:
    config_lib.validate(config)
    return
  with pytest.raises(config_lib.ConfigError, match=match):
    config_lib.validate(config)


def test_unknown_env_override_lists_valid_keys():
  config = _load("sac", "tiny")
  config.env_overrides.not_a_field = 1
  with pytest.raises(config_lib.ConfigError, match="valid keys: .*episode_length"):
    config_lib.validate(config)


def test_cpu_size_and_its_per_task_overrides():
  walker = _load("sac", "walker_walk_cpu")
  assert (walker.sac.hidden_dim, walker.batch_size, walker.num_envs) == (
      256, 256, 4)
  assert walker.update_to_data == 0.25 and walker.num_train_steps == 100_000
  quadruped = _load("mrn", "quadruped_walk_cpu")
  assert quadruped.update_to_data == 1.0  # one update per env step
  assert quadruped.num_eval_episodes == 20
  assert quadruped.num_train_steps == quadruped.replay_capacity == 300_000
  assert quadruped.sac.actor_lr == 1e-4 and quadruped.meta.num_meta_steps == 3000


def test_surf_field_checks_apply_to_mrn_with_reward_surf():
  config = _load("mrn", "tiny")
  config.surf.crop_range = 6  # unused by plain MRN
  config_lib.validate(config)
  config.reward.surf = True
  with pytest.raises(config_lib.ConfigError, match="config.surf.crop_range"):
    config_lib.validate(config)
  config = _load("rune", "tiny")
  config.rune.decay = 1.0
  with pytest.raises(config_lib.ConfigError, match="config.rune.decay"):
    config_lib.validate(config)


def test_algorithm_table_rows():
  rows = {name: config_lib.algorithm(_load(name, "tiny"))
          for name in ("sac", "pebble", "surf", "rune", "mrn", "rime", "qpa")}
  assert not rows["sac"].learns_reward and rows["pebble"].learns_reward
  assert rows["surf"].surf and not rows["surf"].meta
  assert rows["rune"].rune and rows["mrn"].meta
  assert rows["rime"].rime and rows["rime"].learns_reward
  assert not any(rows[n].rime for n in ("sac", "pebble", "surf", "rune", "mrn"))
  assert rows["qpa"].qpa and rows["qpa"].learns_reward
  assert not any(rows[n].qpa for n in ("sac", "pebble", "surf", "rune", "mrn",
                                       "rime"))
  config = _load("qpa", "tiny")
  config.reward.surf = True
  with pytest.raises(config_lib.ConfigError, match="config.reward.surf: QPA"):
    config_lib.validate(config)
  config = _load("rime", "tiny")
  config.reward.surf = True
  with pytest.raises(config_lib.ConfigError, match="config.reward.surf: RIME"):
    config_lib.validate(config)
  config = _load("mrn", "tiny")
  config.reward.surf = True
  assert config_lib.algorithm(config).surf and config_lib.algorithm(config).meta
  surf = _load("surf", "walker_walk")
  assert (surf.surf.inv_label_ratio, surf.surf.reward_update) == (100, 1000)
  hammer = _load("surf", "hammer")
  assert (hammer.surf.inv_label_ratio, hammer.surf.reward_update) == (10, 20)
  assert (surf.surf.mu, hammer.surf.mu) == (4, 4)
  walker_cpu, hammer_cpu = _load("surf", "walker_walk_cpu"), _load(
      "surf", "hammer_cpu")  # the CPU size's SURF session
  assert (walker_cpu.surf.reward_update, walker_cpu.surf.mu) == (100, 1)
  assert (hammer_cpu.surf.reward_update, hammer_cpu.surf.mu) == (20, 1)
  assert walker_cpu.surf.inv_label_ratio == 100


def test_rime_values():
  """RIME's run_parallel.sh and train_RIME.py: α 0.5, β 3 → 1 over k = 60
  (DMC) or 600 (Meta-world) epochs, τ 0.001, least_reward_update 15 or 5,
  reward_update 50 or 10, 2000 unsupervised steps on cheetah_run, warmup
  int(sessions × least_reward_update / 3 + 0.5) epochs."""
  walker = _load("rime", "walker_walk")
  m = walker.rime
  assert (m.threshold_alpha, m.threshold_beta_init, m.threshold_beta_min,
          m.flipping_tau, m.beta_decay_epochs, m.least_reward_update) == (
              0.5, 3.0, 1.0, 0.001, 60, 15)
  assert (m.stop_accuracy, m.warm_start_updates) == (0.98, 5)
  assert walker.reward.reward_update == 50
  assert walker.unsup.num_unsup_steps == 9000
  assert config_lib.rime_warmup_epochs(walker) == 50  # 10 sessions × 15 / 3
  assert _load("rime", "cheetah_run").unsup.num_unsup_steps == 2000
  assert _load("rime", "cheetah_run_cpu").unsup.num_unsup_steps == 9000
  hammer = _load("rime", "hammer")
  assert (hammer.rime.beta_decay_epochs, hammer.rime.least_reward_update,
          hammer.reward.reward_update) == (600, 5, 10)
  assert config_lib.rime_warmup_epochs(hammer) == 333  # 200 × 5 / 3
  assert config_lib.rime_warmup_epochs(_load("rime", "hammer_cpu")) == 17
  walker.rime.num_warmup_steps = 7
  assert config_lib.rime_warmup_epochs(walker) == 7


def test_qpa_values():
  """QPA's run_QPA.sh and train_QPA.yaml: N (max_reward_buffer_size) 10 on
  DMC, 30 drawer-open, 60 door-open; ω (her_ratio) 0.5; one reward model,
  uniform queries; walker 500k steps; its budgets and schedules; the CPU
  size keeps its own budget and schedule."""
  walker = _load("qpa", "walker_walk")
  assert (walker.qpa.num_recent_episodes, walker.qpa.recent_fraction) == (
      10, 0.5)
  assert (walker.reward.ensemble_size, walker.reward.feed_type) == (1, 0)
  assert walker.num_train_steps == 500_000 and walker.sac.actor_lr == 5e-4
  assert walker.reward.reward_update == 2000
  quadruped = _load("qpa", "quadruped_walk")
  assert (quadruped.reward.max_feedback, quadruped.reward.reward_batch,
          quadruped.reward.num_interact) == (1000, 100, 30_000)
  door, drawer = _load("qpa", "door-open"), _load("qpa", "drawer-open")
  assert (door.qpa.num_recent_episodes, drawer.qpa.num_recent_episodes) == (
      60, 30)
  assert (door.reward.max_feedback, door.reward.reward_batch,
          door.reward.reward_update, door.sac.critic_lr) == (3000, 30, 200,
                                                             1e-4)
  assert _load("qpa", "hammer").qpa.num_recent_episodes == 30
  assert _load("qpa", "hammer").reward.max_feedback == 10_000  # PEBBLE's
  door_cpu = _load("qpa", "door-open_cpu")
  assert door_cpu.qpa.num_recent_episodes == 60
  assert (door_cpu.reward.max_feedback, door_cpu.num_train_steps) == (
      100, 100_000)
  assert _load("qpa", "tiny").reward.ensemble_size == 1

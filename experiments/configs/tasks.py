"""Per-task settings of the paper and the official scripts.

``apply(config, task)`` writes a task's row into a config made by
``default.get_config()``.
"""

# task: (family, SAC lr, max_feedback, reward_batch, num_interact,
#        reward_update, num_meta_steps N)
TASKS = {
    "walker_walk": ("dmc", 5e-4, 100, 10, 20_000, 50, 1000),
    "cheetah_run": ("dmc", 5e-4, 100, 10, 20_000, 50, 5000),
    "quadruped_walk": ("dmc", 1e-4, 700, 70, 30_000, 50, 3000),
    "button-press": ("metaworld", 3e-4, 100, 10, 5000, 10, 5000),
    "window-open": ("metaworld", 3e-4, 100, 10, 5000, 10, 5000),
    "door-open": ("metaworld", 3e-4, 1000, 10, 5000, 10, 5000),
    "drawer-open": ("metaworld", 3e-4, 1000, 10, 5000, 10, 5000),
    "sweep-into": ("metaworld", 3e-4, 4000, 50, 5000, 10, 10_000),
    "hammer": ("metaworld", 3e-4, 10_000, 50, 5000, 20, 5000),
}

# The other DM Control tasks (mrn_jax.envs.dmc): the paper gives them no
# settings, so they take the official code's defaults (its agent config's
# lr 1e-4; train_PEBBLE.yaml's 1400 labels, 128 per session every 5000
# steps, 200 epochs; train_MRN.yaml's N = 5000).
OFFICIAL_DMC_DEFAULTS = ("dmc", 1e-4, 1400, 128, 5000, 200, 5000)
TASKS.update({task: OFFICIAL_DMC_DEFAULTS for task in (
    "acrobot_swingup", "acrobot_swingup_sparse", "ball_in_cup_catch",
    "cartpole_balance", "cartpole_balance_sparse", "cartpole_swingup",
    "cartpole_swingup_sparse", "finger_spin", "finger_turn_easy",
    "finger_turn_hard", "fish_swim", "hopper_hop", "hopper_stand",
    "humanoid_run", "humanoid_stand", "humanoid_walk", "pendulum_swingup",
    "point_mass_easy", "reacher_easy", "reacher_hard", "swimmer_swimmer6",
    "walker_run", "walker_stand")})

# family: (hidden_dim, hidden_depth, batch_size)
NETWORKS = {"dmc": (1024, 2, 1024), "metaworld": (256, 3, 512)}

# SURF per family: (inv_label_ratio, reward_update). SURF's scripts give
# walker_walk (100, 1000) and hammer (10, 20); the other DMC tasks take
# walker's values and the other Meta-world tasks hammer's.
SURF = {"dmc": (100, 1000), "metaworld": (10, 20)}


# RIME per family: (beta_decay_epochs k, least_reward_update, reward_update),
# from RIME's train_RIME.py (k) and run_parallel.sh (the others).
RIME = {"dmc": (60, 15, 50), "metaworld": (600, 5, 10)}

# RIME's script runs cheetah_run with 2000 unsupervised steps (9000 elsewhere).
RIME_UNSUP_STEPS = {"cheetah_run": 2000}


# QPA per task, from QPA's run_QPA.sh: (N = max_reward_buffer_size, SAC lr,
# num_train_steps, max_feedback, reward_batch, num_interact, reward_update).
# Its DMC reward_update (2000) counts passes over the labelled pairs per
# session; here it caps the epochs of PEBBLE's early-stopped session. The
# tasks its script leaves out keep the PEBBLE values and take N = 10 (DMC)
# or 30 (Meta-world, the script's drawer-open value).
QPA = {
    "walker_walk": (10, 5e-4, 500_000, 100, 10, 20_000, 2000),
    "cheetah_run": (10, 5e-4, 1_000_000, 100, 10, 20_000, 2000),
    "quadruped_walk": (10, 1e-4, 1_000_000, 1000, 100, 30_000, 2000),
    "drawer-open": (30, 1e-4, 1_000_000, 3000, 30, 5000, 200),
    "door-open": (60, 1e-4, 1_000_000, 3000, 30, 5000, 200),
}
QPA_DEFAULT_N = {"dmc": 10, "metaworld": 30}


def qpa(config, task: str, cpu_size: bool = False):
  """Sets QPA's N for ``task`` (:data:`QPA` or :data:`QPA_DEFAULT_N`) and,
  at the paper size, the rest of its :data:`QPA` row (the CPU size keeps
  its budget and schedule)."""
  row = QPA.get(task)
  if row is None:
    config.qpa.num_recent_episodes = QPA_DEFAULT_N[TASKS[task][0]]
    return config
  config.qpa.num_recent_episodes = row[0]
  if not cpu_size:
    lr, steps, max_feedback, reward_batch, num_interact, reward_update = row[1:]
    config.sac.actor_lr = config.sac.critic_lr = lr
    config.num_train_steps = steps
    config.reward.max_feedback = max_feedback
    config.reward.reward_batch = reward_batch
    config.reward.num_interact = num_interact
    config.reward.reward_update = reward_update
  return config


def rime(config, task: str, cpu_size: bool = False):
  """Sets RIME's per-family values (:data:`RIME`) for ``task`` and, at the
  paper size, its unsupervised steps (:data:`RIME_UNSUP_STEPS`; the CPU
  size's 4 envs need 4 episodes before the first session)."""
  family = TASKS[task][0]
  (config.rime.beta_decay_epochs, config.rime.least_reward_update,
   config.reward.reward_update) = RIME[family]
  if not cpu_size and task in RIME_UNSUP_STEPS:
    config.unsup.num_unsup_steps = RIME_UNSUP_STEPS[task]
  return config


def apply(config, task: str):
  """Sets ``config`` to the paper's values for ``task`` and returns it."""
  if task not in TASKS:
    raise ValueError(f"no paper settings for task {task!r}; known: "
                     f"{', '.join(sorted(TASKS))}")
  family, lr, max_feedback, reward_batch, num_interact, reward_update, n = (
      TASKS[task])
  hidden_dim, hidden_depth, batch_size = NETWORKS[family]
  config.task = task
  config.sac.hidden_dim = hidden_dim
  config.sac.hidden_depth = hidden_depth
  config.batch_size = batch_size
  config.sac.actor_lr = lr
  config.sac.critic_lr = lr
  config.reward.max_feedback = max_feedback
  config.reward.reward_batch = reward_batch
  config.reward.num_interact = num_interact
  config.reward.reward_update = reward_update
  config.meta.num_meta_steps = n
  config.surf.inv_label_ratio, config.surf.reward_update = SURF[family]
  return config


def tiny(config):
  """A CPU demo/test size: small networks, short run, frequent feedback."""
  config.task = "cheetah_run"
  config.num_train_steps = 3000
  config.num_seed_steps = 500
  config.batch_size = 64
  config.sac.hidden_dim = 64
  config.sac.hidden_depth = 2
  config.eval_frequency = 1000
  config.num_eval_episodes = 2
  config.log_frequency = 500
  config.env_overrides.episode_length = 250
  config.reward.hidden_dim = 32
  config.reward.segment_length = 25
  config.reward.max_feedback = 20
  config.reward.reward_batch = 5
  config.reward.num_interact = 500
  config.reward.reward_update = 5
  config.reward.num_episodes = 10
  config.unsup.num_unsup_steps = 500
  config.unsup.reset_update = 10
  config.meta.num_meta_steps = 250
  config.surf.inv_label_ratio = 10
  config.surf.reward_update = 50
  return config


# Per-task changes to the CPU size. quadruped_walk: one update per env step
# (the paper's ratio; one per 4 env steps did not learn in 60k steps), 300k
# steps, and 20 evaluation episodes, since the random initial orientation
# spreads single returns over 0-500 even for a fixed policy.
# Meta-world: one update per env step too (the paper's ratio).
CPU_OVERRIDES = {
    "quadruped_walk": dict(update_to_data=1.0, num_train_steps=300_000,
                           replay_capacity=300_000, num_eval_episodes=20),
    **{task: dict(update_to_data=1.0) for task, row in TASKS.items()
       if row[0] == "metaworld"},
}


# SURF's session at the CPU size. The paper's walker_walk session trains
# 1000 epochs of the labelled pairs with 4× as many unlabelled pairs per
# minibatch; its first session (10 labels, 79 iterations over 3 seeds) ran
# past 600 s on one core, and the tenth would run 10× as many iterations.
# Here: at most 100 epochs per session (PEBBLE's cap is 50) and as many
# unlabelled pairs as labelled ones per minibatch.
CPU_SURF = dict(reward_update=100, mu=1)


def cpu_surf(config):
  """Sets SURF's session to :data:`CPU_SURF` (``reward_update``: at most)."""
  config.surf.reward_update = min(config.surf.reward_update,
                                  CPU_SURF["reward_update"])
  config.surf.mu = CPU_SURF["mu"]
  return config


def cpu(config, task: str):
  """The paper's task settings at a CPU size: 256×2 networks, batch 256,
  4 envs, one update per 4 env steps (``update_to_data`` 0.25), 100k steps,
  100 labels spent by 55k steps (a session every 5000 steps), SURF's session
  at :data:`CPU_SURF`; then ``CPU_OVERRIDES[task]``."""
  apply(config, task)
  config.sac.hidden_dim, config.sac.hidden_depth, config.batch_size = 256, 2, 256
  config.num_envs = 4
  config.update_to_data = 0.25
  config.num_train_steps = 100_000
  config.replay_capacity = 100_000
  config.eval_frequency = 10_000
  config.reward.max_feedback = 100
  config.reward.reward_batch = 10
  config.reward.num_interact = 5000
  cpu_surf(config)
  for field, value in CPU_OVERRIDES.get(task, {}).items():
    setattr(config, field, value)
  return config


def probe(config):
  """The tests' size: ``tiny`` on the pure-JAX ``point_probe`` task (compiles
  in seconds), 1000 steps, feedback every 100 steps from step 200."""
  tiny(config)
  config.task = "point_probe"
  config.env_overrides.episode_length = 50
  config.num_train_steps = 1000
  config.num_seed_steps = 100
  config.unsup.num_unsup_steps = 100
  config.log_frequency = 100
  config.eval_frequency = 500
  config.num_eval_episodes = 4
  config.reward.segment_length = 10
  config.reward.max_feedback = 20
  config.reward.reward_batch = 5
  config.reward.num_interact = 100
  config.meta.num_meta_steps = 50
  config.progress_bar = False
  return config


def demo(config):
  """The CLI's no-argument run: cartpole_swingup, 40k steps, 50 labels, in
  about 2 minutes of one CPU core with compiling; the true return rises
  from near 0 at step 0 as the policy learns to swing the pole."""
  config.task = "cartpole_swingup"
  config.num_envs = 4
  config.update_to_data = 0.25  # one update per vectorised step
  config.num_train_steps = 40_000
  config.num_seed_steps = 1000
  config.unsup.num_unsup_steps = 3000
  config.batch_size = 128
  config.sac.hidden_dim, config.sac.hidden_depth = 128, 2
  config.eval_frequency = 10_000
  config.num_eval_episodes = 4
  config.reward.hidden_dim = 64
  config.reward.max_feedback = 50
  config.reward.reward_batch = 10
  config.reward.num_interact = 2000
  config.reward.reward_update = 20
  config.meta.num_meta_steps = 1000
  return config


def select(config, arg: str):
  """``tiny``, ``probe``, ``demo``, ``<task>`` (paper values) or
  ``<task>_cpu``."""
  if arg == "tiny":
    return tiny(config)
  if arg == "probe":
    return probe(config)
  if arg == "demo":
    return demo(config)
  if arg.endswith("_cpu"):
    return cpu(config, arg[:-len("_cpu")])
  return apply(config, arg)

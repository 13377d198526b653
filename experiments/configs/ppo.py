"""PPO with the true reward (B-Pref's PPO baseline; PrefPPO's RL learner).

Usage: ``--config experiments/configs/ppo.py:<task>`` (B-Pref values),
``:<task>_cpu`` (CPU size), ``:tiny`` or ``:probe`` (the tests' sizes).

PPO reads ``config.ppo`` and the general run fields; SAC's ``batch_size``,
``update_to_data``, ``num_seed_steps``, ``replay_capacity`` and ``sac.*``
are ignored. A chunk (``log_frequency``) is whole iterations of
``num_envs × ppo.unroll_length`` env steps.
"""

from ml_collections import config_dict

from experiments.configs import default, tasks

# task: (num_envs, unroll_length, minibatch_size, lr, gae_lambda,
#        num_train_steps). From B-Pref's PrefPPO scripts:
# walker_walk, quadruped_walk, button-press (n_envs 16 of its {16, 64}
# sweep), sweep-into (its script: minibatch 256, n_envs 32 of {32, 64}).
# Not given by B-Pref, our choice: cheetah_run as walker_walk (the other
# 1000-step DMC task); window-open, door-open, drawer-open, hammer as
# button-press (the Meta-world setting B-Pref uses).
_WALKER = (32, 500, 64, 5e-5, 0.92, 4_000_000)
_BUTTON = (16, 250, 128, 3e-4, 0.92, 3_000_000)
TASKS = {
    "walker_walk": _WALKER,
    "cheetah_run": _WALKER,
    "quadruped_walk": (16, 500, 128, 5e-5, 0.90, 4_000_000),
    "button-press": _BUTTON,
    "window-open": _BUTTON,
    "door-open": _BUTTON,
    "drawer-open": _BUTTON,
    "sweep-into": (32, 250, 256, 3e-4, 0.92, 3_000_000),
    "hammer": _BUTTON,
}
# The other DM Control tasks (tasks.OFFICIAL_DMC_DEFAULTS): as walker_walk.
TASKS.update({task: _WALKER for task, row in tasks.TASKS.items()
              if row == tasks.OFFICIAL_DMC_DEFAULTS})
assert set(TASKS) == set(tasks.TASKS)


def add_ppo_fields(config):
  """Adds ``config.ppo`` (B-Pref's PrefPPO / SB3 defaults) and sets
  ``config.algo = 'ppo'``; returns ``config``."""
  config.algo = "ppo"
  config.num_seed_steps = 0  # PPO has no random-action phase (field unused)
  p = config_dict.ConfigDict()
  p.lr = 3e-4  # Adam learning rate (policy and value share one Adam)
  p.minibatch_size = 64  # transitions per Adam step (SB3's batch_size); an epoch drops a rollout's remainder
  p.unroll_length = 500  # env steps per env per rollout (SB3's n_steps)
  p.num_epochs = 20  # passes over each rollout (B-Pref's n_epochs)
  p.clip = 0.4  # surrogate clip ε (B-Pref's clip_init)
  p.clip_schedule = "linear"  # 'linear': ε decays to 0 at num_train_steps (B-Pref); 'constant'
  p.gae_lambda = 0.92  # GAE λ
  p.discount = 0.99  # discount γ (SB3 default)
  p.entropy_coef = 0.0  # weight of the entropy bonus (B-Pref: 0)
  p.value_coef = 0.5  # weight of the value loss (SB3 default)
  p.max_grad_norm = 0.5  # global gradient-norm clip before Adam (SB3 default)
  p.normalize_observations = True  # running mean/std observation normalisation (B-Pref's VecNormalize)
  p.obs_clip = 10.0  # normalised observations are clipped to ±obs_clip (VecNormalize)
  p.normalize_advantages = True  # advantages standardised per minibatch (SB3)
  p.hidden_dim = 256  # units per hidden layer (policy and value, separate nets)
  p.hidden_depth = 3  # hidden layers (policy and value)
  p.activation = "tanh"  # hidden activation: 'tanh' (SB3 MlpPolicy) or 'relu'
  p.init_log_std = 0.0  # initial state-independent log-std of the Gaussian policy
  config.ppo = p
  return config


def apply(config, task: str):
  """B-Pref's PPO values for ``task``: one iteration per chunk, evaluation
  and checkpoints every 80k steps."""
  if task not in TASKS:
    raise ValueError(f"no PPO settings for task {task!r}; known: "
                     f"{', '.join(sorted(TASKS))}")
  num_envs, unroll, minibatch, lr, lam, steps = TASKS[task]
  config.task = task
  config.num_envs = num_envs
  config.ppo.unroll_length = unroll
  config.ppo.minibatch_size = minibatch
  config.ppo.lr = lr
  config.ppo.gae_lambda = lam
  config.num_train_steps = steps
  config.log_frequency = num_envs * unroll
  config.eval_frequency = 80_000
  config.checkpoint_frequency = 80_000
  return config


def cpu(config, task: str):
  """A CPU size of ``task`` (not tuned, untested at length): 16 envs × 125
  steps per rollout, minibatch 250, 10 epochs, 128×2 nets, lr 3e-4 (fewer,
  larger minibatches than B-Pref, so a larger step), 1M steps, evaluation
  every 50k."""
  apply(config, task)
  config.num_envs = 16
  config.ppo.unroll_length = 125
  config.ppo.minibatch_size = 250
  config.ppo.num_epochs = 10
  config.ppo.hidden_dim, config.ppo.hidden_depth = 128, 2
  config.ppo.lr = 3e-4
  config.num_train_steps = 1_000_000
  config.log_frequency = 10_000
  config.eval_frequency = 50_000
  config.checkpoint_frequency = 50_000
  return config


def tiny(config):
  """A seconds-long smoke size on cheetah_run (250-step episodes)."""
  config.task = "cheetah_run"
  config.env_overrides.episode_length = 250
  config.num_envs = 4
  config.ppo.unroll_length = 50
  config.ppo.minibatch_size = 50
  config.ppo.num_epochs = 2
  config.ppo.hidden_dim, config.ppo.hidden_depth = 32, 2
  config.ppo.clip_schedule = "constant"
  config.num_train_steps = 2000
  config.log_frequency = 1000
  config.eval_frequency = 1000
  config.checkpoint_frequency = 1000
  config.num_eval_episodes = 2
  config.progress_bar = False
  return config


def probe(config):
  """The tests' size on ``point_probe`` (50-step episodes): learns to walk
  to the goal in a few thousand steps."""
  tiny(config)
  config.task = "point_probe"
  config.env_overrides.episode_length = 50
  config.num_envs = 8
  config.ppo.unroll_length = 50
  config.ppo.minibatch_size = 100
  config.ppo.num_epochs = 4
  config.ppo.lr = 3e-3
  config.ppo.clip = 0.2
  config.ppo.gae_lambda = 0.95
  config.ppo.discount = 0.95
  config.num_train_steps = 8000
  config.log_frequency = 2000
  config.eval_frequency = 2000
  config.checkpoint_frequency = 2000
  config.num_eval_episodes = 16
  return config


def get_config(arg: str = "walker_walk"):
  config = add_ppo_fields(default.get_config())
  if arg == "tiny":
    return tiny(config)
  if arg == "probe":
    return probe(config)
  if arg.endswith("_cpu"):
    return cpu(config, arg[:-len("_cpu")])
  return apply(config, arg)

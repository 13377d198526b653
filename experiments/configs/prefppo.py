"""PrefPPO (B-Pref): PPO on a reward learned from preferences.

Usage: ``--config experiments/configs/prefppo.py:<task>`` (B-Pref's PrefPPO
values with the paper's label budget), ``:<task>_cpu`` (CPU size),
``:tiny`` or ``:probe`` (the tests' sizes).

Built on ``ppo.py`` (``add_ppo_fields`` and its per-task PPO values) plus
the PbRL fields of ``default.py`` (``reward.*``, ``unsup.*``). B-Pref's
PrefPPO scripts: 32,000 steps of state-entropy
pre-training at 50 epochs per rollout, disagreement sampling (feed_type 1),
50-step segments, the 3×256 tanh reward ensemble, sessions every 16,000 env
steps (``train_PrefPPO.py``'s default ``--re-num-interaction``; its scripts
take it as an argument), reward training up to 100 epochs per session on DMC
(its default ``--re-update``) and 50 on Meta-world (its scripts). The label
budget (``max_feedback``, ``reward_batch``) is the MRN paper's per task
(``tasks.py::TASKS``); B-Pref's own PrefPPO budgets are larger (500–20,000).

A chunk (``log_frequency``) is whole PPO rollouts; the phase boundary
``num_unsup_steps`` and ``reward.num_interact`` are multiples of it. PPO has
no random-action phase: ``num_seed_steps`` is 0. SAC's fields (``sac.*``,
``batch_size``, ``update_to_data``, ``replay_capacity``,
``unsup.reset_update``, ``meta.*``) are unused.
"""

from experiments.configs import default, ppo, tasks

UNSUP_STEPS = 32_000  # B-Pref's --unsuper-step
UNSUP_EPOCHS = 50  # B-Pref's --unsuper-n-epochs
NUM_INTERACT = 16_000  # B-Pref's --re-num-interaction default
# family: reward-training epochs per session (B-Pref's --re-update)
REWARD_UPDATE = {"dmc": 100, "metaworld": 50}


def add_prefppo_fields(config):
  """PrefPPO's values on a ``ppo.add_ppo_fields`` config; returns it."""
  config.algo = "prefppo"
  config.num_seed_steps = 0  # PPO has no random-action phase; the unsupervised phase starts at step 0
  config.ppo.unsup_num_epochs = UNSUP_EPOCHS  # PPO epochs per rollout in the unsupervised phase (B-Pref's unsuper_n_epochs)
  config.unsup.num_unsup_steps = UNSUP_STEPS  # env steps of state-entropy pre-training before the first feedback session
  config.unsup.reset_update = 0  # unused by PPO (SAC's catch-up updates); PrefPPO resets its value head instead
  config.reward.feed_type = 1  # disagreement sampling (B-Pref's PrefPPO scripts)
  config.reward.num_interact = NUM_INTERACT  # env steps between feedback sessions
  return config


def apply(config, task: str):
  """B-Pref's PrefPPO values for ``task`` (``ppo.apply``), the paper's label
  budget and B-Pref's reward-training epochs."""
  ppo.apply(config, task)
  family, _, max_feedback, reward_batch, _, _, _ = tasks.TASKS[task]
  config.reward.max_feedback = max_feedback
  config.reward.reward_batch = reward_batch
  config.reward.reward_update = REWARD_UPDATE[family]
  return config


def cpu(config, task: str):
  """``ppo.cpu``'s size (16 envs × 125-step rollouts, 1M steps) with the
  CPU suite's budget (``tasks.cpu``: 100 labels, 10 per session); chunks of
  four rollouts so the phase boundary and the sessions fall between
  chunks, evaluation and checkpoints every 40k steps."""
  ppo.cpu(config, task)
  family = tasks.TASKS[task][0]
  config.reward.max_feedback = 100
  config.reward.reward_batch = 10
  config.reward.reward_update = REWARD_UPDATE[family]
  config.log_frequency = 8000
  config.eval_frequency = 40_000
  config.checkpoint_frequency = 40_000
  return config


def _small(config, *, unsup_steps: int, segment_length: int,
           max_feedback: int, num_interact: int):
  """A test size's PbRL fields: the unsupervised phase, 32-unit reward
  nets trained up to 5 epochs per session, sessions of 5 queries every
  ``num_interact`` steps on the last 10 episodes."""
  config.unsup.num_unsup_steps = unsup_steps
  r = config.reward
  r.hidden_dim, r.segment_length, r.reward_update = 32, segment_length, 5
  r.max_feedback, r.reward_batch, r.num_interact = max_feedback, 5, num_interact
  r.num_episodes = 10
  return config


def tiny(config):
  """``ppo.tiny`` (cheetah_run, 250-step episodes, 4 envs) with one
  1000-step unsupervised chunk and two sessions of 5 labels."""
  ppo.tiny(config)
  config.num_train_steps = 3000
  config.ppo.unsup_num_epochs = 4
  return _small(config, unsup_steps=1000, segment_length=25, max_feedback=10,
                num_interact=1000)


def probe(config):
  """The tests' size on ``point_probe`` (50-step episodes, 8 envs, one
  400-step rollout per chunk): 800 unsupervised steps, then sessions of 5
  labels at steps 800, 1200 and 1600 spend the 15-label budget; 2400
  steps."""
  ppo.probe(config)
  config.num_train_steps, config.log_frequency = 2400, 400
  config.eval_frequency = config.checkpoint_frequency = 1200
  config.num_eval_episodes = 4
  config.ppo.unsup_num_epochs = 8
  return _small(config, unsup_steps=800, segment_length=10, max_feedback=15,
                num_interact=400)


# The sizes of the tests; any other argument is a task, or a task + "_cpu".
SIZES = {"tiny": tiny, "probe": probe}


def get_config(arg: str = "walker_walk"):
  config = add_prefppo_fields(ppo.add_ppo_fields(default.get_config()))
  if arg in SIZES:
    return SIZES[arg](config)
  if arg.endswith("_cpu"):
    return cpu(config, arg[:-len("_cpu")])
  return apply(config, arg)

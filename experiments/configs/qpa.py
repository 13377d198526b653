"""QPA: PEBBLE with policy-aligned queries and hybrid experience replay.

Queries are drawn uniformly from the latest ``qpa.num_recent_episodes``
episodes only, and while labels remain a share ``qpa.recent_fraction`` of
every SAC batch comes from those episodes' transitions (QPA's paper and
code); one reward member, as its scripts run it.

Usage: ``--config experiments/configs/qpa.py:<task>``, ``:<task>_cpu`` or
``:tiny``.
"""

from experiments.configs import pebble, tasks


def get_config(arg: str = "walker_walk"):
  config = pebble.get_config(arg)
  config.algo = "qpa"
  config.reward.ensemble_size = 1  # QPA's scripts: one reward model
  config.reward.feed_type = 0  # uniform queries inside the window
  task = arg[:-len("_cpu")] if arg.endswith("_cpu") else arg
  if task in tasks.TASKS:  # tiny, probe and demo keep the DMC values
    tasks.qpa(config, task, cpu_size=arg.endswith("_cpu"))
  return config

"""PEBBLE: state-entropy pre-training, learned reward, relabelling.

Usage: ``--config experiments/configs/pebble.py:<task>`` (paper values),
``:<task>_cpu`` (CPU size) or ``:tiny``.
"""

from experiments.configs import default, tasks


def get_config(arg: str = "walker_walk"):
  config = default.get_config()
  config.algo = "pebble"
  config.num_seed_steps = 1000  # PbRL seed steps (the official scripts' value)
  return tasks.select(config, arg)

"""PEBBLE: state-entropy pre-training, learned reward, relabelling.

Usage: ``--config experiments/configs/pebble.py:<task>`` or ``:tiny``.
"""

from experiments.configs import default, tasks


def get_config(arg: str = "walker_walk"):
  config = default.get_config()
  config.algo = "pebble"
  config.num_seed_steps = 1000  # PbRL seed steps (REFERENCE.md)
  if arg == "tiny":
    return tasks.tiny(config)
  return tasks.apply(config, arg)

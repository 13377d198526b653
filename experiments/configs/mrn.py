"""Meta-Reward-Net: PEBBLE plus the bilevel meta step every N steps.

Usage: ``--config experiments/configs/mrn.py:<task>``, ``:<task>_cpu`` or
``:tiny``.
"""

from experiments.configs import pebble


def get_config(arg: str = "walker_walk"):
  config = pebble.get_config(arg)
  config.algo = "mrn"
  return config

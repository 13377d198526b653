"""RUNE: PEBBLE plus the decaying exploration bonus β_t · std of the reward
ensemble, added to the reward the SAC update sees (RUNE's paper).

Usage: ``--config experiments/configs/rune.py:<task>``, ``:<task>_cpu`` or
``:tiny``.
"""

from experiments.configs import pebble


def get_config(arg: str = "walker_walk"):
  config = pebble.get_config(arg)
  config.algo = "rune"
  return config

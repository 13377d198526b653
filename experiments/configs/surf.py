"""SURF: PEBBLE with semi-supervised reward learning and temporal cropping.

Segments are stored with ``surf.window`` extra steps on each side; each
session also draws ``surf.inv_label_ratio`` unlabelled pairs per query and
trains with pseudo-labels and random crops (SURF's paper). SURF's reward
training combines with MRN too: ``mrn.py:<task> --config.reward.surf=True``.

Usage: ``--config experiments/configs/surf.py:<task>``, ``:<task>_cpu`` or
``:tiny``.
"""

from experiments.configs import pebble


def get_config(arg: str = "walker_walk"):
  config = pebble.get_config(arg)
  config.algo = "surf"
  return config

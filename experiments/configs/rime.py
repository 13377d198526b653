"""RIME: PEBBLE whose reward training filters noisy preferences.

Every epoch keeps the pairs whose KL to the ensemble's prediction is below
a running threshold, trains the ones above −log(rime.flipping_tau) on the
flipped label, warms the learning rate up, and the reward model is first
fitted to the unsupervised phase's state entropy (RIME's paper and code).

Usage: ``--config experiments/configs/rime.py:<task>``, ``:<task>_cpu`` or
``:tiny``.
"""

from experiments.configs import pebble, tasks


def get_config(arg: str = "walker_walk"):
  config = pebble.get_config(arg)
  config.algo = "rime"
  task = arg[:-len("_cpu")] if arg.endswith("_cpu") else arg
  if task in tasks.TASKS:  # tiny, probe and demo keep the DMC values
    tasks.rime(config, task, cpu_size=arg.endswith("_cpu"))
  return config

"""SAC with the true reward (the paper's upper bound).

Usage: ``--config experiments/configs/sac.py:<task>`` (paper values),
``:<task>_cpu`` (CPU size), ``:tiny`` or ``:probe`` (the tests' size).
"""

from experiments.configs import default, tasks


def get_config(arg: str = "cheetah_run"):
  config = default.get_config()
  config.algo = "sac"
  config = tasks.select(config, arg)
  if arg not in ("tiny", "probe", "demo"):
    config.num_seed_steps = 5000  # the pure SAC baseline's seed steps
  return config

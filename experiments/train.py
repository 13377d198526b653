"""Command-line entry: ``mrn-train --config <file>:<arg> --workdir <dir>``.

With no arguments it runs the demo: a short MRN run with the oracle teacher on
a small cheetah_run config (``mrn.py:demo``), written to ``runs/demo``.

Examples::

  mrn-train
  mrn-train --config experiments/configs/sac.py:cheetah_run \
      --config.num_train_steps=20000 --workdir runs/x
  mrn-train --config experiments/configs/mrn.py:walker_walk \
      --config.reward.teacher=mistake --config.reward.feed_type=2
"""

import os
import sys

from absl import app, flags
from ml_collections import config_flags

_CONFIGS = os.path.join(os.path.dirname(os.path.abspath(__file__)), "configs")
DEMO_CONFIG = os.path.join(_CONFIGS, "mrn.py") + ":demo"

_CONFIG = config_flags.DEFINE_config_file(
    "config", DEMO_CONFIG, "experiment config file (path:arg)",
    lock_config=True)
_WORKDIR = flags.DEFINE_string("workdir", "runs/demo",
                               "run directory (resumed if it has checkpoints)")
_CACHE = flags.DEFINE_string(
    "compilation_cache", os.path.expanduser("~/.cache/mrn_jax/xla"),
    "persistent XLA compilation cache directory ('' disables it)")


def _run(argv):
  if len(argv) > 1:
    raise app.UsageError(f"unexpected arguments: {argv[1:]}")
  import jax
  if _CACHE.value:
    jax.config.update("jax_compilation_cache_dir", _CACHE.value)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)
  from mrn_jax import config as config_lib, summary, train
  config = _CONFIG.value
  try:
    config_lib.validate(config)
  except config_lib.ConfigError as e:
    sys.exit(f"error: {e}")
  print(f"mrn_jax: {config.algo} on {config.task}, {config.num_train_steps} "
        f"steps, workdir {_WORKDIR.value}", flush=True)
  final = train.train(config, _WORKDIR.value)
  print(summary.format_summary(config, final, _WORKDIR.value), flush=True)


def main():
  app.run(_run)


if __name__ == "__main__":
  main()

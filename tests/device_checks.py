"""Run in a subprocess with 2 host devices by ``tests/test_seeds.py``.

``XLA_FLAGS=--xla_force_host_platform_device_count=2 python
tests/device_checks.py OUT_DIR``: drives the seeds test's two runs (2 seeds
in one program; the second seed alone, with 2 envs) exactly as that test
does, with the seed axis, or the env axis of the single seed, split over
both devices. Writes each run's final state (``<name>.npz``, leaves in
``jax.tree.leaves`` order) and its rows, placement and where the leaves
live (``<name>.json``).
"""

import json
import os
import sys

import jax
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from test_seeds import NUM_SEEDS, _config, _drive  # noqa: E402
from mrn_jax import train  # noqa: E402


def main(out: str):
  for name, (num_seeds, seed) in {"seeds": (NUM_SEEDS, 3),
                                  "envs": (1, 4)}.items():
    trainer = train.Trainer(_config(num_seeds, seed))
    ts, rows = _drive(trainer, trainer.init_run_state())
    np.savez(os.path.join(out, f"{name}.npz"),
             *[np.asarray(x) for x in jax.tree.leaves(jax.device_get(ts))])
    info = dict(
        devices=len(jax.devices()), placement=trainer.placement.describe(),
        leaf_devices=sorted({len(x.sharding.device_set)
                             for x in jax.tree.leaves(ts)}),
        env_state_split=not jax.tree.leaves(
            ts.env_state)[0].sharding.is_fully_replicated,
        critic_split=not jax.tree.leaves(
            ts.sac.critic_params)[0].sharding.is_fully_replicated,
        rows=rows)
    with open(os.path.join(out, f"{name}.json"), "w") as f:
      json.dump(info, f, default=float)


if __name__ == "__main__":
  main(sys.argv[1])

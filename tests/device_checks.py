"""Run in a subprocess with 2 host devices by ``tests/test_devices.py``.

``XLA_FLAGS=--xla_force_host_platform_device_count=2 python
tests/device_checks.py OUT.json``: trains the probe MRN config for a few
chunks with its seed axis (2 seeds), and with one seed its env axis (2
envs), once on both devices and once on one, and writes how far apart the
final states are and where their leaves live.
"""

import json
import sys

import jax
import numpy as np

sys.path.insert(0, __file__.rsplit("/", 1)[0])
from test_seeds import _config  # noqa: E402  the seeds test's probe config
from mrn_jax import train  # noqa: E402

CHUNKS = 5  # sessions at steps 200, 300, 400; bilevel steps from 200


def _run(num_seeds: int, num_envs: int, num_devices: int):
  c = _config(num_seeds)
  c.num_envs, c.num_devices = num_envs, num_devices
  trainer = train.Trainer(c)
  ts = trainer.init_run_state()
  for i in range(CHUNKS):
    ts, _ = trainer.pbrl.before_chunk(ts, i * c.log_frequency)
    ts, metrics = trainer.train_chunk(ts)
  leaf = ts.sac.critic_params
  devices = {len(x.sharding.device_set) for x in jax.tree.leaves(ts)}
  env_devices = len(jax.tree.leaves(ts.env_state)[0].sharding.device_set)
  critic = len(jax.tree.leaves(leaf)[0].sharding.device_set)
  return (trainer.placement.describe(), jax.device_get(ts),
          jax.device_get(metrics), sorted(devices), env_devices, critic)


def _max_diff(a, b):
  return max(float(np.max(np.abs(np.asarray(x, np.float64) -
                                 np.asarray(y, np.float64))))
             if np.size(x) else 0.0
             for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)))


def main(out: str):
  result = {"devices": len(jax.devices())}
  for name, (seeds, envs) in {"seeds": (2, 1), "envs": (1, 2)}.items():
    two = _run(seeds, envs, 0)
    one = _run(seeds, envs, 1)
    result[name] = dict(
        placement=two[0], one_device=one[0], device_counts=two[3],
        env_state_devices=two[4], critic_devices=two[5],
        state_diff=_max_diff(two[1], one[1]),
        metrics_diff=_max_diff(two[2], one[2]),
        bilevel_steps=float(np.sum(two[2]["meta/steps"])),
        labels=np.asarray(two[1].pbrl.total_feedback).tolist())
  with open(out, "w") as f:
    json.dump(result, f, indent=1)


if __name__ == "__main__":
  main(sys.argv[1])

"""Run in a subprocess with 2 host devices by ``tests/test_seeds.py`` and
``tests/test_devices.py``.

``XLA_FLAGS=--xla_force_host_platform_device_count=2 python
tests/device_checks.py OUT_DIR``: drives the seeds test's two runs (2 seeds
in one program; the second seed alone, with 2 envs) exactly as that test
does, with the seed axis, or the env axis of the single seed, split over
both devices. Writes each run's final state (``<name>.npz``, leaves in
``jax.tree.leaves`` order) and its rows, placement and where the leaves
live (``<name>.json``).

``... device_checks.py OUT_DIR mjx``: the placement of real MJX states
(tiny MRN on cheetah_run and on a Meta-world task, whose env states hold
zero-size arrays) on the seed axis, the env axis, and an env axis that does
not divide over the devices; writes ``mjx.json`` (:func:`mjx_checks`).
"""

import json
import os
import sys

import jax
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from test_seeds import NUM_SEEDS, _config, _drive  # noqa: E402
from mrn_jax import train  # noqa: E402


MJX_TASKS = ("cheetah_run", "button-press")


def _placed_twice(placement, ts) -> dict:
  """What the trainer does with a state: placed (``Placement.put``), then
  a program pinned to the placement (``Placement.wrap``), compiled ahead of
  time as the run compiles its chunk, called on its own output twice."""
  ts = placement.put(ts)
  program = jax.jit(placement.wrap(
      lambda ts: (ts.replace(env_steps=ts.env_steps + 1),)), donate_argnums=0)
  compiled = program.lower(ts).compile()
  result = {}
  try:
    for _ in range(2):
      ts, = compiled(ts)
    result["error"] = None
  except ValueError as e:
    result["error"] = str(e).strip().splitlines()[0]
  want = placement.shardings(ts)
  paths = jax.tree_util.tree_flatten_with_path(ts)[0]
  result.update(
      steps=int(ts.env_steps),
      zero_size=sum(x.size == 0 for _, x in paths),
      moved=[jax.tree_util.keystr(p) for (p, x), w in zip(
          paths, jax.tree.leaves(want)) if x.sharding != w],
      env_state_split=not all(x.sharding.is_fully_replicated for x in
                              jax.tree.leaves(ts.env_state) if x.size),
      critic_split=not jax.tree.leaves(
          ts.sac.critic_params)[0].sharding.is_fully_replicated)
  return result


def mjx_checks(out: str):
  """For each task of :data:`MJX_TASKS`: its tiny MRN trainer's state (one
  seed, 2 envs) on the env axis, the same state with a seed axis of 2 on
  the seed axis (a seeded trainer stacks one-seed states), and the
  placement of one seed's 3 envs, which leaves a device idle."""
  from experiments.configs import mrn  # pylint: disable=g-import-not-at-top
  from mrn_jax import devices  # pylint: disable=g-import-not-at-top
  found = {}
  for task in MJX_TASKS:
    config = mrn.get_config("tiny")
    config.task, config.num_envs, config.num_eval_episodes = task, 2, 2
    trainer = train.make_trainer(config)
    one = jax.eval_shape(trainer.init_state, jax.random.PRNGKey(0))
    zeros = lambda tree: jax.tree.map(
        lambda x: jax.numpy.zeros(x.shape, x.dtype), tree)
    seeded = jax.tree_util.tree_map_with_path(
        lambda where, x: x if jax.tree_util.keystr(where) == ".env_steps" else
        jax.ShapeDtypeStruct((2, *x.shape), x.dtype), one)
    for name, placement, state in (
        ("envs", trainer.placement, one),
        ("seeds", devices.Placement(2, 2), seeded)):
      found[f"{task}/{name}"] = dict(
          placement=placement.describe(),
          idle=getattr(placement, "idle_warning", lambda: None)(),
          **_placed_twice(placement, zeros(state)))
  uneven = devices.Placement(1, 3)
  found["uneven"] = dict(
      placement=uneven.describe(),
      idle=getattr(uneven, "idle_warning", lambda: None)(),
      active=uneven.active)
  with open(os.path.join(out, "mjx.json"), "w") as f:
    json.dump(found, f, indent=1)


def main(out: str):
  for name, (num_seeds, seed) in {"seeds": (NUM_SEEDS, 3),
                                  "envs": (1, 4)}.items():
    trainer = train.make_trainer(_config(num_seeds, seed))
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
  if sys.argv[2:] == ["mjx"]:
    mjx_checks(sys.argv[1])
  else:
    main(sys.argv[1])

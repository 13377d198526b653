"""Steps/s of ``num_seeds`` seeds in one vmapped program against one seed.

Usage::

  python benchmarks/seeds_speed.py [--seeds 1,3,5] [--algo sac] [--rounds 3]
      [--task walker_walk] [--reset_only] [--out results.json]

For each ``num_seeds`` S, the trainer of ``<algo>.py:<task>_cpu`` (256×2,
batch 256, 4 envs, one update per env step) is built with ``num_seeds = S``,
its chunk compiled ahead of time (timed), driven past the seed phase, then
chunks of ``log_frequency`` steps are timed round-robin over the values of
S (median of ``--rounds``). Reported per S: wall time per chunk, steps/s
per seed, and the speed-up against running S seeds one after another with
the one-seed program (S × its chunk time / the S-seed chunk time).

Also timed, as the cost of the auto-reset under vmap: 100 steps of the
task's batched env for S seeds of 4 envs each, as ``jax.vmap`` over seeds
of the 4-env env, once with the reset decision per seed (its batch-level
``lax.cond`` becomes a select that computes a reset every step: the code
before ``reset_shared_axes``), once shared over the seed axis as the trainer
does (the cond stays a cond), and once as one 4·S-env env. cheetah_run's
reset runs 200 physics steps, so its select costs the most
(``--task cheetah_run``).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

import jax


def make_trainer(algo: str, task: str, num_seeds: int):
  import importlib
  from mrn_jax import train
  config = importlib.import_module(f"experiments.configs.{algo}").get_config(
      f"{task}_cpu")
  config.update_to_data = 1.0  # one update per env step
  config.num_seeds = num_seeds
  config.progress_bar = False
  return train.make_trainer(config)


def chunk_times(algo, task, seeds, rounds, results):
  runs = {}
  for s in seeds:
    trainer = make_trainer(algo, task, s)
    ts = trainer.init_run_state()
    start = time.perf_counter()
    chunk = trainer.train_chunk.lower(ts).compile()
    results[f"compile_s/seeds_{s}"] = time.perf_counter() - start
    cfg = trainer.config
    for _ in range(-(-cfg.num_seed_steps // cfg.log_frequency) + 1):
      ts, _ = chunk(ts)  # past the seed phase, into updates
    runs[s] = [chunk, jax.block_until_ready(ts), []]
    print(f"  num_seeds {s}: chunk compiled in "
          f"{results[f'compile_s/seeds_{s}']:.1f} s", flush=True)
  for r in range(rounds):
    for s, run in runs.items():
      chunk, ts, times = run
      start = time.perf_counter()
      ts, metrics = chunk(ts)
      jax.block_until_ready((ts, metrics))
      times.append(time.perf_counter() - start)
      run[1] = ts
    print(f"  round {r + 1}/{rounds}: " + ", ".join(
        f"S={s} {run[2][-1]:.2f} s" for s, run in runs.items()), flush=True)
  length = trainer.config.log_frequency
  one = statistics.median(runs[min(seeds)][2]) / min(seeds)
  for s, (_, _, times) in runs.items():
    t = statistics.median(times)
    results[f"chunk_s/seeds_{s}"] = t
    results[f"steps_per_s_per_seed/seeds_{s}"] = length / t
    results[f"speedup_vs_sequential/seeds_{s}"] = s * one / t
    print(f"  num_seeds {s}: {t:.2f} s per {length}-step chunk, "
          f"{length / t:.1f} steps/s per seed, {s * one / t:.2f}× "
          "sequential", flush=True)


def reset_cost(task, seeds, rounds, results):
  from mrn_jax import envs
  for s in seeds:
    if s == 1:
      continue
    per_seed = envs.make(task, num_envs=4)
    shared = envs.make(task, num_envs=4, reset_shared_axes=("seeds",))
    flat = envs.make(task, num_envs=4 * s)

    def rollout(env):
      def run(key):
        def body(state, k):
          action = jax.random.uniform(k, state.obs.shape[:-1] +
                                      (env.action_size,), minval=-1, maxval=1)
          return env.step(state, action), ()
        state, _ = jax.lax.scan(body, env.reset(key),
                                jax.random.split(key, 100))
        return state.obs
      return run

    keys = jax.random.split(jax.random.PRNGKey(0), s)
    fns = {"vmap": (jax.jit(jax.vmap(rollout(per_seed))), keys),
           "shared": (jax.jit(jax.vmap(rollout(shared), axis_name="seeds")),
                      keys),
           "flat": (jax.jit(rollout(flat)), keys[0])}
    times = {}
    for name, (fn, key) in fns.items():
      jax.block_until_ready(fn(key))
      samples = []
      for _ in range(rounds):
        start = time.perf_counter()
        jax.block_until_ready(fn(key))
        samples.append(time.perf_counter() - start)
      times[name] = statistics.median(samples)
    for name, seconds in times.items():
      results[f"env_100_steps_s/{name}/seeds_{s}"] = seconds
    print(f"  {task}, {s} seeds × 4 envs, 100 steps: vmap, reset per seed "
          f"(select) {times['vmap']:.3f} s; vmap, reset shared over seeds "
          f"(cond) {times['shared']:.3f} s; one {4 * s}-env batch "
          f"{times['flat']:.3f} s; select / cond "
          f"{times['vmap'] / times['shared']:.1f}×", flush=True)


def main(argv=None):
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("--seeds", default="1,3,5")
  parser.add_argument("--algo", default="sac")
  parser.add_argument("--task", default="walker_walk")
  parser.add_argument("--rounds", type=int, default=3)
  parser.add_argument("--out", default="")
  parser.add_argument("--reset_only", action="store_true",
                      help="time only the auto-reset's cost under vmap")
  args = parser.parse_args(argv)
  seeds = sorted(int(s) for s in args.seeds.split(","))
  results = {}
  if not args.reset_only:
    chunk_times(args.algo, args.task, seeds, args.rounds, results)
  reset_cost(args.task, seeds, args.rounds, results)
  sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
  import timing  # benchmarks/timing.py, beside this script
  timing.write_json(args.out, results)
  return 0


if __name__ == "__main__":
  sys.exit(main())

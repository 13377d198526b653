"""What only an accelerator can show, in one script of ≤ 8 minutes.

Usage (``benchmarks/gpu.sh`` runs it with a time limit)::

  python benchmarks/gpu.py --out gpu.json [--smoke]

Measures, on whatever ``jax.devices()`` holds (it says which):

1. walker_walk MRN at the paper's config (``mrn.py:walker_walk``: 1024×2,
   batch 1024, N = 1000, 1M-transition buffer per seed), with 1 and 10
   seeds in one vmapped program (``num_seeds``), sharded over the local
   devices: the compile time of the chunk and of the feedback session, then
   steps/s per seed and in all, from chunks of 1000 steps timed after the
   first feedback session (each chunk runs one bilevel step and its
   relabel; a session's share, one per ``num_interact`` steps, is added);
2. Meta-world (button-press) env steps/s at 1024 and 4096 envs, with the
   rollout's compile time.

``--smoke`` runs the same code at the probe size on any backend (the tests'
check that the script works before a GPU is lent). Results go to ``--out``
as JSON, with the device's name.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

import jax
import jax.numpy as jnp

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import run as run_lib  # noqa: E402  benchmarks/run.py: bench_envs, write_json


def mrn_config(num_seeds: int, smoke: bool):
  from experiments.configs import mrn
  config = mrn.get_config("probe" if smoke else "walker_walk")
  config.num_seeds = num_seeds
  if smoke:
    config.reward.max_feedback = 1000  # labels left for every timed chunk
  else:
    config.num_seed_steps = 1000  # the paper's; one episode
    config.unsup.num_unsup_steps = 1000  # short: the timed chunks come after
  config.progress_bar = False
  return config


def bench_mrn(results: dict, num_seeds: int, smoke: bool, rounds: int):
  from mrn_jax import train
  config = mrn_config(num_seeds, smoke)
  trainer = train.make_trainer(config)
  ts = trainer.init_run_state()
  name = f"mrn/{config.task}/seeds_{num_seeds}"
  start = time.perf_counter()
  chunk = trainer.train_chunk.lower(ts).compile()
  results[f"compile_s/chunk/{name}"] = time.perf_counter() - start
  start = time.perf_counter()
  trainer.reward_phases.feedback = trainer.reward_phases.feedback.lower(
      *trainer.reward_phases.feedback_args(ts, 0)).compile()
  results[f"compile_s/feedback/{name}"] = time.perf_counter() - start
  step, chunk_s = 0, []
  while len(chunk_s) < rounds:
    ts, _ = trainer.reward_phases.before_chunk(ts, step)
    start = time.perf_counter()
    ts, metrics = chunk(ts)
    jax.block_until_ready(metrics)
    if step > trainer.reward_phases.unsup_end:  # after the first session
      chunk_s.append(time.perf_counter() - start)
      assert float(jnp.min(metrics["meta/steps"])) >= 1, "no bilevel step"
    step += config.log_frequency
  start = time.perf_counter()  # one later session (no critic reset)
  ts, _ = trainer.reward_phases.feedback(*trainer.reward_phases.feedback_args(ts, step))
  jax.block_until_ready(ts)
  session_s = time.perf_counter() - start
  results[f"feedback_session_s/{name}"] = session_s
  seconds = (statistics.median(chunk_s) +
             session_s * config.log_frequency / config.reward.num_interact)
  per_seed = config.log_frequency / seconds
  results[f"train_steps_per_s_per_seed/{name}"] = per_seed
  results[f"train_steps_per_s_all_seeds/{name}"] = per_seed * num_seeds
  print(f"  {name}: {trainer.placement.describe()}; compile chunk "
        f"{results[f'compile_s/chunk/{name}']:.1f} s, feedback "
        f"{results[f'compile_s/feedback/{name}']:.1f} s; {per_seed:.1f} "
        f"steps/s per seed, {per_seed * num_seeds:.1f} in all (median of "
        f"{len(chunk_s)} chunks)", flush=True)


def main(argv=None) -> dict:
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("--out", default="gpu.json")
  parser.add_argument("--smoke", action="store_true",
                      help="probe size, any backend (checks the script)")
  parser.add_argument("--rounds", type=int, default=3,
                      help="timed chunks per MRN measurement")
  args = parser.parse_args(argv)
  device = jax.devices()[0]
  results = {"device": f"{device.platform}: {device.device_kind}",
             "num_devices": len(jax.devices())}
  print(f"devices: {len(jax.devices())} × {results['device']}", flush=True)
  for num_seeds in ((1, 2) if args.smoke else (1, 10)):
    bench_mrn(results, num_seeds, args.smoke, args.rounds)
  run_lib.bench_envs(results, ["button-press"],
                     [4, 8] if args.smoke else [1024, 4096],
                     10 if args.smoke else 100, 3)
  run_lib.write_json(args.out, results)
  return results


if __name__ == "__main__":
  main()

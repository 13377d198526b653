"""Compile time of the SAC train chunk at the CPU size, task by task.

Usage::

  python benchmarks/compile_time.py [--tasks walker_walk,button-press,...]
      [--algo sac] [--rounds 2] [--out compile.json]

For each task, a fresh Python process builds ``<algo>.py:<task>_cpu`` and
times, ahead of time and with no persistent compilation cache:

* ``env``: ``jit(env.step)`` of the task's vectorised env (the physics and
  the auto-reset), lowered and compiled;
* ``chunk``: the trainer's train chunk (``Trainer.train_chunk``), lowered and
  compiled, as ``mrn-train`` does before its first step;
* ``eval``: the evaluation program.

Tasks run in turn, round after round, so a change of machine load hits all of
them; the table gives the median over rounds and each task's chunk time as a
ratio of the first task's (walker_walk by default), which survives a busy
machine better than the seconds do. Never run it beside a training job.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys

_ONE = r"""
import json, sys, time
import jax
from experiments.configs import {algo} as variant
from mrn_jax import train
config = variant.get_config({name!r})
config.progress_bar = False
trainer = train.make_trainer(config)
ts = trainer.init_run_state()
out = {{}}
env = trainer.env
start = time.perf_counter()
jax.jit(env.step).lower(ts.env_state, jax.numpy.zeros(
    ts.env_state.obs.shape[:-1] + (env.action_size,))).compile()
out["env"] = time.perf_counter() - start
start = time.perf_counter()
lowered = trainer.train_chunk.lower(ts)
out["chunk_lower"] = time.perf_counter() - start
start = time.perf_counter()
lowered.compile()
out["chunk"] = time.perf_counter() - start + out["chunk_lower"]
keys = trainer.eval_keys(0)
start = time.perf_counter()
trainer.evaluate.lower(*trainer.eval_args(ts, keys)).compile()
out["eval"] = time.perf_counter() - start
print("RESULT " + json.dumps(out))
"""


def config_arg(task: str) -> str:
  """The config argument of ``task`` at the CPU size (``probe``/``tiny`` as
  they are: the tests' sizes, for a quick check of the script)."""
  return task if task in ("probe", "tiny") else f"{task}_cpu"


def compile_once(algo: str, task: str) -> dict:
  """One fresh process's compile times (seconds) for ``<algo>.py:<task>_cpu``."""
  root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
  env = dict(os.environ, JAX_ENABLE_COMPILATION_CACHE="false")
  proc = subprocess.run(
      [sys.executable, "-c", _ONE.format(algo=algo, name=config_arg(task))],
      cwd=root, env=env, capture_output=True, text=True, check=False)
  for line in proc.stdout.splitlines():
    if line.startswith("RESULT "):
      return json.loads(line[len("RESULT "):])
  raise RuntimeError(f"{task}: no result\n{proc.stderr[-2000:]}")


def main(argv=None) -> list[dict]:
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("--tasks", default="walker_walk,button-press,"
                      "window-open,door-open,drawer-open,sweep-into,hammer")
  parser.add_argument("--algo", default="sac")
  parser.add_argument("--rounds", type=int, default=2)
  parser.add_argument("--out", default="")
  args = parser.parse_args(argv)
  tasks = args.tasks.split(",")
  times = {task: [] for task in tasks}
  for round_ in range(args.rounds):
    for task in tasks:
      times[task].append(compile_once(args.algo, task))
      print(f"round {round_ + 1}: {task}: " + ", ".join(
          f"{k} {v:.1f} s" for k, v in times[task][-1].items()), flush=True)
  rows = []
  for task in tasks:
    row = {"task": task, **{key: statistics.median(t[key] for t in times[task])
                            for key in times[task][0]}}
    rows.append(row)
  first = rows[0]["chunk"]
  print(f"\n{args.algo}.py:<task>_cpu, median of {args.rounds} rounds "
        "(seconds)\n| task | env step | chunk | chunk / "
        f"{tasks[0]} | evaluation |\n|---|---|---|---|---|")
  for row in rows:
    row["chunk_ratio"] = row["chunk"] / first
    print(f"| {row['task']} | {row['env']:.1f} | {row['chunk']:.1f} | "
          f"{row['chunk_ratio']:.2f} | {row['eval']:.1f} |")
  if args.out:
    with open(args.out, "w") as f:
      json.dump(rows, f, indent=1)
  return rows


if __name__ == "__main__":
  main()

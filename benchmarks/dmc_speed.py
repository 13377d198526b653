"""Every DM Control task: episode boundaries, then env steps/s at 64 envs.

Usage::

  python benchmarks/dmc_speed.py [--tasks walker_run,hopper_hop] \
      [--num_envs 64] [--boundaries_only] [--physics_options both] \
      [--out dmc_speed.json]

For each task (default: every registered DM Control task), in order:

1. the test suite's episode-boundary check (``tests/episode_checks.py``):
   13 random steps of 2 envs in 4-step episodes, which must end exactly at
   the time limit, as truncation, and restart from a fresh reset. The suite
   compiles this only for the tasks whose step compiles quickly
   (``tests/test_envs.py``); this script runs it for all of them.
2. env steps/s and compile time at ``--num_envs``
   (:func:`mrn_jax.envs.speed.steps_per_second`: a jitted 100-step scan of
   random actions, timed on its second call). ``--physics_options both``
   times each task under both of its physics options (``dm_control`` and
   ``playground``, docs/configs.md) and gives their ratio.

Prints a Markdown table; run it on an idle machine (one process, both
cores). A task that fails its boundary check is reported and the script
exits 1 after the rest.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import jax

from mrn_jax import envs
from mrn_jax.envs import speed

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "tests"))
import episode_checks  # noqa: E402  pylint: disable=wrong-import-position

BOUNDARY_ENVS, BOUNDARY_LENGTH, BOUNDARY_STEPS = 2, 4, 13


def dmc_tasks() -> list[str]:
  return [t for t in envs.list_tasks() if envs.get_spec(t).family == "dmc"]


def boundary_check(task: str) -> float:
  """Runs the boundary check; returns its wall seconds (mostly compile)."""
  start = time.time()
  env = envs.make(task, num_envs=BOUNDARY_ENVS, episode_length=BOUNDARY_LENGTH)
  _, record = episode_checks.make_boundary_rollout(
      env, BOUNDARY_ENVS, BOUNDARY_STEPS, BOUNDARY_LENGTH)(jax.random.PRNGKey(0))
  episode_checks.assert_episode_boundaries(record, BOUNDARY_LENGTH)
  return time.time() - start


def _timed(task: str, num_envs: int, physics_options: str) -> dict:
  """The task's speed under ``physics_options`` ('default': its own; 'both':
  each of its two, with their ratio). Tasks without the field (quadruped)
  are timed as they are."""
  choosable = "physics_options" in envs.task_config(task)  # not quadruped
  if not choosable or physics_options == "default":
    return speed.steps_per_second(task, num_envs)
  if physics_options != "both":
    return speed.steps_per_second(task, num_envs,
                                  physics_options=physics_options)
  row = {}
  for physics in ("playground", "dm_control"):
    timed = speed.steps_per_second(task, num_envs, physics_options=physics)
    row[f"env_steps_per_s_{physics}"] = timed["env_steps_per_s"]
    row[f"compile_s_{physics}"] = timed["compile_s"]
  row.update(timed)  # dm_control's, timed last, as the row's own
  row["playground_over_dm_control"] = round(
      row["env_steps_per_s_playground"] / row["env_steps_per_s"], 2)
  return row


def main(argv=None) -> int:
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("--tasks", default="",
                      help="comma-separated (default: every DM Control task)")
  parser.add_argument("--num_envs", type=int, default=64)
  parser.add_argument("--boundaries_only", action="store_true",
                      help="only the boundary checks (no timing: for a busy "
                      "machine)")
  parser.add_argument("--physics_options", default="default",
                      choices=("default", "dm_control", "playground", "both"),
                      help="the tasks' physics options to time (default: "
                      "each task's own)")
  parser.add_argument("--out", default="", help="write the rows as JSON here")
  args = parser.parse_args(argv)
  tasks = args.tasks.split(",") if args.tasks else dmc_tasks()
  unknown = sorted(set(tasks) - set(dmc_tasks()))
  if unknown:
    parser.error(f"not DM Control tasks: {', '.join(unknown)}; known: "
                 f"{', '.join(dmc_tasks())}")
  rows, failed = [], []
  for i, task in enumerate(tasks):
    row = {"task": task}
    try:
      row["boundary_check_s"] = round(boundary_check(task), 1)
      row["boundaries"] = "ok"
    except AssertionError as e:
      row["boundaries"] = f"FAILED: {e}"
      failed.append(task)
    if not args.boundaries_only:
      row.update(_timed(task, args.num_envs, args.physics_options))
    rows.append(row)
    print(f"[{i + 1}/{len(tasks)}] {json.dumps(row)}", flush=True)
  both = args.physics_options == "both"
  print(f"\n| task | boundaries | env steps/s, {args.num_envs} envs | "
        "compile (s) |" + (" Playground's options, steps/s | ratio |" if both
                           else "") + "\n|---|---|---|---|"
        + ("---|---|" if both else ""))
  for r in rows:
    timed = "env_steps_per_s" in r
    print(f"| {r['task']} | {r['boundaries']} | "
          + (f"{r['env_steps_per_s']:.0f} | {r['compile_s']:.0f} |" if timed
             else "– | – |")
          + ((f" {r['env_steps_per_s_playground']:.0f} | "
              f"{r['playground_over_dm_control']:.2f} |"
              if "playground_over_dm_control" in r else " – | – |")
             if both else ""))
  if args.out:
    with open(args.out, "w") as f:
      json.dump(rows, f, indent=1)
  if failed:
    print(f"episode boundaries failed: {', '.join(failed)}", file=sys.stderr)
  return 1 if failed else 0


if __name__ == "__main__":
  sys.exit(main())

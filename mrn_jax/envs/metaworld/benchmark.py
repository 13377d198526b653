"""Env steps/s and compile time of the Meta-world tasks, plus scripted success.

Usage: ``python -m mrn_jax.envs.metaworld.benchmark [task ...]``

Steps/s and compile time: :func:`mrn_jax.envs.speed.steps_per_second`.
Scripted success: the task's policy over 50 resets (``policies.make_rollout``,
150 steps, success at any step). Prints one line per measurement, as JSON.
"""

import json
import sys

import jax
import jax.numpy as jnp

from mrn_jax.envs import metaworld
from mrn_jax.envs.metaworld import policies
from mrn_jax.envs.speed import steps_per_second


def scripted_success(task: str, resets: int = 50, steps: int = 150) -> dict:
  env = metaworld.TASKS[task](metaworld.base.default_config())
  run = policies.make_rollout(env, policies.POLICIES[task])
  out = run(jax.random.PRNGKey(7), jnp.ones(resets),
            jnp.zeros((steps, resets, 4)))
  success = out["success"].max(axis=0)
  first = jnp.argmax(out["success"], axis=0)
  return {"task": task, "resets": resets, "steps": steps,
          "scripted_success": float(success.mean()),
          "median_first_success_step": float(jnp.median(first[success > 0]))}


def main(argv):
  tasks = argv or list(metaworld.TASKS)
  for task in tasks:
    print(json.dumps(scripted_success(task)), flush=True)
    for num_envs in (1, 16, 64):
      print(json.dumps(steps_per_second(task, num_envs)), flush=True)


if __name__ == "__main__":
  main(sys.argv[1:])

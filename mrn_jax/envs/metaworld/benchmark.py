"""Env steps/s and compile time of the Meta-world tasks, plus scripted success.

Usage: ``python -m mrn_jax.envs.metaworld.benchmark [task ...]``

Steps/s: ``mrn_jax.envs.make(task, num_envs=N)`` (episode + vmap + auto-reset
wrappers), a jitted ``lax.scan`` of 100 steps with uniform random actions;
the reset is jitted and run before, outside the timing; the scan is timed on
its second call. Compile time is the scan's first call minus a run.
Scripted success: the task's policy over 50 resets (``policies.make_rollout``,
150 steps, success at any step). Prints one line per measurement, as JSON.
"""

import json
import sys
import time

import jax
import jax.numpy as jnp

import mrn_jax.envs as envs
from mrn_jax.envs import metaworld
from mrn_jax.envs.metaworld import policies

STEPS = 100


def steps_per_second(task: str, num_envs: int) -> dict:
  env = envs.make(task, num_envs=num_envs)
  state = jax.jit(env.reset)(jax.random.PRNGKey(0))

  @jax.jit
  def run(state, rng):
    def body(state, key):
      action = jax.random.uniform(key, (num_envs, env.action_size),
                                  minval=-1.0, maxval=1.0)
      return env.step(state, action), None
    state, _ = jax.lax.scan(body, state, jax.random.split(rng, STEPS))
    return state

  start = time.time()
  jax.block_until_ready(run(state, jax.random.PRNGKey(1)).obs)
  first = time.time() - start
  start = time.time()
  jax.block_until_ready(run(state, jax.random.PRNGKey(2)).obs)
  second = time.time() - start
  return {"task": task, "num_envs": num_envs,
          "env_steps_per_s": round(STEPS * num_envs / second, 1),
          "compile_s": round(first - second, 1), "run_s": round(second, 3)}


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

"""Env steps/s of a registered task: the batched, auto-resetting env a run
steps.

``mrn_jax.envs.make(task, num_envs=N)`` (episode + vmap + auto-reset
wrappers), a jitted ``lax.scan`` of :data:`STEPS` steps with uniform random
actions; the reset is jitted and run before, outside the timing; the scan is
timed on its second call. Compile time is the scan's first call minus a run.
"""

import time

import jax

import mrn_jax.envs as envs

STEPS = 100


def steps_per_second(task: str, num_envs: int, **overrides) -> dict:
  """``overrides``: fields of the task's config (e.g. ``physics_options``)."""
  env = envs.make(task, num_envs=num_envs, **overrides)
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

"""Benchmarks: env steps/s, SAC update vs the FLOP floor, meta step cost,
end-to-end training steps/s and compile time.

Usage::

  python benchmarks/run.py [--quick] [--out results.json] [--only envs,updates,train]

Prints a table and writes a flat JSON mapping metric name → number. Every
timing is the median of several repeats measured in this one run, so ratios
(update / floor, MRN / SAC) compare numbers taken side by side.
"""

from __future__ import annotations

import argparse
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

from timing import flops_of, median_time, write_json  # beside this script


def matmul_rate(repeats: int, rows: int = 1024, inner: int = 1024,
                dtype=jnp.float32) -> float:
  """FLOP/s of a chain of 8 (rows × inner) @ (inner × inner) matmuls, inputs
  in ``dtype``, accumulation in f32 (the machine's matmul floor; 1024² f32
  by default)."""
  chain = 8
  w = (jax.random.normal(jax.random.PRNGKey(0), (inner, inner)) /
       np.sqrt(inner)).astype(dtype)
  x = jax.random.normal(jax.random.PRNGKey(1), (rows, inner))

  @jax.jit
  def f(x):
    for _ in range(chain):
      x = jnp.dot(x.astype(dtype), w, preferred_element_type=jnp.float32)
    return x

  jax.block_until_ready(f(x))
  t = median_time(lambda: jax.block_until_ready(f(x)), repeats)
  return 2.0 * rows * inner * inner * chain / t


# -- environments ------------------------------------------------------------
def bench_envs(results, tasks, num_envs_list, steps, repeats):
  from mrn_jax import envs
  for task in tasks:
    for n in num_envs_list:
      env = envs.make(task, num_envs=n)

      def rollout(state, key):
        def body(s, k):
          a = jax.random.uniform(k, (n, env.action_size), minval=-1, maxval=1)
          return env.step(s, a), ()
        return jax.lax.scan(body, state, jax.random.split(key, steps))[0]

      run = jax.jit(rollout)
      state = jax.jit(env.reset)(jax.random.PRNGKey(0))
      start = time.perf_counter()
      state = jax.block_until_ready(run(state, jax.random.PRNGKey(1)))
      compile_s = time.perf_counter() - start
      t = median_time(lambda: jax.block_until_ready(
          run(state, jax.random.PRNGKey(2))), repeats)
      # The first call is compile + one run: report the compile alone.
      compile_s -= t
      results[f"env_steps_per_s/{task}/{n}"] = n * steps / t
      results[f"env_compile_s/{task}/{n}"] = compile_s
      print(f"  env {task:16s} num_envs={n:3d}: {n * steps / t:9.0f} steps/s "
            f"(compile {compile_s:.1f} s)", flush=True)


# -- updates -----------------------------------------------------------------
SIZES = {"dmc": dict(obs=24, act=6, hidden=(1024, 1024), batch=1024),
         "metaworld": dict(obs=39, act=4, hidden=(256, 256, 256), batch=512)}


def _update_problem(size, matmul_dtype="float32"):
  from mrn_jax import reward
  from mrn_jax.rl import sac as sac_lib
  s = SIZES[size]
  agent = sac_lib.make_sac(s["obs"], s["act"], hidden_sizes=s["hidden"],
                           matmul_dtype=matmul_dtype)
  state = agent.init(jax.random.PRNGKey(0))
  k = jax.random.split(jax.random.PRNGKey(1), 4)
  b = s["batch"]
  batch = sac_lib.Transition(
      jax.random.normal(k[0], (b, s["obs"])),
      jax.random.uniform(k[1], (b, s["act"]), minval=-1, maxval=1),
      jax.random.normal(k[2], (b, s["obs"])), jax.random.normal(k[3], (b,)),
      jnp.full((b,), 0.99))
  learner = reward.init_reward_learner(jax.random.PRNGKey(2), s["obs"],
                                       s["act"], reward.make_reward_optimizer())
  return agent, state, batch, learner


def ten_pairs(batch):
  """10 labelled pairs (one step each) cut from a batch, for the meta step."""
  from mrn_jax import meta
  return meta.PreferenceBatch(batch.obs[:10], batch.action[:10],
                              batch.next_obs[:10], batch.action[10:20],
                              jnp.ones(10))


def meta_problem(size, matmul_dtype="float32"):
  """MRN's meta step at ``size``, jitted, and its arguments: 10 labelled
  pairs, the update problem's batch and bootstrap (closed over)."""
  from mrn_jax import meta, reward
  agent, state, batch, learner = _update_problem(size, matmul_dtype)
  key = jax.random.PRNGKey(3)
  optimizer = reward.make_reward_optimizer(3e-4)
  prefs = ten_pairs(batch)
  boot = agent.bootstrap(state, batch.next_obs, batch.discount, key)
  meta_batch = meta.MetaBatch(batch.obs, batch.action, boot)
  step = jax.jit(lambda rp, ro, cp: meta.meta_update(
      rp, ro, cp, meta_batch, prefs, reward_apply=reward.mean_reward,
      critic_apply=agent.critic_apply, reward_optimizer=optimizer,
      inner_lr=5e-4))
  return step, (learner.params, learner.opt_state, state.critic_params)


def bench_updates(results, repeats):
  """The SAC update and MRN's meta step at both sizes, with float32 and with
  bfloat16 matmuls (``sac.matmul_dtype``), each against the f32 floor."""
  rate = matmul_rate(repeats)
  results["matmul_gflops"] = rate / 1e9
  print(f"  matmul floor: {rate / 1e9:.1f} GFLOP/s (f32, 1024²)")
  for size in SIZES:
    for dtype in ("float32", "bfloat16"):
      tag = "" if dtype == "float32" else "_bf16"
      agent, state, batch, _ = _update_problem(size, dtype)
      update = jax.jit(agent.update)
      critic_step = jax.jit(agent.critic_step)
      key = jax.random.PRNGKey(3)
      jax.block_until_ready(update(state, batch, key))
      jax.block_until_ready(critic_step(state, batch, key))
      t_update = median_time(lambda: jax.block_until_ready(
          update(state, batch, key)), repeats)
      t_critic = median_time(lambda: jax.block_until_ready(
          critic_step(state, batch, key)), repeats)
      flops = flops_of(update, state, batch, key)
      floor = flops / rate
      results[f"sac_updates_per_s{tag}/{size}"] = 1.0 / t_update
      results[f"sac_update_ms{tag}/{size}"] = 1e3 * t_update
      results[f"sac_update_gflop{tag}/{size}"] = flops / 1e9
      results[f"sac_update_floor_ratio{tag}/{size}"] = t_update / floor
      print(f"  SAC update {size:9s} {dtype:8s}: {1e3 * t_update:7.1f} ms, "
            f"{flops / 1e9:.2f} GFLOP, f32 floor {1e3 * floor:.1f} ms, "
            f"ratio {t_update / floor:.2f}", flush=True)

      # MRN's meta step (pseudo-step + outer grad + Adam) vs one critic step.
      step, args = meta_problem(size, dtype)
      jax.block_until_ready(step(*args))
      t_meta = median_time(lambda: jax.block_until_ready(step(*args)),
                           repeats)
      results[f"meta_update_ms{tag}/{size}"] = 1e3 * t_meta
      results[f"meta_update_vs_critic_update{tag}/{size}"] = t_meta / t_critic
      print(f"  meta_update {size:9s} {dtype:8s}: {1e3 * t_meta:7.1f} ms = "
            f"{t_meta / t_critic:.2f}× one critic update "
            f"({1e3 * t_critic:.1f} ms)", flush=True)


# -- end to end --------------------------------------------------------------
def bench_train(results, quick: bool, repeats: int):
  import train_speed  # benchmarks/train_speed.py, beside this script
  # 5 rounds: on this shared machine single chunks vary by ±15%.
  train_speed.bench_train(results, rounds=2 if quick else 5)


def bench_reward_parts(results, quick: bool):
  import reward_parts  # benchmarks/reward_parts.py, beside this script
  for name, (seconds, _) in reward_parts.collect(quick):
    key = "reward_parts_ms/" + name.replace(" ", "_").replace("/", "per")
    results[key] = 1e3 * seconds
    print(f"  {name:55s}: {1e3 * seconds:9.2f} ms", flush=True)


def main(argv=None):
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("--quick", action="store_true",
                      help="fewer tasks, envs and repeats")
  parser.add_argument("--out", default="", help="write the JSON here")
  parser.add_argument("--only", default="envs,updates,reward,train",
                      help="comma-separated subset of envs,updates,reward,"
                      "train")
  parser.add_argument("--tasks", default="", help="comma-separated env tasks")
  parser.add_argument("--num_envs", default="",
                      help="comma-separated env batch sizes (default 1,16,64)")
  args = parser.parse_args(argv)
  from mrn_jax import envs
  parts = set(args.only.split(","))
  repeats = 3 if args.quick else 5
  results = {}
  print(f"backend: {jax.default_backend()} ({jax.devices()[0].device_kind})")
  if "envs" in parts:
    tasks = args.tasks.split(",") if args.tasks else (
        ["cheetah_run"] if args.quick else envs.list_tasks())
    num_envs = ([int(n) for n in args.num_envs.split(",")] if args.num_envs
                else [16] if args.quick else [1, 16, 64])
    bench_envs(results, tasks, num_envs, 50 if args.quick else 100, repeats)
  if "updates" in parts:
    bench_updates(results, repeats)
  if "reward" in parts:
    bench_reward_parts(results, args.quick)
  if "train" in parts:
    bench_train(results, args.quick, repeats)
  print("\n| metric | value |\n|---|---|")
  for k in sorted(results):
    print(f"| {k} | {results[k]:.4g} |")
  write_json(args.out, results)
  return results


if __name__ == "__main__":
  sys.exit(0 if main() else 1)

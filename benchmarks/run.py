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
import json
import statistics
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np


def median_time(fn, repeats: int) -> float:
  """Median wall time of ``fn()`` (which must block) over ``repeats`` calls."""
  times = []
  for _ in range(repeats):
    start = time.perf_counter()
    fn()
    times.append(time.perf_counter() - start)
  return statistics.median(times)


def flops_of(jitted, *args) -> float:
  """XLA's FLOP count of one call of a jitted function."""
  cost = jitted.lower(*args).compile().cost_analysis()
  if isinstance(cost, (list, tuple)):
    cost = cost[0]
  return float(cost.get("flops", float("nan")))


def matmul_rate(repeats: int) -> float:
  """f32 FLOP/s of a 1024² matmul chain (the machine's matmul floor)."""
  n, chain = 1024, 8
  a = jax.random.normal(jax.random.PRNGKey(0), (n, n)) / np.sqrt(n)

  @jax.jit
  def f(x):
    for _ in range(chain):
      x = x @ a
    return x

  jax.block_until_ready(f(a))
  t = median_time(lambda: jax.block_until_ready(f(a)), repeats)
  return 2.0 * n**3 * chain / t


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


def _update_problem(size):
  from mrn_jax import reward
  from mrn_jax.rl import sac as sac_lib
  s = SIZES[size]
  agent = sac_lib.make_sac(s["obs"], s["act"], hidden_sizes=s["hidden"])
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


def bench_updates(results, repeats):
  from mrn_jax import meta, reward
  rate = matmul_rate(repeats)
  results["matmul_gflops"] = rate / 1e9
  print(f"  matmul floor: {rate / 1e9:.1f} GFLOP/s (f32, 1024²)")
  for size in SIZES:
    agent, state, batch, learner = _update_problem(size)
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
    results[f"sac_updates_per_s/{size}"] = 1.0 / t_update
    results[f"sac_update_ms/{size}"] = 1e3 * t_update
    results[f"sac_update_gflop/{size}"] = flops / 1e9
    results[f"sac_update_floor_ratio/{size}"] = t_update / floor
    print(f"  SAC update {size:9s}: {1e3 * t_update:7.1f} ms, "
          f"{flops / 1e9:.2f} GFLOP, floor {1e3 * floor:.1f} ms, "
          f"ratio {t_update / floor:.2f}", flush=True)

    # MRN's meta step (pseudo-step + outer grad + Adam) vs one critic step.
    optimizer = reward.make_reward_optimizer(3e-4)
    prefs = meta.PreferenceBatch(batch.obs[:10], batch.action[:10],
                                 batch.next_obs[:10], batch.action[10:20],
                                 jnp.ones(10))
    boot = agent.bootstrap(state, batch.next_obs, batch.discount, key)
    meta_batch = meta.MetaBatch(batch.obs, batch.action, boot)
    step = jax.jit(lambda rp, ro, cp: meta.meta_update(
        rp, ro, cp, meta_batch, prefs, reward_apply=reward.mean_reward,
        critic_apply=agent.critic_apply, reward_optimizer=optimizer,
        inner_lr=5e-4))
    args = (learner.params, learner.opt_state, state.critic_params)
    jax.block_until_ready(step(*args))
    t_meta = median_time(lambda: jax.block_until_ready(step(*args)), repeats)
    results[f"meta_update_ms/{size}"] = 1e3 * t_meta
    results[f"meta_update_vs_critic_update/{size}"] = t_meta / t_critic
    print(f"  meta_update {size:9s}: {1e3 * t_meta:7.1f} ms = "
          f"{t_meta / t_critic:.2f}× one critic update "
          f"({1e3 * t_critic:.1f} ms)", flush=True)


# -- end to end --------------------------------------------------------------
def train_configs():
  """(name, config) pairs timed end to end; same task and sizes for all."""
  from experiments.configs import mrn, pebble, sac
  out = []
  for name, module in (("sac", sac), ("pebble", pebble), ("mrn", mrn)):
    c = module.get_config("walker_walk")
    c.sac.hidden_dim, c.sac.hidden_depth, c.batch_size = 256, 2, 256
    c.log_frequency = 1000  # one chunk = N = 1000 steps: one bilevel step
    c.num_train_steps = 1_000_000  # the paper's replay capacity
    c.num_seed_steps = 500
    c.unsup.num_unsup_steps = 500
    c.eval_frequency = c.num_train_steps
    c.progress_bar = False
    out.append((f"{name}/walker_walk_256x2", c))
  return out


STORED = 100_000  # transitions in the buffer while timing (relabel cost)


def _steady_state(trainer, config):
  """A train state past the seed/unsup phases and the first feedback, with
  ``STORED`` transitions counted in the buffer; and the compiled chunk."""
  ts = trainer.init_state(jax.random.PRNGKey(0))
  start = time.perf_counter()
  compiled = trainer.train_chunk.lower(ts).compile()
  compile_s = time.perf_counter() - start
  step = 0
  while step <= config.num_seed_steps + config.unsup.num_unsup_steps:
    if trainer.pbrl is not None:
      ts, _ = trainer.pbrl.before_chunk(ts, step)
    ts, _ = compiled(ts)
    step += config.log_frequency
  ts = ts.replace(buffer=ts.buffer.replace(
      size=jnp.maximum(ts.buffer.size, STORED)))
  return ts, compiled, compile_s


def bench_train(results, quick: bool, repeats: int):
  """Steady-state steps/s of SAC, PEBBLE and MRN, timed round-robin.

  Each algorithm is past its seed/unsup phases and first feedback, with
  ``STORED`` transitions in the buffer, so MRN's chunk holds one bilevel step
  and one relabel of that many transitions. The chunks of the three are timed
  in turn, ``repeats`` rounds, so a change of machine load hits all three
  alike; the median per algorithm is reported. A PbRL step also pays its
  share of the feedback sessions (one per ``num_interact`` steps: query
  selection, teacher, reward training, relabel), timed the same way and added
  as ``session time × log_frequency / num_interact``.
  """
  from mrn_jax import train
  runs = {}
  for name, config in train_configs():
    trainer = train.Trainer(config)
    ts, compiled, compile_s = _steady_state(trainer, config)
    results[f"compile_s/{name}"] = compile_s
    runs[name] = [trainer, config, ts, compiled, [], []]
    print(f"  train {name:28s}: compiled in {compile_s:.1f} s", flush=True)
  rounds = 2 if quick else repeats
  for r in range(rounds):
    for name, run in runs.items():
      trainer, config, ts, compiled, times, sessions = run
      start = time.perf_counter()
      ts, metrics = compiled(ts)
      jax.block_until_ready(metrics)
      times.append(time.perf_counter() - start)
      if trainer.pbrl is not None:
        key = jax.random.PRNGKey(r)
        start = time.perf_counter()
        ts, metrics = trainer.pbrl.feedback(ts, key, jnp.asarray(False))
        jax.block_until_ready(metrics)
        sessions.append(time.perf_counter() - start)
      run[2] = ts
  for name, (trainer, config, _, _, times, sessions) in runs.items():
    seconds = statistics.median(times)
    if sessions:
      # The first timed session includes its compile: drop it when possible.
      session_s = statistics.median(sessions[1:] or sessions)
      results[f"feedback_session_s/{name}"] = session_s
      seconds += session_s * config.log_frequency / config.reward.num_interact
    sps = config.log_frequency / seconds
    results[f"train_steps_per_s/{name}"] = sps
    print(f"  train {name:28s}: {sps:8.1f} steps/s "
          f"(median of {len(times)} chunks)", flush=True)
  base = results.get("train_steps_per_s/sac/walker_walk_256x2")
  for algo in ("pebble", "mrn"):
    key = f"train_steps_per_s/{algo}/walker_walk_256x2"
    if base and key in results:
      results[f"train_speed_vs_sac/{algo}"] = results[key] / base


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
  if args.out:
    with open(args.out, "w") as f:
      json.dump(results, f, indent=1, sort_keys=True)
  return results


if __name__ == "__main__":
  sys.exit(0 if main() else 1)

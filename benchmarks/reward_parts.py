"""Cost of the reward-side pieces at paper sizes; prints a table, writes JSON.

    python benchmarks/reward_parts.py [--out reward_bench.json] [--quick]

(``benchmarks/run.py`` includes these rows as ``reward_parts_ms/...``.)

Times (after a first call that compiles, median of a few calls,
block_until_ready):
k-NN state-entropy reward (PEBBLE), one reward training session (walker and
hammer label counts), disagreement query selection, and the per-step cost of
the episode store. Meant to move to benchmarks/ with the others.
"""

from __future__ import annotations

import argparse
import json
import time

import jax
import jax.numpy as jnp

from mrn_jax import pebble
from mrn_jax import reward


def _time(fn, *args, repeats=3):
  start = time.perf_counter()
  jax.block_until_ready(fn(*args))
  compile_s = time.perf_counter() - start
  times = []
  for _ in range(repeats):
    start = time.perf_counter()
    jax.block_until_ready(fn(*args))
    times.append(time.perf_counter() - start)
  return sorted(times)[len(times) // 2], compile_s


def bench_knn(batch, count, obs_size=24, capacity=None):
  capacity = capacity or count
  key = jax.random.PRNGKey(0)
  buffer_obs = jax.random.normal(key, (capacity, obs_size))
  obs = buffer_obs[:batch]
  fn = jax.jit(lambda o, b, c: pebble.knn_distance(o, b, c))
  return _time(fn, obs, buffer_obs, jnp.int32(count))


def bench_training(n_labels, obs_size, action_size, epochs, segment=50):
  key = jax.random.PRNGKey(0)
  optimizer = reward.make_reward_optimizer()
  state = reward.init_reward_learner(key, obs_size, action_size, optimizer)
  prefs = reward.init_preferences(n_labels, segment, obs_size, action_size)
  keys = jax.random.split(key, 5)
  shape = (n_labels, segment)
  prefs = reward.append_preferences(
      prefs, jax.random.normal(keys[0], shape + (obs_size,)),
      jax.random.normal(keys[1], shape + (action_size,)),
      jax.random.normal(keys[2], shape + (obs_size,)),
      jax.random.normal(keys[3], shape + (action_size,)),
      jax.random.bernoulli(keys[4], 0.5, (n_labels,)).astype(jnp.float32),
      jnp.ones((n_labels,), bool))
  # random labels: accuracy never reaches 0.97, so every epoch runs.
  train = jax.jit(reward.make_reward_trainer(optimizer, max_epochs=epochs))
  return _time(train, state, prefs, key, repeats=1)


def bench_selection(num_queries, obs_size, action_size, episode_length=1000):
  key = jax.random.PRNGKey(0)
  store = reward.init_episode_store(16, episode_length, obs_size, action_size)
  store = store.replace(num_committed=jnp.int32(100),
                        obs=jax.random.normal(key, store.obs.shape))
  params = reward.init_ensemble(key, obs_size, action_size)
  fn = jax.jit(lambda s, k, p: reward.select_queries(
      s, k, p, feed_type=1, num_queries=num_queries))
  return _time(fn, store, key, params)


def bench_store(num_envs, obs_size, action_size, steps=1000):
  store = reward.init_episode_store(num_envs, 1000, obs_size, action_size)

  @jax.jit
  def run(store):
    def step(s, i):
      x = jnp.full((num_envs, obs_size), i, jnp.float32)
      a = jnp.zeros((num_envs, action_size))
      return reward.add_step(s, x, a, jnp.zeros((num_envs,))), None
    return jax.lax.scan(step, store, jnp.arange(steps))[0]

  per_call, compile_s = _time(run, store)
  return per_call / steps, compile_s


def collect(quick: bool) -> list[tuple[str, tuple[float, float]]]:
  """(name, (median seconds, first-call seconds)) rows."""
  rows = [("knn B=1024 count=10k d=24", bench_knn(1024, 10_000)),
          ("knn B=1024 count=10k d=24 in 1M-capacity buffer",
           bench_knn(1024, 10_000, capacity=1_000_000))]
  if not quick:
    rows.append(("knn B=1024 count=100k d=24", bench_knn(1024, 100_000)))
  rows += [("episode store add_step / env step, 16 envs, walker",
            bench_store(16, 24, 6)),
           ("select 10 of 100 (disagreement), walker",
            bench_selection(10, 24, 6)),
           ("train session: 100 labels, 50 epochs, walker",
            bench_training(100, 24, 6, 50))]
  if not quick:
    rows.append(("train session: 10000 labels, 1 epoch (of 20), hammer",
                 bench_training(10_000, 39, 4, 1)))
  return rows


def main():
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("--out", default=None)
  parser.add_argument("--quick", action="store_true")
  args = parser.parse_args()
  print(f"backend: {jax.default_backend()}, devices: {jax.devices()}")
  rows = []
  for name, (seconds, compile_s) in collect(args.quick):
    rows.append({"name": name, "seconds": seconds, "first_call_s": compile_s})
    print(f"{name:<55} {seconds * 1e3:10.2f} ms   "
          f"(first call {compile_s:.1f} s)")
  if args.out:
    with open(args.out, "w") as f:
      json.dump({"backend": jax.default_backend(), "rows": rows}, f, indent=1)


if __name__ == "__main__":
  main()

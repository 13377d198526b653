"""End-to-end training steps/s of every method, and compile times.

Used by ``benchmarks/run.py --only train`` (SAC, PEBBLE, MRN); every method
(SAC, PEBBLE, SURF, RUNE, MRN, PPO, PrefPPO where its config exists) in one
run: ``python benchmarks/train_speed.py --algos all [--sizes 256x2]``.
PPO and PrefPPO run their own walker_walk configs (``ppo.py:walker_walk``,
B-Pref's 32 envs × 500 steps per rollout, 3×256 networks), timed per
rollout chunk, a PrefPPO session added per ``num_interact`` steps; PrefPPO
is first driven through its unsupervised phase and first session, so its
timed chunks are the reward-learning phase's. For each network size (256×2 with
batch 256, and the paper's 1024×2 with batch 1024) on walker_walk, with the
paper's N = 1000 steps between bilevel steps and a 1M-transition buffer:

1. every algorithm's chunk program and its feedback program are compiled
   ahead of time and timed (the compile time of each);
2. each run is driven past its seed/unsup phases and first feedback session,
   then ``STORED`` transitions are counted in the buffer, so a relabel costs
   what it costs at that stage of a run;
3. chunks are timed round-robin (SAC, PEBBLE, MRN, ...), so a change of
   machine load hits all alike; the median per program is reported.

A chunk is ``L`` = ``log_frequency`` steps. MRN runs one bilevel step (and a
relabel) per N steps: with L < N its cost per N steps is one chunk that
starts at a multiple of N plus N/L − 1 chunks that do not, each timed at a
fixed start step (``env_steps`` is reset before each timed chunk; the
``meta/steps`` metric of every timed chunk is checked, so a chunk timed as
"bilevel" really ran one and a "plain" one did not). A PbRL step also pays
its share of the feedback sessions (one per ``num_interact`` steps), timed
the same way and added as ``session time × N / num_interact``. At 256×2 (the
CPU size) SURF's session is the CPU size's too (``tasks.CPU_SURF``: 100
epochs, ``mu`` = 1; the paper's 1000 epochs and ``mu`` = 4 stay at 1024×2).
"""

from __future__ import annotations

import statistics
import time

import jax
import jax.numpy as jnp

from mrn_jax.config import algos_of

STORED = 100_000  # transitions in the buffer while timing (relabel cost)
ALGOS = ("sac", "pebble", "mrn")  # benchmarks/run.py's train benchmark
ALL_ALGOS = algos_of("offpolicy")  # each at every size
ON_POLICY = algos_of("ppo")  # their own configs, once
# name: (hidden_dim, batch_size, log_frequency L, num_seed_steps,
# num_unsup_steps). The 1024×2 update is ~20× dearer, so its chunks are
# shorter; seed steps (no updates) fill the first episode cheaply.
SIZES = {"256x2": (256, 256, 1000, 500, 500),
         "1024x2": (1024, 1024, 50, 900, 100)}


def make_config(algo: str, size: str):
  """The walker_walk config of ``algo`` at ``size`` (see :data:`SIZES`)."""
  import importlib
  from experiments.configs import tasks
  module = importlib.import_module(f"experiments.configs.{algo}")
  hidden, batch, chunk, seed_steps, unsup_steps = SIZES[size]
  c = module.get_config("walker_walk")
  c.sac.hidden_dim, c.sac.hidden_depth, c.batch_size = hidden, 2, batch
  c.log_frequency = chunk
  c.num_train_steps = 1_000_000  # the paper's replay capacity
  c.num_seed_steps = seed_steps
  c.unsup.num_unsup_steps = unsup_steps
  c.eval_frequency = c.num_train_steps
  c.checkpoint_frequency = 0
  c.progress_bar = False
  if size == "256x2":
    tasks.cpu_surf(c)
  return c


class _Run:
  """One algorithm at one size: its trainer, compiled programs and timings."""

  def __init__(self, algo: str, size: str, results: dict):
    from mrn_jax import train
    self.name = f"{algo}/walker_walk_{size}"
    self.config = config = make_config(algo, size)
    self.trainer = trainer = train.make_trainer(config)
    self.times = {"plain": [], "bilevel": [], "session": []}
    ts = trainer.init_state(jax.random.PRNGKey(0))
    start = time.perf_counter()
    self.chunk = trainer.train_chunk.lower(ts).compile()
    results[f"compile_s/chunk/{self.name}"] = time.perf_counter() - start
    line = f"chunk {results[f'compile_s/chunk/{self.name}']:.1f} s"
    self.feedback = None
    key = jax.random.PRNGKey(1)
    if trainer.reward_phases.learns:
      start = time.perf_counter()
      self.feedback = trainer.reward_phases.feedback.lower(
          ts, key, jnp.asarray(True)).compile()
      results[f"compile_s/feedback/{self.name}"] = (time.perf_counter() -
                                                    start)
      line += f", feedback {results[f'compile_s/feedback/{self.name}']:.1f} s"
    print(f"  train {self.name:24s}: compiled: {line}", flush=True)
    self.ts = self._past_first_feedback(ts)

  def _past_first_feedback(self, ts):
    cfg, pbrl = self.config, self.trainer.reward_phases
    step = 0
    while step <= cfg.num_seed_steps + cfg.unsup.num_unsup_steps:
      if pbrl.learns and step == pbrl.unsup_end:
        ts, _ = self.feedback(ts, jax.random.PRNGKey(2), jnp.asarray(True))
      ts, _ = self.chunk(ts)
      step += cfg.log_frequency
    # Dispatch is asynchronous: without this wait, these chunks would still
    # be running while the next run compiles and the first chunk is timed.
    ts = jax.block_until_ready(ts)
    return ts.replace(buffer=ts.buffer.replace(
        size=jnp.maximum(ts.buffer.size, STORED)))

  @property
  def is_mrn(self) -> bool:
    return getattr(self.trainer.reward_phases, "is_mrn", False)

  def start_steps(self) -> dict:
    """Start steps of a chunk without and (MRN) with a bilevel step."""
    cfg = self.config
    n, chunk = cfg.meta.num_meta_steps, cfg.log_frequency
    c = -(-(cfg.num_seed_steps + cfg.unsup.num_unsup_steps) // n) + 1
    starts = {"bilevel": c * n} if self.is_mrn else {}
    if chunk < n or not self.is_mrn:
      starts["plain"] = c * n - chunk if self.is_mrn else c * n
    return starts

  def time_round(self, round_index: int):
    """Times one chunk of each kind, then (PbRL) one feedback session."""
    for kind, start_step in self.start_steps().items():
      ts = self.ts.replace(env_steps=jnp.asarray(start_step, jnp.int32))
      start = time.perf_counter()
      ts, metrics = self.chunk(ts)
      jax.block_until_ready((ts, metrics))
      self.times[kind].append(time.perf_counter() - start)
      if self.is_mrn:
        meta_steps = int(metrics["meta/steps"])
        expected = 1 if kind == "bilevel" else 0
        if meta_steps != expected:
          raise RuntimeError(f"{self.name}: the {kind} chunk at step "
                             f"{start_step} ran {meta_steps} bilevel steps")
      self.ts = ts
    if self.feedback is not None:
      key, first = jax.random.PRNGKey(round_index), jnp.asarray(False)
      start = time.perf_counter()
      self.ts, metrics = self.feedback(self.ts, key, first)
      jax.block_until_ready((self.ts, metrics))
      self.times["session"].append(time.perf_counter() - start)

  def steps_per_s(self, results: dict) -> float:
    """Steady-state steps/s over one period of N steps (module docstring)."""
    cfg = self.config
    n, chunk = cfg.meta.num_meta_steps, cfg.log_frequency
    med = {k: statistics.median(v) for k, v in self.times.items() if v}
    if self.is_mrn:
      seconds = med["bilevel"] + (n // chunk - 1) * med.get("plain", 0.0)
    else:
      seconds = (n // chunk) * med["plain"]
    for kind in ("plain", "bilevel"):
      if kind in med:
        results[f"chunk_s/{kind}/{self.name}"] = med[kind]
    if "session" in med:
      results[f"feedback_session_s/{self.name}"] = med["session"]
      seconds += med["session"] * n / cfg.reward.num_interact
    return n / seconds


class _OnPolicyRun:
  """PPO or PrefPPO on ``<algo>.py:walker_walk``: rollout chunks (and
  sessions) timed like :class:`_Run`'s."""

  def __init__(self, algo: str, results: dict):
    import importlib
    from mrn_jax import train
    self.name = f"{algo}/walker_walk_paper"
    self.config = config = importlib.import_module(
        f"experiments.configs.{algo}").get_config("walker_walk")
    config.progress_bar = False
    self.trainer = trainer = train.make_trainer(config)
    self.times = {"plain": [], "session": []}
    self.ts = ts = trainer.init_run_state()
    start = time.perf_counter()
    self.chunk = trainer.train_chunk.lower(ts).compile()
    results[f"compile_s/chunk/{self.name}"] = time.perf_counter() - start
    line = f"chunk {results[f'compile_s/chunk/{self.name}']:.1f} s"
    self.feedback = None
    if trainer.reward_phases.learns:
      args = trainer.reward_phases.feedback_args(ts, 0)
      start = time.perf_counter()
      self.feedback = trainer.reward_phases.feedback.lower(*args).compile()
      results[f"compile_s/feedback/{self.name}"] = (time.perf_counter() -
                                                    start)
      line += f", feedback {results[f'compile_s/feedback/{self.name}']:.1f} s"
    print(f"  train {self.name:24s}: compiled: {line}", flush=True)
    if trainer.reward_phases.learns:  # past the unsupervised phase and the
      # first session, so the timed chunks train on the learned reward
      while int(ts.env_steps) < trainer.reward_phases.unsup_end:
        ts, _ = self.chunk(ts)
      ts, _ = self.feedback(*trainer.reward_phases.feedback_args(
          ts, int(ts.env_steps)))
      print(f"  train {self.name:24s}: past the unsupervised phase "
            f"({int(ts.env_steps)} steps) and the first session", flush=True)
    self.ts, _ = jax.block_until_ready(self.chunk(ts))

  def time_round(self, round_index: int):
    start = time.perf_counter()
    self.ts, metrics = jax.block_until_ready(self.chunk(self.ts))
    self.times["plain"].append(time.perf_counter() - start)
    if self.feedback is not None:
      args = self.trainer.reward_phases.feedback_args(self.ts, round_index)
      start = time.perf_counter()
      self.ts, metrics = jax.block_until_ready(self.feedback(*args))
      self.times["session"].append(time.perf_counter() - start)

  def steps_per_s(self, results: dict) -> float:
    cfg = self.config
    seconds = statistics.median(self.times["plain"])
    results[f"chunk_s/plain/{self.name}"] = seconds
    if self.times["session"]:
      session = statistics.median(self.times["session"])
      results[f"feedback_session_s/{self.name}"] = session
      seconds += session * cfg.log_frequency / cfg.reward.num_interact
    return cfg.log_frequency / seconds


def _report(runs, results):
  for run in runs:
    sps = run.steps_per_s(results)
    results[f"train_steps_per_s/{run.name}"] = sps
    chunks = {k: len(v) for k, v in run.times.items() if v}
    print(f"  train {run.name:24s}: {sps:8.2f} steps/s (median of "
          f"{chunks})", flush=True)


def bench_train(results: dict, rounds: int, sizes=tuple(SIZES),
                algos=ALGOS):
  """Fills ``results`` with steps/s, ratios to SAC and compile times; the
  on-policy ``algos`` run once, at their own config."""
  off_policy = [a for a in algos if a not in ON_POLICY]
  for size in sizes:
    runs = [_Run(algo, size, results) for algo in off_policy]
    for r in range(rounds):
      for run in runs:
        run.time_round(r)
    _report(runs, results)
    if "sac" not in off_policy:
      continue
    base = results[f"train_steps_per_s/sac/walker_walk_{size}"]
    for algo in off_policy[1:]:
      ratio = results[f"train_steps_per_s/{algo}/walker_walk_{size}"] / base
      results[f"train_speed_vs_sac/{algo}/{size}"] = ratio
      print(f"  train {algo:6s} / sac at {size}: {ratio:.3f}", flush=True)
  runs = [_OnPolicyRun(algo, results) for algo in algos if algo in ON_POLICY]
  for r in range(rounds):
    for run in runs:
      run.time_round(r)
  _report(runs, results)


def main(argv=None):
  import argparse
  import os
  import sys
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("--algos", default="all",
                      help="comma-separated, or 'all' (every method whose "
                      "config exists)")
  parser.add_argument("--sizes", default=",".join(SIZES))
  parser.add_argument("--rounds", type=int, default=5)
  parser.add_argument("--out", default="", help="write the JSON here")
  args = parser.parse_args(argv)
  here = os.path.dirname(os.path.abspath(__file__))
  configs = os.path.join(os.path.dirname(here), "experiments", "configs")
  algos = (ALL_ALGOS + ON_POLICY if args.algos == "all"
           else tuple(args.algos.split(",")))
  missing = [a for a in algos
             if not os.path.exists(os.path.join(configs, f"{a}.py"))]
  if args.algos != "all" and missing:
    parser.error(f"no config for {', '.join(missing)}")
  algos = tuple(a for a in algos if a not in missing)
  sizes = tuple(args.sizes.split(","))
  unknown = [s for s in sizes if s not in SIZES]
  if unknown:
    parser.error(f"unknown sizes {unknown}; valid: {', '.join(SIZES)}")
  results = {}
  bench_train(results, args.rounds, sizes, algos)
  sys.path.insert(0, here)
  import timing  # benchmarks/timing.py, beside this script
  timing.write_json(args.out, results)
  return 0


if __name__ == "__main__":
  raise SystemExit(main())

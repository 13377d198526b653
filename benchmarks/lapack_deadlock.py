"""Reproducer for the batched-LAPACK deadlock of jaxlib 0.10.2 on CPU.

Runs one program ``--iterations`` times in a child process under a watchdog.
An iteration that has not finished after ``--stall-seconds`` is checked: if
the child used (almost) no CPU for a few seconds, it is a stall (the deadlock
sits at 0% CPU); a busy child gets up to ten times longer before it counts as
one. On a stall the native stacks of all the child's threads are dumped with
``gdb -p PID -batch -ex "thread apply all bt"``, the child is killed and a
fresh one continues with the remaining iterations.

Programs:
  qr3: three independent ``jnp.linalg.qr`` of (2, 256, 256) in one jit (the
    minimal reproducer).
  critic_reset_flax: ``SAC.reset_critic`` under jit with flax's orthogonal
    init in the critic (the old code path: one batched QR per layer).
  critic_reset: the project's ``SAC.reset_critic`` under jit.
  feedback: the tiny probe PbRL trainer's feedback session.
  chunk: that trainer's train chunk (100 env steps with MRN updates).
  rollout: 20 steps of quadruped_walk at 64 envs as ``envs.make`` builds it
    (two groups of 32, whose batched Cholesky is not split).
  rollout_one_vmap: the same with all 64 envs in one vmap (the old path: the
    batched Cholesky is split across the pool).

Usage:
  python benchmarks/lapack_deadlock.py --programs qr3,critic_reset \
      --iterations 30 --out runs/lapack_deadlock.json

Prints ``program: stalls k of N`` and writes the results as JSON. Do not pin
it to one core: the deadlock needs XLA's pool to have two or more threads,
which XLA sizes from the CPU affinity.
"""

from __future__ import annotations

import argparse
import json
import os
import selectors
import signal
import subprocess
import sys
import time

PROGRAMS = ("qr3", "critic_reset_flax", "critic_reset", "feedback", "chunk",
            "rollout", "rollout_one_vmap")


# -- child: build one program and run it, one line per finished iteration --
def _build(name: str, hidden: tuple[int, ...]):
  import jax
  import jax.numpy as jnp

  if name == "qr3":
    xs = [jax.random.normal(jax.random.key(i), (2, 256, 256)) for i in range(3)]
    f = jax.jit(lambda a, b, c: (jnp.linalg.qr(a), jnp.linalg.qr(b),
                                 jnp.linalg.qr(c)))
    return lambda i: f(*xs)

  if name in ("critic_reset", "critic_reset_flax"):
    from mrn_jax.rl import sac as sac_lib
    sac = sac_lib.make_sac(24, 6, hidden_sizes=hidden)
    if name == "critic_reset_flax":
      sac.critic = _flax_critic(hidden)
    state = sac.init(jax.random.key(0))
    reset = jax.jit(sac.reset_critic)
    return lambda i: reset(state, jax.random.key(i))

  if name in ("rollout", "rollout_one_vmap"):
    from mrn_jax import envs
    from mrn_jax.envs import wrappers
    env = envs.make("quadruped_walk", num_envs=64)
    if name == "rollout_one_vmap":  # swap the grouped vmap for one vmap
      env = wrappers.AutoResetWrapper(wrappers.VmapWrapper(env.env.env, 64))
    actions = jax.random.uniform(jax.random.key(1), (20, 64, env.action_size),
                                 minval=-1.0, maxval=1.0)
    roll = jax.jit(lambda s: jax.lax.scan(
        lambda s, a: (env.step(s, a), None), s, actions)[0])
    box = {"state": jax.jit(env.reset)(jax.random.key(0))}

    def run_rollout(i):
      del i
      box["state"] = roll(box["state"])
      return box["state"].obs
    return run_rollout

  if name in ("feedback", "chunk"):
    from experiments.configs import mrn
    from mrn_jax import train
    c = mrn.get_config("probe")  # later sessions query nothing, same program
    trainer = train.make_trainer(c)
    box = {"ts": trainer.init_state(jax.random.key(0))}
    for _ in range(2):  # seed and unsupervised chunks fill the buffer
      box["ts"], _ = trainer.train_chunk(box["ts"])
    if name == "chunk":  # labels, so the chunks run MRN's bilevel steps
      box["ts"], _ = trainer.reward_phases.feedback(box["ts"], jax.random.key(0),
                                           jnp.asarray(True))

    def run(i):
      if name == "chunk":
        box["ts"], metrics = trainer.train_chunk(box["ts"])
      else:
        box["ts"], metrics = trainer.reward_phases.feedback(
            box["ts"], jax.random.key(i), jnp.asarray(True))
      return metrics
    return run
  raise ValueError(name)


def _flax_critic(hidden):
  """networks.Critic with flax's (LAPACK, batched under the heads' vmap)
  orthogonal init: the code path before the fix."""
  import flax.linen as nn
  from mrn_jax.rl import networks
  return networks.Critic(hidden, kernel_init=nn.initializers.orthogonal())


def child(name: str, first: int, last: int, hidden: tuple[int, ...]):
  import jax
  run = _build(name, hidden)
  jax.block_until_ready(run(first))  # compile (and iteration `first`)
  print(f"ready {first}", flush=True)
  for i in range(first + 1, last):
    t = time.perf_counter()
    jax.block_until_ready(run(i))
    print(f"done {i} {time.perf_counter() - t:.4f}", flush=True)


# -- parent: watchdog ---------------------------------------------------------
def _cpu_seconds(pid: int) -> float:
  with open(f"/proc/{pid}/stat") as f:
    fields = f.read().rsplit(")", 1)[1].split()
  return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _dump_stacks(pid: int, path: str) -> int:
  """Writes gdb's backtrace of every thread; returns threads in ParallelBatchMap."""
  out = subprocess.run(
      ["gdb", "-p", str(pid), "-batch", "-ex", "thread apply all bt"],
      capture_output=True, text=True, timeout=300, check=False).stdout
  with open(path, "w") as f:
    f.write(out)
  return sum("ParallelBatchMap" in t for t in out.split("\nThread ")[1:])


def measure(name: str, iterations: int, stall_seconds: float, hidden,
            stack_dir: str, env: dict, compile_seconds: float = 900) -> dict:
  stalls, times = [], []
  next_i = 0
  while next_i < iterations:
    proc = subprocess.Popen(
        [sys.executable, os.path.abspath(__file__), "--child", name,
         "--first", str(next_i), "--last", str(iterations),
         "--hidden", ",".join(map(str, hidden))],
        stdout=subprocess.PIPE, text=True, cwd=os.getcwd(), env=env)
    sel = selectors.DefaultSelector()
    sel.register(proc.stdout, selectors.EVENT_READ)
    ready, last, done = False, time.time(), False
    while True:
      if sel.select(timeout=1.0):
        line = proc.stdout.readline()
        if not line:  # the child finished (or died)
          if proc.wait() != 0:
            raise RuntimeError(f"{name}: child exited with {proc.returncode}")
          done = True
          break
        _, i, *rest = line.split()
        ready, last, next_i = True, time.time(), int(i) + 1
        times.extend(float(r) for r in rest)
        continue
      idle = time.time() - last
      if idle < stall_seconds:
        continue
      # No iteration finished within the limit: idle (deadlock) or busy
      # (compiling, or just slow)?
      cpu0 = _cpu_seconds(proc.pid)
      time.sleep(3)
      cpu = _cpu_seconds(proc.pid) - cpu0
      busy_limit = 10 * stall_seconds if ready else compile_seconds
      if sel.select(timeout=0) or (cpu > 0.05 and idle < busy_limit):
        continue
      path = os.path.join(stack_dir, f"{name}_stall{len(stalls)}_{proc.pid}.txt")
      in_batch_map = _dump_stacks(proc.pid, path)
      proc.kill()
      proc.wait()
      stalls.append({"iteration": next_i, "compiled": ready,
                     "cpu_s_in_3s": round(cpu, 3),
                     "threads_in_ParallelBatchMap": in_batch_map,
                     "stacks": path})
      print(f"  {name}: stall at iteration {next_i} (cpu {cpu:.2f} s in 3 s, "
            f"{in_batch_map} threads in ParallelBatchMap) -> {path}",
            flush=True)
      next_i += 1
      break
    if done:
      break
  times.sort()
  return {"program": name, "iterations": iterations, "stalls": len(stalls),
          "stall_details": stalls,
          "median_iteration_s": times[len(times) // 2] if times else None}


def main(argv=None):
  p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
  p.add_argument("--programs", default="qr3,critic_reset_flax,critic_reset")
  p.add_argument("--iterations", type=int, default=30)
  p.add_argument("--stall-seconds", type=float, default=10.0)
  p.add_argument("--hidden", default="256,256,256",
                 help="critic hidden sizes for the critic_reset programs")
  p.add_argument("--out", default="runs/lapack_deadlock.json")
  p.add_argument("--openblas-threads", default="1",
                 help="OPENBLAS_NUM_THREADS for the child ('' inherits). "
                 "With other jobs on the cores, OpenBLAS's own threads make a "
                 "256x256 QR take seconds instead of milliseconds; the "
                 "deadlock is in XLA's pool, not OpenBLAS's.")
  p.add_argument("--child", choices=PROGRAMS, help=argparse.SUPPRESS)
  p.add_argument("--first", type=int, default=0, help=argparse.SUPPRESS)
  p.add_argument("--last", type=int, default=0, help=argparse.SUPPRESS)
  args = p.parse_args(argv)
  hidden = tuple(int(h) for h in args.hidden.split(","))
  if args.child:
    signal.signal(signal.SIGPIPE, signal.SIG_DFL)
    return child(args.child, args.first, args.last, hidden)

  import jax
  import jaxlib
  stack_dir = os.path.splitext(args.out)[0] + "_stacks"
  os.makedirs(stack_dir, exist_ok=True)
  env = dict(os.environ)
  if args.openblas_threads:
    env["OPENBLAS_NUM_THREADS"] = args.openblas_threads
  results = {"jax": jax.__version__, "jaxlib": jaxlib.__version__,
             "cpus": len(os.sched_getaffinity(0)),
             "XLA_FLAGS": env.get("XLA_FLAGS", ""),
             "OPENBLAS_NUM_THREADS": env.get("OPENBLAS_NUM_THREADS"),
             "hidden": list(hidden), "stall_seconds": args.stall_seconds,
             "programs": []}
  for name in args.programs.split(","):
    t = time.time()
    r = measure(name, args.iterations, args.stall_seconds, hidden, stack_dir,
                env)
    r["wall_s"] = round(time.time() - t, 1)
    results["programs"].append(r)
    print(f"{name}: stalls {r['stalls']} of {r['iterations']} "
          f"(median iteration {r['median_iteration_s']} s, {r['wall_s']} s)",
          flush=True)
    with open(args.out, "w") as f:
      json.dump(results, f, indent=1)


if __name__ == "__main__":
  sys.exit(main())

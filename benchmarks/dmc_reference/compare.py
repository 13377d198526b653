"""Our MJX DM Control tasks (MuJoCo Playground's models) against real
dm_control, from matched states.

Runs in the project's environment; the dm_control side runs in the official
code's venv (``benchmarks/official_learning/setup.sh``) through
``native.py``, called as a subprocess.

  python benchmarks/dmc_reference/compare.py replay [--tasks walker_walk,...]
      Open-loop: our env's reset states and uniform random actions, stepped
      on ours and on dm_control. Per step count, the median over resets of
      the largest |qpos| gap, and each side's mean reward per step. The
      dm_control side runs twice, with its own physics options and with
      Playground's (``native.py --physics playground``); ``--ours_physics
      playground`` steps ours with Playground's options instead of
      dm_control's (the task's ``physics_options``).
  python benchmarks/dmc_reference/compare.py transfer --task T --workdir RUN
      A run's deterministic SAC-family actor closed-loop for 1000 steps from
      the same reset states on both sides (and on dm_control with
      Playground's options): return per reset, mean ± std.

Each command prints a markdown table and writes it as JSON (``--out``).
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import subprocess
import sys
import tempfile

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
sys.path.insert(0, os.path.join(HERE, "..", "metaworld_reference"))
import policy_export  # noqa: E402  pylint: disable=wrong-import-position
# Our tasks' physics options; native.py --physics takes the same names for the
# dm_control side (its own options, and those of Playground's copy).
from mrn_jax.envs.dmc import PHYSICS_OPTIONS  # noqa: E402  pylint: disable=wrong-import-position

NATIVE = os.path.join(HERE, "native.py")
DEFAULT_VENV = os.path.join(ROOT, ".venv-official")
TASKS = ("walker_walk", "cheetah_run")


def native_python(venv: str) -> str:
  python = os.path.join(venv, "bin", "python")
  if not os.path.exists(python):
    sys.exit(f"no venv with dm_control at {venv}: run "
             f"bash benchmarks/official_learning/setup.sh {venv}")
  return python


def run_native(venv, *args) -> dict:
  """``native.py ARGS... OUT.npz`` (the last argument is filled in)."""
  with tempfile.TemporaryDirectory() as tmp:
    out = os.path.join(tmp, "out.npz")
    args = [a if a != "OUT" else out for a in args]
    subprocess.run([native_python(venv), NATIVE, *args], check=True,
                   stderr=subprocess.DEVNULL)
    return dict(np.load(out))


@functools.lru_cache(maxsize=None)
def our_env(task: str, resets: int, physics: str = "dm_control"):
  """Our task, batched over ``resets`` with no auto-reset, jitted, with
  ``physics`` as its ``physics_options``."""
  import jax  # pylint: disable=import-outside-toplevel
  from mrn_jax.envs import registry, wrappers  # pylint: disable=import-outside-toplevel
  config = registry.task_config(task, physics_options=physics)
  env = registry.get_spec(task).env_class(config)
  batched = wrappers.VmapWrapper(
      env, resets, registry.lapack_safe_group_size(env, resets))
  return env, jax.jit(batched.reset), jax.jit(batched.step)


def reset_states(task, resets, seed):
  """Our env's reset states: (qpos, qvel) as float64 arrays."""
  import jax  # pylint: disable=import-outside-toplevel
  _, reset, _ = our_env(task, resets)
  state = reset(jax.random.PRNGKey(seed))
  return (np.asarray(state.data.qpos, np.float64),
          np.asarray(state.data.qvel, np.float64))


@functools.lru_cache(maxsize=None)
def _set_state(task, resets, physics):
  """A jitted (states, qpos, qvel) -> the states at (qpos, qvel), forward-run,
  their observations recomputed."""
  import jax  # pylint: disable=import-outside-toplevel
  from mujoco import mjx  # pylint: disable=import-outside-toplevel
  env, _, _ = our_env(task, resets, physics)

  def one(state, qpos, qvel):
    data = mjx.forward(env.mjx_model, state.data.replace(qpos=qpos, qvel=qvel))
    return state.replace(data=data, obs=env._get_obs(data, state.info))  # pylint: disable=protected-access

  return jax.jit(jax.vmap(one))


def our_rollout(task, qpos, qvel, act, steps, physics="dm_control"):
  """From the given states, ``act(t, obs batch) -> actions`` on ours: the
  qpos (R, T + 1, nq) and rewards (R, T)."""
  import jax  # pylint: disable=import-outside-toplevel
  import jax.numpy as jnp  # pylint: disable=import-outside-toplevel
  _, reset, step = our_env(task, len(qpos), physics)
  state = _set_state(task, len(qpos), physics)(
      reset(jax.random.PRNGKey(0)), jnp.asarray(qpos, jnp.float32),
      jnp.asarray(qvel, jnp.float32))
  positions, rewards = [np.asarray(state.data.qpos)], []
  for t in range(steps):
    action = act(t, np.asarray(state.obs))
    state = step(state, jnp.asarray(action, jnp.float32))
    positions.append(np.asarray(state.data.qpos))
    rewards.append(np.asarray(state.reward))
  return np.stack(positions, axis=1), np.stack(rewards, axis=1)


def _gap(a, b, steps):
  """Median over resets of max_j |a - b| at each step count (qpos (R, T, nq))."""
  return {int(t): float(np.median(np.abs(a[:, t] - b[:, t]).max(axis=1)))
          for t in steps if t < a.shape[1]}


def replay_table(tasks, venv, resets, seed, steps, ours_physics,
                 report=(1, 10, 50, 200)):
  rows = []
  for task in tasks:
    qpos, qvel = reset_states(task, resets, seed)
    env, _, _ = our_env(task, resets)
    actions = np.random.default_rng(seed).uniform(
        -1.0, 1.0, (resets, steps, env.action_size))
    ours_q, ours_r = our_rollout(task, qpos, qvel, lambda t, _: actions[:, t],
                                 steps, ours_physics)
    with tempfile.TemporaryDirectory() as tmp:
      states = os.path.join(tmp, "states.npz")
      np.savez(states, qpos=qpos, qvel=qvel, actions=actions)
      sides = {physics: run_native(venv, "replay", task, states, "OUT",
                                   "--physics", physics)
               for physics in PHYSICS_OPTIONS}
    for physics, native in sides.items():
      rows.append({"task": task, "ours_physics": ours_physics,
                   "native_physics": physics, "resets": resets,
                   "qpos_gap": _gap(ours_q, native["qpos"], report),
                   "reward_ours": float(ours_r.mean()),
                   "reward_native": float(native["rewards"].mean())})
    rows.append({"task": task, "ours_physics": "-",
                 "native_physics": "dm_control vs playground", "resets": resets,
                 "qpos_gap": _gap(sides["playground"]["qpos"],
                                  sides["dm_control"]["qpos"], report),
                 "reward_ours": float("nan"),
                 "reward_native": float("nan")})
  return rows


def print_replay(rows):
  steps = list(rows[0]["qpos_gap"])
  print("| task | ours | dm_control | " + " | ".join(
      f"max abs qpos gap @{t}" for t in steps) + " | reward/step ours | "
        "reward/step dm_control |")
  print("|---" * (5 + len(steps)) + "|")
  for r in rows:
    print(f"| {r['task']} | {r['ours_physics']} | {r['native_physics']} | "
          + " | ".join(f"{r['qpos_gap'][t]:.3g}" for t in steps)
          + f" | {r['reward_ours']:.3f} | {r['reward_native']:.3f} |")


def transfer_table(task, workdir, venv, resets, seed, seed_index, step,
                   ours_physics, episode=1000):
  qpos, qvel = reset_states(task, resets, seed)
  rows = []
  with tempfile.TemporaryDirectory() as tmp:
    weights = os.path.join(tmp, "policy.npz")
    step = policy_export.save_actor(workdir, weights, seed_index, step)
    act = policy_export.numpy_policy(weights)
    _, ours = our_rollout(task, qpos, qvel, lambda t, obs: act(obs), episode,
                          ours_physics)
    states = os.path.join(tmp, "states.npz")
    np.savez(states, qpos=qpos, qvel=qvel)
    native = {physics: run_native(venv, "transfer", task, weights, states,
                                  "OUT", "--steps", str(episode),
                                  "--physics", physics)["returns"]
              for physics in PHYSICS_OPTIONS}
  returns = {"ours": ours.sum(axis=1), **native}
  for side, values in returns.items():
    rows.append({"task": task, "workdir": workdir, "seed_index": seed_index,
                 "step": step, "side": side, "ours_physics": ours_physics,
                 "resets": resets,
                 "mean": float(np.mean(values)), "std": float(np.std(values)),
                 "returns": [round(float(v), 1) for v in values]})
  return rows


def print_transfer(rows):
  print("| run | seed index | step | side | return, mean ± std | per reset |")
  print("|---|---|---|---|---|---|")
  names = {"ours": "ours (MJX)", "dm_control": "dm_control",
           "playground": "dm_control, Playground's solver options"}
  for r in rows:
    print(f"| {r['workdir']} | {r['seed_index']} | {r['step']} | "
          f"{names[r['side']]} | {r['mean']:.1f} ± {r['std']:.1f} | "
          f"{', '.join(f'{v:.0f}' for v in r['returns'])} |")


def main(argv=None):
  parser = argparse.ArgumentParser(
      description=__doc__.splitlines()[0],
      formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
  sub = parser.add_subparsers(dest="command", required=True)
  rp = sub.add_parser("replay")
  rp.add_argument("--tasks", default=",".join(TASKS))
  rp.add_argument("--steps", type=int, default=200,
                  help="random-action steps per reset")
  tr = sub.add_parser("transfer")
  tr.add_argument("--task", required=True, choices=TASKS)
  tr.add_argument("--workdir", required=True)
  tr.add_argument("--seed_index", type=int, default=0)
  tr.add_argument("--step", type=int, default=None,
                  help="checkpoint step (default: the last)")
  for p in (rp, tr):
    p.add_argument("--ours_physics", choices=PHYSICS_OPTIONS,
                   default="dm_control",
                   help="our task's physics_options")
    p.add_argument("--venv", default=DEFAULT_VENV)
    p.add_argument("--resets", type=int, default=10)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default=None, help="JSON file for the rows")
  args = parser.parse_args(argv)
  if args.command == "replay":
    tasks = [t for t in args.tasks.split(",") if t]
    unknown = sorted(set(tasks) - set(TASKS))
    if unknown:
      parser.error(f"--tasks: {unknown} not in {list(TASKS)}")
    rows = replay_table(tasks, args.venv, args.resets, args.seed, args.steps,
                        args.ours_physics)
    print_replay(rows)
  else:
    rows = transfer_table(args.task, args.workdir, args.venv, args.resets,
                          args.seed, args.seed_index, args.step,
                          args.ours_physics)
    print_transfer(rows)
  if args.out:
    with open(args.out, "w") as f:
      json.dump(rows, f, indent=1)


if __name__ == "__main__":
  main()

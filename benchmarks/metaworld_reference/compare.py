"""Our MJX Meta-world tasks against native Meta-world: the three tables.

Runs in the project's environment; the native side runs in the reference
venv (``setup.sh``) through ``native.py``, called as a subprocess.

  python benchmarks/metaworld_reference/compare.py replay  [--tasks ...]
      (a) open-loop replay of recorded native trajectories (``record`` them
      first, or use the recordings shipped in tests/data/metaworld_native).
  python benchmarks/metaworld_reference/compare.py experts [--tasks ...]
      (b) Meta-world's v3 experts closed-loop on 50 matched resets, goal
      visible: return and success on each side, and the mean reward per
      step in spans of the episode (where the returns part).
      --native_multiccd: the native side with MuJoCo's multi-point convex
      collisions (one contact point between two flat cylinder faces is
      what rolls the native hammer in its grasp).
  python benchmarks/metaworld_reference/compare.py speed [--tasks ...]
      Env steps/s: ours (``mrn_jax.envs.speed``, 4 and 64
      envs, jitted scan of random actions) and native (one core, process
      CPU time), measured one after the other; run it on an idle machine.
  python benchmarks/metaworld_reference/compare.py settle [--tasks ...]
      The hand after the reset, under zero hand actions: the tcp's offset
      from the mocap (mm) at steps 0 to 40 on each side.
  python benchmarks/metaworld_reference/compare.py reach
      The arm's reach: the tcp after the mocap walks out to 875 points,
      contacts off, ours (with and without the reach) against native.
  python benchmarks/metaworld_reference/compare.py transfer --task T --workdir RUN
      (c) the deterministic SAC policy of a run's last checkpoint on 50
      matched resets, goal hidden, on ours and on native.
  python benchmarks/metaworld_reference/compare.py sensitivity --task T --workdir RUN
      The same policy on small changes of each side (native: a longer hand
      reset, the weld's time constant 10% off; ours: the weld's 10% off, or
      with --ours hand=free the connect's):
      success, and the share of resets with the same outcome as native.

Each command prints a markdown table and writes it as JSON (``--out``).
"""

from __future__ import annotations

import argparse
import ast
import functools
import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import framing  # noqa: E402  pylint: disable=wrong-import-position
import policy_export  # noqa: E402  pylint: disable=wrong-import-position

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
NATIVE = os.path.join(HERE, "native.py")
DEFAULT_VENV = os.path.join(ROOT, ".venv-metaworld")
RECORDINGS = os.path.join(ROOT, "tests", "data", "metaworld_native")
TASKS = ("button-press", "window-open", "door-open", "drawer-open",
         "sweep-into", "hammer")
EPISODE = 500
# experts: the spans of steps (start, end) whose mean reward the table compares.
PROFILE_EDGES = (0, 50, 100, 200, 300, 500)
PROFILE_SPANS = tuple(zip(PROFILE_EDGES[:-1], PROFILE_EDGES[1:]))


def native_python(venv: str) -> str:
  python = os.path.join(venv, "bin", "python")
  if not os.path.exists(python):
    sys.exit(f"no reference venv at {venv}: run "
             f"bash benchmarks/metaworld_reference/setup.sh {venv}")
  return python


def run_native(venv, *args):
  subprocess.run([native_python(venv), NATIVE, *args], check=True)


# Fields of our tasks' config that every table's "ours" side takes
# (``--ours FIELD=VALUE``, e.g. ``--ours hand=arm``).
OUR_OVERRIDES: tuple = ()


def parse_override(text: str):
  """``FIELD=VALUE`` -> (field, value); VALUE a Python literal or a string."""
  field, sep, value = text.partition("=")
  if not sep or not field:
    raise argparse.ArgumentTypeError(f"expected FIELD=VALUE, got {text!r}")
  try:
    return field, ast.literal_eval(value)
  except (ValueError, SyntaxError):
    return field, value


# ----- (a) open-loop replay ------------------------------------------------
def replay_table(tasks, recordings, steps=(10, 50, 200)):
  from mrn_jax.envs.metaworld import fidelity  # pylint: disable=import-outside-toplevel
  rows = []
  for task in tasks:
    rec = np.load(os.path.join(recordings, f"{task}.npz"))
    for kind in fidelity.ACTION_KINDS:
      ours = fidelity.replay(task, rec["task_vectors"], rec[f"{kind}_actions"],
                             OUR_OVERRIDES)
      err = fidelity.errors(task, rec[f"{kind}_frames"], ours["frames"], steps)
      native_return = rec[f"{kind}_reward"].sum(axis=1)
      our_return = ours["reward"].sum(axis=1)
      row = {"task": task, "actions": kind, "resets": len(rec["task_vectors"]),
             "native_return": float(np.median(native_return)),
             "our_return": float(np.median(our_return))}
      for t, e in err.items():
        for name, v in e.items():
          row[f"{name}@{t}"] = float(np.median(v))
          row[f"{name}@{t}_max"] = float(np.max(v))
      rows.append(row)
  return rows


def print_replay(rows):
  cols = [c for c in rows[0] if "@" in c and not c.endswith("_max")]
  print("| task | actions | " + " | ".join(cols) +
        " | return native | return ours |")
  print("|" + "---|" * (len(cols) + 4))
  for r in rows:
    print(f"| {r['task']} | {r['actions']} | " +
          " | ".join(f"{100 * r[c]:.2f} cm" if not c.startswith("gripper")
                     else f"{r[c]:.3f}" for c in cols) +
          f" | {r['native_return']:.0f} | {r['our_return']:.0f} |")


# ----- (b) closed-loop experts ---------------------------------------------
@functools.lru_cache(maxsize=None)
def _our_env(task, goal_observable, overrides=()):
  """Our task and its jitted batched reset and step, built once per process
  (the transfer table evaluates several seeds of a run on one task);
  ``overrides``: ((field, value), ...) of the task's config."""
  import jax  # pylint: disable=import-outside-toplevel
  from mrn_jax.envs.metaworld import TASKS as ENVS, base  # pylint: disable=import-outside-toplevel
  config = base.default_config()
  config.goal_observable = goal_observable
  for field, value in OUR_OVERRIDES + tuple(overrides):
    config[field] = value
  env = ENVS[task](config)
  return env, jax.jit(jax.vmap(env.reset_to_task)), jax.jit(jax.vmap(env.step))


def matched_vectors(task, count, seed):
  """Task vectors by the task's rule, drawn with our env's sampler."""
  import jax  # pylint: disable=import-outside-toplevel
  env, _, _ = _our_env(task, True)
  keys = jax.random.split(jax.random.PRNGKey(seed), count)
  return np.asarray(jax.vmap(env.sample_task_vector)(keys), np.float64)


def our_closed_loop(task, vectors, act, goal_observable, steps=EPISODE,
                    overrides=(), per_step=False):
  """Return and success of ``act(obs batch) -> actions`` on our task
  (``per_step``: each reset's rewards (R, steps) instead of its return, and
  its frames obs[:18] (R, steps + 1, 18) as a third result)."""
  import jax  # pylint: disable=import-outside-toplevel
  import jax.numpy as jnp  # pylint: disable=import-outside-toplevel
  _, reset, step = _our_env(task, goal_observable, overrides)
  state = reset(jax.random.split(jax.random.PRNGKey(0), len(vectors)),
                jnp.asarray(vectors, jnp.float32))
  rewards = np.zeros((steps, len(vectors)))
  success = np.zeros(len(vectors))
  frames = [np.asarray(state.obs)[:, :18]]
  for t in range(steps):
    action = act(np.asarray(state.obs))
    state = step(state, jnp.asarray(action, jnp.float32))
    rewards[t] = np.asarray(state.reward)
    success = np.maximum(success, np.asarray(state.metrics["success"]))
    if per_step:
      frames.append(np.asarray(state.obs)[:, :18])
  if per_step:
    return rewards.T, success, np.stack(frames, axis=1)
  return rewards.sum(axis=0), success


class ExpertPipe:
  """Meta-world's expert in the reference venv, one batch of obs per call."""

  def __init__(self, venv, task):
    self.proc = subprocess.Popen([native_python(venv), NATIVE, "serve", task],
                                 stdin=subprocess.PIPE, stdout=subprocess.PIPE)

  def __call__(self, obs):
    framing.write_array(self.proc.stdin, np.asarray(obs, np.float64))
    return framing.read_array(self.proc.stdout)

  def close(self):
    self.proc.stdin.close()
    self.proc.wait()


def experts_table(tasks, venv, resets, seed, trace=None, native_flags=()):
  """``trace``: a path prefix; writes ``<trace>.<task>.npz`` with both
  sides' rewards and frames (obs[:18]) of every step of every reset;
  ``native_flags``: extra options of ``native.py expert``."""
  rows = []
  for task in tasks:
    vectors = matched_vectors(task, resets, seed)
    with tempfile.TemporaryDirectory() as tmp:
      np.save(os.path.join(tmp, "v.npy"), vectors)
      run_native(venv, "expert", task, os.path.join(tmp, "native.npz"),
                 "--vectors", os.path.join(tmp, "v.npy"), *native_flags)
      native = np.load(os.path.join(tmp, "native.npz"))
      native = {k: native[k] for k in native.files}
    pipe = ExpertPipe(venv, task)
    try:
      rewards, success, frames = our_closed_loop(task, vectors, pipe, True,
                                                 per_step=True)
    finally:
      pipe.close()
    if trace:
      np.savez_compressed(f"{trace}.{task}.npz", task_vectors=vectors,
                          native_rewards=native["rewards"],
                          native_frames=native["frames"],
                          our_rewards=rewards, our_frames=frames)
    row = {"task": task, "resets": resets,
           "native_return": float(np.median(native["rewards"].sum(axis=1))),
           "our_return": float(np.median(rewards.sum(axis=1))),
           "native_success": float(native["success"].mean()),
           "our_success": float(success.mean())}
    for lo, hi in PROFILE_SPANS:
      row[f"native_reward@{lo}-{hi}"] = float(
          np.median(native["rewards"][:, lo:hi].mean(axis=1)))
      row[f"our_reward@{lo}-{hi}"] = float(
          np.median(rewards[:, lo:hi].mean(axis=1)))
    rows.append(row)
  return rows


def print_experts(rows):
  print("| task | return native (median) | return ours | ratio | success native"
        " | success ours |")
  print("|---|---|---|---|---|---|")
  for r in rows:
    print(f"| {r['task']} | {r['native_return']:.0f} | {r['our_return']:.0f} | "
          f"{r['our_return'] / max(r['native_return'], 1e-9):.2f} | "
          f"{r['native_success']:.2f} | {r['our_success']:.2f} |")
  spans = [f"{lo}-{hi}" for lo, hi in PROFILE_SPANS]
  print("\nWhere the returns part: the median over the resets of the mean "
        "reward per step in each span of steps, native / ours.\n")
  print("| task | " + " | ".join(f"steps {s}" for s in spans) + " |")
  print("|---|" + "---|" * len(spans))
  for r in rows:
    print(f"| {r['task']} | " + " | ".join(
        f"{r[f'native_reward@{s}']:.2f} / {r[f'our_reward@{s}']:.2f}"
        for s in spans) + " |")


# ----- speed ------------------------------------------------------------------
def speed_table(tasks, venv, sizes=(4, 64)):
  from mrn_jax.envs import speed  # pylint: disable=import-outside-toplevel
  rows = []
  for task in tasks:
    out = subprocess.run([native_python(venv), NATIVE, "speed", task],
                         check=True, capture_output=True, text=True)
    row = {"task": task, "native_steps_per_s": float(out.stdout.split()[-1])}
    for n in sizes:
      ours = speed.steps_per_second(task, n)
      row[f"ours_{n}_steps_per_s"] = ours["env_steps_per_s"]
      row[f"ours_{n}_compile_s"] = ours["compile_s"]
    rows.append(row)
  return rows


def print_speed(rows):
  sizes = [k.split("_")[1] for k in rows[0] if k.endswith("_steps_per_s")
           and k.startswith("ours_")]
  print("| task | native (1 core) | " + " | ".join(
      f"ours, {n} envs | / native" for n in sizes) + " |")
  print("|" + "---|" * (2 + 2 * len(sizes)))
  for r in rows:
    cells = []
    for n in sizes:
      v = r[f"ours_{n}_steps_per_s"]
      cells += [f"{v:.0f}", f"{v / r['native_steps_per_s']:.2f}"]
    print(f"| {r['task']} | {r['native_steps_per_s']:.0f} | " +
          " | ".join(cells) + " |")


# ----- the hand after the reset ---------------------------------------------
SETTLE_STEPS = (0, 5, 10, 20, 40)


def settle_table(tasks, venv):
  import jax  # pylint: disable=import-outside-toplevel
  import jax.numpy as jnp  # pylint: disable=import-outside-toplevel
  rows = []
  for task in tasks:
    with tempfile.TemporaryDirectory() as tmp:
      path = os.path.join(tmp, "settle.npz")
      run_native(venv, "settle", task, path, "--steps", str(SETTLE_STEPS[-1]))
      native = np.load(path)["offsets"]
    _, reset, step = _our_env(task, True)  # a batch of one reset
    state = reset(jax.random.split(jax.random.PRNGKey(0), 1),
                  jnp.asarray(matched_vectors(task, 1, 0), jnp.float32))
    still = jnp.array([[0.0, 0.0, 0.0, -1.0]])
    ours = [np.asarray(state.obs[0, :3] - state.data.mocap_pos[0, 0])]
    for _ in range(SETTLE_STEPS[-1]):
      state = step(state, still)
      ours.append(np.asarray(state.obs[0, :3] - state.data.mocap_pos[0, 0]))
    rows.append({"task": task, "native_mm": (native * 1000).tolist(),
                 "ours_mm": (np.asarray(ours) * 1000).tolist()})
  return rows


def print_settle(rows):
  print("| task | side | " + " | ".join(f"step {t} (x, y, z mm)"
                                        for t in SETTLE_STEPS) + " |")
  print("|" + "---|" * (2 + len(SETTLE_STEPS)))
  for r in rows:
    for side in ("native", "ours"):
      cells = [", ".join(f"{v:.1f}" for v in r[f"{side}_mm"][t])
               for t in SETTLE_STEPS]
      print(f"| {r['task']} | {side} | " + " | ".join(cells) + " |")


# ----- the arm's reach ------------------------------------------------------
def reach_table(venv):
  """Our tcp against the native one under the same mocap walks (contacts
  off), with and without the arm's reach; errors in cm, over every point
  and over those where the native arm holds its tcp 5 mm or more off the
  mocap's free path (4 mm below it)."""
  from mrn_jax.envs.metaworld import fidelity, scene  # pylint: disable=import-outside-toplevel
  with tempfile.TemporaryDirectory() as tmp:
    path = os.path.join(tmp, "reach.npz")
    run_native(venv, "reach", path, "--steps", str(fidelity.REACH_WALK_STEPS))
    native = np.load(path)
    points, native_tcp = native["points"], native["tcp"]
  free = points + np.array([0.0, 0.0, -0.004])
  binds = np.linalg.norm(native_tcp - free, axis=1) > 0.005
  rows = []
  for name, timeconst in (("no reach", None),
                          ("reach", scene.ARM_REACH_TIMECONST)):
    model = fidelity.reach_scene(timeconst)
    ours = np.array([fidelity.tcp_after_mocap_walk(model, p) for p in points])
    err = np.linalg.norm(ours - native_tcp, axis=1) * 100
    for where, sel in (("all", np.ones_like(binds)), ("where it binds", binds)):
      rows.append({"model": name, "points": where, "count": int(sel.sum()),
                   "median_cm": float(np.median(err[sel])),
                   "p95_cm": float(np.percentile(err[sel], 95)),
                   "max_cm": float(err[sel].max())})
  return rows


def print_reach(rows):
  print("| ours | points | count | tcp error median | p95 | max |")
  print("|---|---|---|---|---|---|")
  for r in rows:
    print(f"| {r['model']} | {r['points']} | {r['count']} | "
          f"{r['median_cm']:.2f} cm | {r['p95_cm']:.2f} cm | "
          f"{r['max_cm']:.2f} cm |")


# ----- (c) transfer of a learned policy -------------------------------------
def transfer_row(task, weights, vectors, venv):
  """One exported actor (``policy_export.save_actor``) on both sides."""
  with tempfile.TemporaryDirectory() as tmp:
    np.save(os.path.join(tmp, "v.npy"), vectors)
    run_native(venv, "transfer", task, weights, os.path.join(tmp, "native.npz"),
               "--vectors", os.path.join(tmp, "v.npy"))
    native = np.load(os.path.join(tmp, "native.npz"))
    returns, success = our_closed_loop(task, vectors,
                                       policy_export.numpy_policy(weights),
                                       False)
  return {"task": task, "resets": len(vectors),
          "our_success": float(success.mean()),
          "native_success": float(native["success"].mean()),
          "our_return": float(np.mean(returns)),
          "native_return": float(np.mean(native["returns"]))}


def transfer_table(task, workdirs, venv, resets, seed, seed_index=0,
                   step=None):
  vectors = matched_vectors(task, resets, seed)
  rows = []
  for workdir in workdirs:
    with tempfile.TemporaryDirectory() as tmp:
      weights = os.path.join(tmp, "policy.npz")
      step = policy_export.save_actor(workdir, weights, seed_index, step)
      row = transfer_row(task, weights, vectors, venv)
    rows.append({"workdir": workdir, "seed_index": seed_index, "step": step,
                 **row})
  return rows


def weights_table(task, paths, venv, resets, seed):
  """Exported actors (``policy_export.py``): a policy checked on a model
  changed since it was trained, whose checkpoints no longer restore."""
  vectors = matched_vectors(task, resets, seed)
  return [{"workdir": path, "seed_index": 0, "step": -1,
           **transfer_row(task, path, vectors, venv)} for path in paths]


def print_transfer(rows):
  print("| task | run | step | success ours | success native | ratio |"
        " return ours | return native |")
  print("|---|---|---|---|---|---|---|---|")
  for r in rows:
    ratio = r["native_success"] / r["our_success"] if r["our_success"] else float("nan")
    print(f"| {r['task']} | {os.path.basename(r['workdir'].rstrip('/'))}"
          f"[{r['seed_index']}] | {r['step']} | {r['our_success']:.2f} | "
          f"{r['native_success']:.2f} | {ratio:.2f} | {r['our_return']:.0f} | "
          f"{r['native_return']:.0f} |")


# ----- how much a policy's success moves under small changes ----------------
# Each side's variants: the task as it is, then changes well inside what the
# harness measures between the two models (mm-level hand motion): native with
# a longer hand reset (the arm nearer rest, as ours starts) or its weld's time
# constant 10% off; ours with its connect's time constant 10% off.
NATIVE_VARIANTS = (("native", ()),
                   ("native, hand reset 100 iterations", ("--reset_steps", "100")),
                   ("native, weld 0.018 s", ("--weld_timeconst", "0.018")),
                   ("native, weld 0.022 s", ("--weld_timeconst", "0.022")))
# Ours: the time constant that ties the hand to its mocap, 10% off either
# way; on the arm its weld (the original's 0.02 s, as native's variants), on
# the free hand its connect (0.0275 s).
OUR_VARIANTS = {
    "arm": (("ours", ()),
            ("ours, weld 0.018 s", (("arm_weld_timeconst", 0.018),)),
            ("ours, weld 0.022 s", (("arm_weld_timeconst", 0.022),))),
    "free": (("ours", ()),
             ("ours, connect 0.025 s", (("hand_weld_timeconst", 0.025),)),
             ("ours, connect 0.030 s", (("hand_weld_timeconst", 0.030),))),
}


def our_variants():
  """The variants of ours for the hand that ``--ours`` selects."""
  from mrn_jax.envs.metaworld import base  # pylint: disable=import-outside-toplevel
  hand = dict(OUR_OVERRIDES).get("hand", base.default_config().hand)
  return OUR_VARIANTS[hand]


def sensitivity_rows(task, weights, vectors, venv):
  """Success and mean return of an exported actor on each variant of each
  side, the share of resets whose outcome (success or not) equals the
  unchanged native task's, and the median over resets of |return − the
  unchanged native task's return| (how far a small change moves a reset's
  return, to set beside ours against native)."""
  outcomes, returns = {}, {}
  with tempfile.TemporaryDirectory() as tmp:
    np.save(os.path.join(tmp, "v.npy"), vectors)
    for name, flags in NATIVE_VARIANTS:
      out = os.path.join(tmp, "native.npz")
      run_native(venv, "transfer", task, weights, out, "--vectors",
                 os.path.join(tmp, "v.npy"), *flags)
      outcomes[name] = np.load(out)["success"] > 0
      returns[name] = np.load(out)["returns"]
  act = policy_export.numpy_policy(weights)
  for name, overrides in our_variants():
    returns[name], success = our_closed_loop(task, vectors, act, False,
                                             overrides=overrides)
    outcomes[name] = success > 0
  base, base_return = outcomes["native"], returns["native"]
  return [{"task": task, "variant": name, "success": float(o.mean()),
           "same_as_native": float((o == base).mean()),
           "return": float(returns[name].mean()),
           "return_gap": float(np.median(np.abs(returns[name] -
                                                base_return)))}
          for name, o in outcomes.items()]


def sensitivity_table(task, workdir, venv, resets, seed, seed_index, step=None):
  """:func:`sensitivity_rows` of one seed of a run."""
  vectors = matched_vectors(task, resets, seed)
  with tempfile.TemporaryDirectory() as tmp:
    weights = os.path.join(tmp, "policy.npz")
    step = policy_export.save_actor(workdir, weights, seed_index, step)
    rows = sensitivity_rows(task, weights, vectors, venv)
  return [{"workdir": workdir, "seed_index": seed_index, "step": step, **r}
          for r in rows]


def weights_sensitivity_table(task, paths, venv, resets, seed):
  """:func:`sensitivity_rows` of exported actors (as :func:`weights_table`)."""
  vectors = matched_vectors(task, resets, seed)
  return [{"workdir": path, "seed_index": 0, "step": -1, **r}
          for path in paths for r in sensitivity_rows(task, path, vectors, venv)]


def print_sensitivity(rows):
  print("| run | step | variant | success | same outcome as native | mean "
        "return | median |return - native's| per reset |")
  print("|---|---|---|---|---|---|---|")
  for r in rows:
    print(f"| {os.path.basename(r['workdir'].rstrip('/'))}[{r['seed_index']}]"
          f" | {r['step']} | {r['variant']} | {r['success']:.2f} | "
          f"{r['same_as_native']:.2f} | {r['return']:.0f} | "
          f"{r['return_gap']:.0f} |")


def main(argv=None):
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("command",
                      choices=("replay", "experts", "speed", "settle",
                               "reach", "transfer", "sensitivity"))
  parser.add_argument("--tasks", nargs="+", default=list(TASKS))
  parser.add_argument("--task", help="transfer: the task of the runs")
  parser.add_argument("--workdir", nargs="+", default=[],
                      help="transfer: run directories (vmapped seeds: "
                      "--seed_index picks one)")
  parser.add_argument("--weights", nargs="+", default=[],
                      help="transfer, sensitivity: actors exported by "
                      "policy_export.py (instead of --workdir)")
  parser.add_argument("--seed_index", type=int, default=None,
                      help="transfer: one seed of a vmapped run (default: all)")
  parser.add_argument("--step", type=int, default=None,
                      help="transfer: the checkpoint's step (default: last)")
  parser.add_argument("--recordings", default=RECORDINGS)
  parser.add_argument("--venv", default=DEFAULT_VENV)
  parser.add_argument("--resets", type=int, default=50)
  parser.add_argument("--seed", type=int, default=1)
  parser.add_argument("--out", help="write the rows as JSON here")
  parser.add_argument("--trace", metavar="PREFIX",
                      help="experts: write every step of both sides to "
                      "PREFIX.<task>.npz")
  parser.add_argument("--native_multiccd", action="store_true",
                      help="experts: MuJoCo's multi-point convex collisions "
                      "on the native side (native.py expert --multiccd)")
  parser.add_argument("--ours", type=parse_override, action="append",
                      default=[], metavar="FIELD=VALUE",
                      help="a field of our tasks' config, for every table "
                      "(e.g. --ours hand=arm); repeatable")
  args = parser.parse_args(argv)
  global OUR_OVERRIDES  # pylint: disable=global-statement
  OUR_OVERRIDES = tuple(args.ours)
  bad = [t for t in args.tasks if t not in TASKS]
  if bad:
    parser.error(f"unknown task(s) {bad}; choose from {list(TASKS)}")
  start = time.time()
  if args.command == "replay":
    rows = replay_table(args.tasks, args.recordings)
    print_replay(rows)
  elif args.command == "experts":
    rows = experts_table(args.tasks, args.venv, args.resets, args.seed,
                         args.trace, ("--multiccd",) * args.native_multiccd)
    print_experts(rows)
  elif args.command == "speed":
    rows = speed_table(args.tasks, args.venv)
    print_speed(rows)
  elif args.command == "settle":
    rows = settle_table(args.tasks, args.venv)
    print_settle(rows)
  elif args.command == "reach":
    rows = reach_table(args.venv)
    print_reach(rows)
  elif args.weights:
    if args.task not in TASKS:
      parser.error(f"{args.command} needs --task (one of the six)")
    if args.command == "transfer":
      rows = weights_table(args.task, args.weights, args.venv, args.resets,
                           args.seed)
    else:
      rows = weights_sensitivity_table(args.task, args.weights, args.venv,
                                       args.resets, args.seed)
    (print_transfer if args.command == "transfer" else print_sensitivity)(rows)
  else:
    if args.task not in TASKS or not args.workdir:
      parser.error(f"{args.command} needs --task (one of the six) and "
                   "--workdir")
    rows = []
    for workdir in args.workdir:
      indices = ([args.seed_index] if args.seed_index is not None
                 else range(policy_export.num_seeds(workdir)))
      for i in indices:
        if args.command == "transfer":
          rows += transfer_table(args.task, [workdir], args.venv, args.resets,
                                 args.seed, i, args.step)
        else:
          rows += sensitivity_table(args.task, workdir, args.venv,
                                    args.resets, args.seed, i, args.step)
    (print_transfer if args.command == "transfer" else print_sensitivity)(rows)
  print(f"({time.time() - start:.0f} s)")
  if args.out:
    with open(args.out, "w") as f:
      json.dump(rows, f, indent=1)


if __name__ == "__main__":
  main()

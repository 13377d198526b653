"""The official MRN PyTorch scripts, learning, on real DMC and real Meta-world.

This harness runs the official ``train_SAC.py``, ``train_PEBBLE.py`` and
``train_MRN.py`` unchanged, from a checkout of the public repository
RyanLiu112/MRN whose path you pass, on real DeepMind Control (dm-control
1.0.28) and real Meta-world (metaworld 3.1.1, whose ``-v3`` tasks stand in for
the ``-v2`` names the scripts ask for). Nothing of the official code is copied
here. The official side runs in a venv of its own (mujoco 3.3.0, torch,
hydra 0.11; the project uses mujoco 4.x), made by one command::

  bash benchmarks/official_learning/setup.sh [VENV]   # default .venv-official

which installs ``requirements.txt`` and then runs the adapter tests.

Commands (any python3 runs this file; the scripts run in the venv)::

  python benchmarks/official_learning/harness.py run --official_dir PATH
      [--out runs/official] [--tasks walker_walk,button_press]
      [--methods sac,pebble,mrn] [--seeds 1,2,3] [--steps 100000]
      [--smoke] [--dry_run] [--venv .venv-official]
  python benchmarks/official_learning/harness.py collect [--out runs/official]
      [--json table.json] [--csv table.csv] [--plot_dirs DIR]
  python benchmarks/official_learning/harness.py test [--venv .venv-official]

``run`` launches the cells (task × method × seed) one after another, one
training process at a time: seed by seed (a cut budget cuts seeds before
cells), and within a seed the PEBBLE and MRN cells task by task, then SAC's.
Each run has its own directory
``OUT/<task>/<method>/seed<k>/`` (the official code's hydra work dir: its
``train.csv``, ``eval.csv``, ``tb/``, models), with the process's output in
``stdout.log`` and the harness's record in ``harness.json`` (command, start,
end, wall time, exit code). A cell whose ``harness.json`` says it finished under the same protocol is
skipped, so re-launching resumes at cell granularity; one that finished
under another (e.g. ``--steps 50000`` where 100000 is asked now) is moved to
``seed<k>.steps<n>`` and run again. The official code
cannot resume inside a run (it saves its models only at the end, and its
logger truncates ``eval.csv`` at start), so an unfinished cell's directory is
cleared and the cell runs again from step 0.

The protocol (:func:`overrides`), as hydra overrides of the official configs:
256×2 actor and critic, batch 256, the task's learning rate (walker_walk
5e-4, Meta-world 3e-4), ``--steps`` env steps (100k) with 1 env and one update
per env step, 1000 seed steps then 9000 unsupervised (state-entropy) steps,
100 oracle labels in sessions of 10 every 5000 steps (disagreement sampling,
the first session uniform), ``reward_update`` 50 (walker_walk) or 10
(Meta-world), MRN's N (``num_meta_steps``) 1000 for walker_walk and 5000 for
button-press, evaluation every 10k steps with 10 episodes. SAC (true reward,
``train_SAC.py``) is plain SAC after the same 1000 seed steps, as ours
(``mrn-reproduce --suite side_by_side``); ``--sac_unsup_steps N`` gives it
its script's state-entropy phase and critic reset instead.
``num_train_steps`` is passed as ``--steps`` + 1: the official loop evaluates
at the start of an episode, so with exactly ``--steps`` it stops before the
final evaluation; one extra env step makes it evaluate at ``--steps`` and
changes nothing else.

``--smoke`` scales the schedule down (4000 steps: 1000 seed, 1000
unsupervised, a session of 10 labels every 1000 steps up to 30, N = 500 for
MRN, evaluation every 2000 steps with 2 episodes) so each script goes through
its seed, unsupervised, feedback and (MRN) bilevel steps in minutes.

``collect`` reads every run's ``eval.csv`` (the official logger's columns:
``step``, ``episode``, ``episode_reward``, ``true_episode_reward``, and for
Meta-world ``success_rate`` and ``true_episode_success``, both in percent)
into one table: task, method, seed, step, true return, success (a fraction,
Meta-world only), and each run's wall time, env steps/s over the whole run
(evaluations included) and whether it finished. It
prints it, and writes JSON (``--json``), CSV (``--csv``) and, with
``--plot_dirs``, one directory per run in this project's run format
(``config.json`` + ``metrics.csv`` with ``eval/episode_return`` and
``eval/success``), which ``experiments/plot.py`` reads, with the algorithm
named ``official_<method>``.

The adapter, ``shims/`` (put first on PYTHONPATH; the checkout is not
touched): ``dmc2gym.make`` on dm-control 1.x, ``metaworld.envs.mujoco.env_dict``
(served by ``shims/sitecustomize.py``; ``ALL_V2_ENVIRONMENTS['<task>-v2']`` is
the v3 class with old gym's API), and the part of old gym the scripts use
(``gym.Env``, ``gym.spaces.Box``, ``gym.wrappers.time_limit.TimeLimit``).
``test`` runs its tests (``tests/``) in the venv.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import re
import shutil
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(os.path.dirname(HERE))
SHIMS = os.path.join(HERE, "shims")
DEFAULT_VENV = os.path.join(REPO, ".venv-official")
DEFAULT_OUT = os.path.join(REPO, "runs", "official")

SCRIPTS = {"sac": "train_SAC.py", "pebble": "train_PEBBLE.py",
           "mrn": "train_MRN.py"}
OFFICIAL_FILES = tuple(SCRIPTS.values()) + (
    "utils.py", "logger.py", "reward_model.py", "replay_buffer.py",
    "agent/sac.py", "config/train.yaml", "config/train_PEBBLE.yaml",
    "config/train_MRN.yaml", "rlkit/envs/wrappers/normalized_box_env.py")

# Per task: the official env name, the actor/critic learning rate, the reward
# model's epochs per session and MRN's N (the paper's values).
TASKS = {
    "walker_walk": dict(env="walker_walk", lr=5e-4, reward_update=50,
                        num_meta_steps=1000, episode=1000),
    **{name.replace("-", "_"): dict(
        env=f"metaworld_{name}-v2", lr=3e-4, reward_update=reward_update,
        num_meta_steps=n, episode=500)
       for name, reward_update, n in (
           ("button-press", 10, 5000), ("window-open", 10, 5000),
           ("door-open", 10, 5000), ("drawer-open", 10, 5000),
           ("sweep-into", 10, 10_000), ("hammer", 20, 5000))},
}
ALIASES = {f"{name}{v}": name.replace("-", "_")
           for name in ("button-press", "window-open", "door-open",
                        "drawer-open", "sweep-into", "hammer")
           for v in ("", "-v2", "-v3")}

PROTOCOL = dict(steps=100_000, num_seed_steps=1000, num_unsup_steps=9000,
                num_interact=5000, reward_batch=10, max_feedback=100,
                eval_frequency=10_000, num_eval_episodes=10, hidden_dim=256,
                hidden_depth=2, batch_size=256, feed_type=1, meta_scale=1.0)
SMOKE = dict(steps=4000, num_seed_steps=1000, num_unsup_steps=1000,
             num_interact=1000, reward_batch=10, max_feedback=30,
             eval_frequency=2000, num_eval_episodes=2, meta_scale=None,
             num_meta_steps=500)


def protocol(smoke=False, steps=None, num_seed_steps=None):
  p = dict(PROTOCOL)
  if smoke:
    p.update(SMOKE)
  if steps:
    p["steps"] = steps
  if num_seed_steps is not None:
    p["num_seed_steps"] = num_seed_steps
  return p


def overrides(task, method, seed, run_dir, proto, sac_unsup_steps=None):
  """The hydra overrides of one cell, in the official scripts' keys."""
  t = TASKS[task]
  unsup = proto["num_unsup_steps"]
  if method == "sac":
    unsup = sac_unsup_steps or 0
  o = [
      f"env={t['env']}", f"seed={seed}",
      f"num_train_steps={proto['steps'] + 1}",
      f"num_seed_steps={proto['num_seed_steps']}",
      f"num_unsup_steps={unsup}",
      f"eval_frequency={proto['eval_frequency']}",
      f"num_eval_episodes={proto['num_eval_episodes']}",
      f"agent.params.batch_size={proto['batch_size']}",
      f"agent.params.actor_lr={t['lr']}", f"agent.params.critic_lr={t['lr']}",
      f"double_q_critic.params.hidden_dim={proto['hidden_dim']}",
      f"double_q_critic.params.hidden_depth={proto['hidden_depth']}",
      f"diag_gaussian_actor.params.hidden_dim={proto['hidden_dim']}",
      f"diag_gaussian_actor.params.hidden_depth={proto['hidden_depth']}",
  ]
  if method in ("pebble", "mrn"):
    o += [f"num_interact={proto['num_interact']}",
          f"max_feedback={proto['max_feedback']}",
          f"reward_batch={proto['reward_batch']}",
          f"reward_update={t['reward_update']}",
          f"feed_type={proto['feed_type']}"]
  if method == "mrn":
    n = proto.get("num_meta_steps") or t["num_meta_steps"]
    o.append(f"num_meta_steps={n}")
  o.append(f"hydra.run.dir={run_dir}")
  return o


def venv_python(venv):
  py = os.path.join(venv, "bin", "python")
  if not os.path.isfile(py):
    sys.exit(f"no venv at {venv}: make it with "
             f"`bash {os.path.relpath(os.path.join(HERE, 'setup.sh'), os.getcwd())}"
             f" {venv}`")
  return py


def child_env(official_dir=None, threads=1):
  """The scripts' environment: the shims first on PYTHONPATH, no GPU, no
  OpenGL."""
  env = dict(os.environ)
  del official_dir  # the script's own folder is first on sys.path anyway
  paths = [SHIMS]
  if env.get("PYTHONPATH"):
    paths.append(env["PYTHONPATH"])
  env["PYTHONPATH"] = os.pathsep.join(paths)
  env.setdefault("CUDA_VISIBLE_DEVICES", "")
  # The scripts never render (save_video is false). No GL backend at all: with
  # Mesa's EGL loaded (MUJOCO_GL=egl), torch's first optimizer import of
  # triton segfaults in this venv.
  env["MUJOCO_GL"] = "disable"
  env["PYTHONUNBUFFERED"] = "1"
  # torch's intra-op pool (the official code leaves it at the core count).
  # One thread per run, one run per core: on this 2-core machine with any
  # other process running, two OpenMP threads per update were 30x slower
  # than one (a 256x2 fwd+bwd+Adam at batch 256: 6-7 ms vs 210-240 ms).
  if threads:
    env["OMP_NUM_THREADS"] = env["MKL_NUM_THREADS"] = str(threads)
  return env


def check_official_dir(parser, path, files=OFFICIAL_FILES):
  """Exits via ``parser`` unless ``path`` holds the official code's
  ``files``; returns its absolute path."""
  how = ("a checkout of the official Meta-Reward-Net code, the public GitHub "
         "repository RyanLiu112/MRN: `git clone "
         "https://github.com/RyanLiu112/MRN PATH`, then pass "
         "--official_dir PATH")
  if not path:
    parser.error(f"--official_dir is required: {how}")
  missing = [f for f in files if not os.path.isfile(os.path.join(path, f))]
  if missing:
    parser.error(f"--official_dir {path!r} lacks {', '.join(missing)}; it "
                 f"must be {how}")
  return os.path.abspath(path)


def read_record(run_dir):
  try:
    with open(os.path.join(run_dir, "harness.json")) as f:
      return json.load(f)
  except (OSError, ValueError):
    return None


def write_record(run_dir, record):
  tmp = os.path.join(run_dir, "harness.json.tmp")
  with open(tmp, "w") as f:
    json.dump(record, f, indent=1)
  os.replace(tmp, os.path.join(run_dir, "harness.json"))


def run_cell(py, official_dir, task, method, seed, out, proto, args):
  run_dir = os.path.abspath(os.path.join(out, task, method, f"seed{seed}"))
  record = read_record(run_dir)
  if record and record.get("finished"):
    if record.get("protocol") == proto:
      print(f"[skip] {task} {method} seed {seed}: finished "
            f"({record['wall_s']:.0f} s)")
      return record
    # Finished under another protocol (e.g. fewer steps): kept beside the
    # new run, which starts from step 0 (the official code cannot resume).
    kept = f"{run_dir}.steps{record.get('protocol', {}).get('steps')}"
    print(f"[keep] {task} {method} seed {seed}: finished under another "
          f"protocol; {'to be ' if args.dry_run else ''}moved to {kept}")
    if not args.dry_run:
      if os.path.exists(kept):
        shutil.rmtree(kept)
      os.replace(run_dir, kept)
  cmd = [py, SCRIPTS[method]] + overrides(task, method, seed, run_dir, proto,
                                          args.sac_unsup_steps)
  if args.dry_run:
    print("cd", official_dir, "&&", "PYTHONPATH=" + SHIMS,
          f"OMP_NUM_THREADS={args.threads} MKL_NUM_THREADS={args.threads}"
          if args.threads else "", "MUJOCO_GL=disable", " ".join(cmd))
    return None
  if os.path.isdir(run_dir):  # an unfinished run: the official code restarts
    shutil.rmtree(run_dir)
  os.makedirs(run_dir)
  record = dict(task=task, method=method, seed=seed, script=SCRIPTS[method],
                official_dir=official_dir, command=cmd, protocol=proto,
                threads=args.threads,
                start=time.time(), finished=False)
  write_record(run_dir, record)
  print(f"[run] {task} {method} seed {seed} -> {run_dir}", flush=True)
  t0 = time.time()
  with open(os.path.join(run_dir, "stdout.log"), "w") as log:
    proc = subprocess.run(cmd, cwd=official_dir,
                          env=child_env(official_dir, args.threads),
                          stdout=log, stderr=subprocess.STDOUT, check=False)
  wall = time.time() - t0
  evals = read_eval(run_dir)
  last = evals[-1]["step"] if evals else None
  record.update(end=time.time(), wall_s=wall, returncode=proc.returncode,
                last_eval_step=last,
                finished=proc.returncode == 0 and last == proto["steps"])
  write_record(run_dir, record)
  print(f"[{'done' if record['finished'] else 'FAILED'}] {task} {method} "
        f"seed {seed}: rc {proc.returncode}, {wall:.0f} s, last eval at step "
        f"{last}" + ("" if record["finished"] else
                     f" (see {os.path.join(run_dir, 'stdout.log')})"),
        flush=True)
  return record


def read_eval(run_dir):
  """The official logger's eval.csv as [{step, true_return, success}]."""
  path = os.path.join(run_dir, "eval.csv")
  rows = []
  if not os.path.isfile(path):
    return rows
  with open(path) as f:
    for row in csv.DictReader(f):
      success = row.get("true_episode_success")
      rows.append(dict(step=int(float(row["step"])),
                       true_return=float(row["true_episode_reward"]),
                       success=(float(success) / 100.0
                                if success not in (None, "") else None)))
  return rows


def collect(out):
  """Every run under ``out``: ([run records], [eval rows])."""
  runs, evals = [], []
  for task in sorted(os.listdir(out)) if os.path.isdir(out) else []:
    if not os.path.isdir(os.path.join(out, task)):
      continue
    for method in sorted(os.listdir(os.path.join(out, task))):
      base = os.path.join(out, task, method)
      if not os.path.isdir(base):
        continue
      for name in sorted(os.listdir(base)):
        if not re.fullmatch(r"seed\d+", name):  # e.g. a kept seed2.steps50000
          continue
        run_dir = os.path.join(base, name)
        record = read_record(run_dir)
        if not record:
          continue
        rows = read_eval(run_dir)
        runs.append(dict(task=task, method=method, seed=record["seed"],
                         finished=bool(record.get("finished")),
                         wall_s=record.get("wall_s"),
                         steps=record.get("protocol", {}).get("steps"),
                         last_eval_step=rows[-1]["step"] if rows else None,
                         run_dir=run_dir))
        for row in rows:
          evals.append(dict(task=task, method=method, seed=record["seed"],
                            **row, run_wall_s=record.get("wall_s")))
  return runs, evals


def write_plot_dirs(runs, evals, dest):
  """One run directory per official run in this project's format."""
  for run in runs:
    d = os.path.join(dest, run["task"], run["method"], f"seed{run['seed']}")
    os.makedirs(d, exist_ok=True)
    with open(os.path.join(d, "config.json"), "w") as f:
      json.dump(dict(algo=f"official_{run['method']}", task=run["task"],
                     seed=run["seed"], source=run["run_dir"]), f, indent=1)
    with open(os.path.join(d, "metrics.csv"), "w", newline="") as f:
      w = csv.writer(f)
      w.writerow(["step", "eval/episode_return", "eval/success"])
      for e in evals:
        if (e["task"], e["method"], e["seed"]) == (run["task"], run["method"],
                                                   run["seed"]):
          w.writerow([e["step"], e["true_return"],
                      "" if e["success"] is None else e["success"]])


def cmd_run(args, parser):
  official_dir = check_official_dir(parser, args.official_dir)
  py = venv_python(args.venv) if not args.dry_run else os.path.join(
      args.venv, "bin", "python")
  proto = protocol(args.smoke, args.steps, args.num_seed_steps)
  tasks = [ALIASES.get(t, t) for t in args.tasks.split(",")]
  for t in tasks:
    if t not in TASKS:
      parser.error(f"unknown task {t!r}; tasks: {', '.join(TASKS)}")
  methods = args.methods.split(",")
  for m in methods:
    if m not in SCRIPTS:
      parser.error(f"unknown method {m!r}; methods: {', '.join(SCRIPTS)}")
  seeds = [int(s) for s in args.seeds.split(",")]
  failed = 0
  for seed, task, method in run_order(tasks, methods, seeds):
    rec = run_cell(py, official_dir, task, method, seed, args.out, proto, args)
    failed += bool(rec is not None and not rec.get("finished"))
  return 1 if failed else 0


def run_order(tasks, methods, seeds):
  """Seed by seed, so that a cut budget cuts seeds before cells; within a
  seed, the PbRL cells task by task (in the order given), then SAC's."""
  cells = [(t, m) for t in tasks for m in methods if m != "sac"]
  cells += [(t, "sac") for t in tasks if "sac" in methods]
  return [(seed, t, m) for seed in seeds for t, m in cells]


def cmd_collect(args, parser):
  del parser
  runs, evals = collect(args.out)
  if not runs:
    print(f"no runs under {args.out}")
    return 1
  print(f"{'task':<13} {'method':<7} {'seed':>4} {'step':>7} "
        f"{'true return':>11} {'success':>7} {'run wall s':>10}")
  for e in evals:
    s = "" if e["success"] is None else f"{e['success']:.2f}"
    w = "" if e["run_wall_s"] is None else f"{e['run_wall_s']:.0f}"
    print(f"{e['task']:<13} {e['method']:<7} {e['seed']:>4} {e['step']:>7} "
          f"{e['true_return']:>11.2f} {s:>7} {w:>10}")
  print(f"\n{'task':<13} {'method':<7} {'seed':>4} {'finished':>8} "
        f"{'wall s':>8} {'steps/s':>8}")
  for r in runs:
    sps = (f"{r['steps'] / r['wall_s']:.1f}"
           if r["wall_s"] and r["steps"] else "")
    w = "" if r["wall_s"] is None else f"{r['wall_s']:.0f}"
    print(f"{r['task']:<13} {r['method']:<7} {r['seed']:>4} "
          f"{'yes' if r['finished'] else 'no':>8} {w:>8} {sps:>8}")
  if args.json:
    with open(args.json, "w") as f:
      json.dump(dict(runs=runs, evals=evals), f, indent=1)
  if args.csv:
    with open(args.csv, "w", newline="") as f:
      w = csv.DictWriter(f, fieldnames=["task", "method", "seed", "step",
                                        "true_return", "success",
                                        "run_wall_s"])
      w.writeheader()
      for e in evals:
        w.writerow({k: ("" if e[k] is None else e[k]) for k in w.fieldnames})
  if args.plot_dirs:
    write_plot_dirs(runs, evals, args.plot_dirs)
  return 0


def cmd_test(args, parser):
  del parser
  py = venv_python(args.venv)
  cmd = [py, "-m", "pytest", "-q", "-p", "no:cacheprovider",
         "-c", os.path.join(HERE, "pytest.ini"), os.path.join(HERE, "tests")]
  return subprocess.run(cmd, cwd=HERE, env=child_env(), check=False).returncode


def main(argv=None):
  parser = argparse.ArgumentParser(
      description=__doc__.splitlines()[0],
      formatter_class=argparse.RawDescriptionHelpFormatter)
  sub = parser.add_subparsers(dest="command", required=True)
  r = sub.add_parser("run", help="launch the cells (resumable per cell)")
  r.add_argument("--official_dir", help="checkout of RyanLiu112/MRN")
  r.add_argument("--venv", default=DEFAULT_VENV)
  r.add_argument("--out", default=DEFAULT_OUT)
  r.add_argument("--tasks", default="walker_walk,button_press")
  r.add_argument("--methods", default="pebble,mrn,sac")
  r.add_argument("--seeds", default="1,2,3")
  r.add_argument("--steps", type=int, default=None,
                 help="env steps per run (default 100000; 4000 with --smoke)")
  r.add_argument("--smoke", action="store_true",
                 help="the scaled-down schedule (see the module docstring)")
  r.add_argument("--num_seed_steps", type=int, default=None,
                 help="random-action steps before the first update (default "
                 "1000; 5000 is sac.py:<Meta-world task>_cpu's)")
  r.add_argument("--sac_unsup_steps", type=int, default=None,
                 help="SAC's unsupervised steps (default 0: plain SAC)")
  r.add_argument("--threads", type=int, default=1,
                 help="torch threads per run (OMP_NUM_THREADS; 0: torch's "
                 "default, the core count)")
  r.add_argument("--dry_run", action="store_true",
                 help="print the commands, run nothing")
  c = sub.add_parser("collect", help="the eval CSVs as one table")
  c.add_argument("--out", default=DEFAULT_OUT)
  c.add_argument("--json")
  c.add_argument("--csv")
  c.add_argument("--plot_dirs",
                 help="also write run dirs that experiments/plot.py reads")
  t = sub.add_parser("test", help="the adapter tests, in the venv")
  t.add_argument("--venv", default=DEFAULT_VENV)
  args = parser.parse_args(argv)
  return {"run": cmd_run, "collect": cmd_collect, "test": cmd_test}[
      args.command](args, parser)


if __name__ == "__main__":
  sys.exit(main())

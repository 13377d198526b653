"""Goldens of every algorithm row: record them, and compare two recordings.

Usage::

  python benchmarks/goldens.py record --out goldens/before [--cases mrn,ppo]
  python benchmarks/goldens.py compare goldens/before goldens/after
  # a checkpoint of one code resumed by another:
  python benchmarks/goldens.py record --out goldens/resumed --stop_chunks 3
  python benchmarks/goldens.py resume --out goldens/resumed   # other code
  python benchmarks/goldens.py compare goldens/before goldens/resumed

``record`` runs, each in a fresh process of the ``mrn_jax`` this Python
imports (run it from a checkout, or a ``git worktree`` of an older commit
with ``PYTHONPATH`` pointing at it), one short run per case of
:data:`CASES` on the probe task, past its first feedback session and its
first bilevel steps, and keeps what must not change when code is moved:

* ``metrics.csv`` without its wall-clock column (``training/steps_per_s``);
* every leaf of the final checkpoint (``leaves.npz``);
* the lowered StableHLO text of every program the run compiles (train
  chunk, evaluation and, with a learned reward, the feedback session),
  without debug locations.

``record --stop_chunks N`` stops each run at its N-th chunk boundary (a
checkpoint, no programs lowered); ``resume`` finishes those runs with the
``mrn_jax`` it imports and keeps the same files (but the programs).
``compare`` says, case by case, which of these differ (programs only where
both sides have them), and exits 1 if any does. It is how a refactor shows
that results did not change, bit for bit.
Never time anything beside it: it is only for equality.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import os
import subprocess
import sys

import numpy as np

# name → (config module, flattened changes, host devices forced)
_SHORT = {"num_train_steps": 400, "eval_frequency": 200,
          "checkpoint_frequency": 200}
CASES = {
    "sac": ("sac", _SHORT, 1),
    "pebble": ("pebble", _SHORT, 1),
    "surf": ("surf", _SHORT, 1),
    "rune": ("rune", _SHORT, 1),
    "mrn": ("mrn", _SHORT, 1),
    "mrn_surf": ("mrn", {**_SHORT, "reward.surf": True}, 1),
    "ppo": ("ppo", {}, 1),
    "prefppo": ("prefppo", {}, 1),
    "sac_2seeds": ("sac", {**_SHORT, "num_seeds": 2}, 1),
    "mrn_2seeds": ("mrn", {**_SHORT, "num_seeds": 2}, 1),
    "ppo_2seeds": ("ppo", {"num_seeds": 2}, 1),
    "mrn_2devices": ("mrn", {**_SHORT, "num_seeds": 2, "num_devices": 2}, 2),
}
WALL_CLOCK = ("training/steps_per_s",)

_ONE = r"""
import json, os, sys
import jax
from experiments.configs import {module} as variant
from mrn_jax import checkpoint, train
out = {out!r}
config = variant.get_config("probe")
config.update_from_flattened_dict(json.loads({changes!r}))
config.progress_bar = False
workdir = os.path.join(out, "run")
polls = []
def stop_when():
  polls.append(None)
  return "goldens: stopped" if len(polls) == {stop_chunks} + 1 else None
try:
  train.train(config, workdir, stop_when=stop_when if {stop_chunks} else None)
except train.Stopped:
  sys.exit(0)
programs = {{}}
def lowered(trainer, ts):
  programs["train_chunk"] = trainer.train_chunk.lower(ts)
  programs["evaluate"] = trainer.evaluate.lower(
      *trainer.eval_args(ts, trainer.eval_keys(0)))
  phases = getattr(trainer, "reward_phases", getattr(trainer, "pbrl", None))
  if phases is not None and getattr(phases, "learns", True):
    programs["feedback"] = phases.feedback.lower(*phases.feedback_args(ts, 0))
def build(resolved):
  if hasattr(train, "make_trainer"):
    return train.make_trainer(resolved)
  from mrn_jax import config as config_lib
  if config_lib.algorithm(resolved).on_policy:
    from mrn_jax.ppo.trainer import PPOTrainer
    return PPOTrainer(resolved)
  return train.Trainer(resolved)
if {lower}:
  from mrn_jax import config as config_lib
  trainer = build(config_lib.resolved(config))
  lowered(trainer, trainer.init_run_state())
for name, low in programs.items():
  with open(os.path.join(out, name + ".hlo"), "w") as f:
    f.write(low.as_text())
flat = checkpoint.Checkpointer(os.path.join(workdir, "checkpoints"),
                               read_only=True).restore_flat()
import numpy as np
np.savez(os.path.join(out, "leaves.npz"), **flat)
"""


def _metrics(path: str) -> str:
  """metrics.csv without its wall-clock columns, as text."""
  with open(path, newline="") as f:
    rows = list(csv.reader(f))
  keep = [i for i, name in enumerate(rows[0]) if name not in WALL_CLOCK]
  out = io.StringIO()
  csv.writer(out).writerows([[r[i] for i in keep if i < len(r)]
                             for r in rows])
  return out.getvalue()


def record(out: str, cases: list[str], stop_chunks: int = 0,
           resume: bool = False) -> None:
  for name in cases:
    module, changes, devices = CASES[name]
    case_dir = os.path.abspath(os.path.join(out, name))
    os.makedirs(case_dir, exist_ok=resume)
    env = dict(os.environ)
    if devices > 1:
      env["XLA_FLAGS"] = (env.get("XLA_FLAGS", "") +
                          f" --xla_force_host_platform_device_count={devices}")
    print(f"{name}: {module}.py:probe {changes}", flush=True)
    code = _ONE.format(module=module, out=case_dir,
                       changes=json.dumps(changes), stop_chunks=stop_chunks,
                       lower=not (stop_chunks or resume))
    subprocess.run([sys.executable, "-c", code], env=env, check=True,
                   stdout=subprocess.DEVNULL)
    if stop_chunks:
      continue
    with open(os.path.join(case_dir, "metrics.txt"), "w") as f:
      f.write(_metrics(os.path.join(case_dir, "run", "metrics.csv")))


def _differences(a: str, b: str) -> list[str]:
  out = []
  programs = [sorted(n for n in os.listdir(d) if n.endswith(".hlo"))
              for d in (a, b)]
  if all(programs) and programs[0] != programs[1]:
    out.append("different programs")
  names = ["metrics.txt"] + [n for n in programs[0] if n in programs[1]]
  for name in names:
    path = os.path.join(b, name)
    with open(os.path.join(a, name)) as f, open(path) as g:
      if f.read() != g.read():
        out.append(name)
  left = np.load(os.path.join(a, "leaves.npz"))
  right = np.load(os.path.join(b, "leaves.npz"))
  if sorted(left.files) != sorted(right.files):
    out.append("different checkpoint leaves")
  else:
    out += [f"leaf {k}" for k in left.files
            if not np.array_equal(left[k], right[k], equal_nan=True)]
  return out


def compare(a: str, b: str) -> int:
  bad = 0
  for name in sorted(os.listdir(a)):
    if not os.path.isdir(os.path.join(b, name)):
      print(f"{name}: missing in {b}")
      bad += 1
      continue
    missing = [d for d in (a, b)
               if not os.path.exists(os.path.join(d, name, "leaves.npz"))]
    if missing:
      print(f"{name}: not recorded (yet) in {', '.join(missing)}")
      bad += 1
      continue
    diffs = _differences(os.path.join(a, name), os.path.join(b, name))
    print(f"{name}: " + ("identical" if not diffs else
                         "DIFFERS: " + ", ".join(diffs[:8])))
    bad += bool(diffs)
  return 1 if bad else 0


def main() -> None:
  parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
  sub = parser.add_subparsers(dest="command", required=True)
  rec = sub.add_parser("record")
  rec.add_argument("--out", required=True)
  rec.add_argument("--cases", default=",".join(CASES))
  rec.add_argument("--stop_chunks", type=int, default=0,
                   help="stop each run at this chunk boundary (0: run on)")
  res = sub.add_parser("resume")
  res.add_argument("--out", required=True)
  cmp_ = sub.add_parser("compare")
  cmp_.add_argument("a")
  cmp_.add_argument("b")
  args = parser.parse_args()
  if args.command == "record":
    cases = args.cases.split(",")
    unknown = [c for c in cases if c not in CASES]
    if unknown:
      parser.error(f"unknown case(s) {unknown}; valid: {', '.join(CASES)}")
    record(args.out, cases, args.stop_chunks)
  elif args.command == "resume":
    record(args.out, sorted(os.listdir(args.out)), resume=True)
  else:
    sys.exit(compare(args.a, args.b))


if __name__ == "__main__":
  main()

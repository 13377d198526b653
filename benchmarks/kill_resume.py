"""Kill -9 a training run at random moments, resume it, compare it with an
uninterrupted run: the final checkpoint leaf by leaf, metrics.csv row by row
(all columns but the timing ones).

Each kill waits for a new metrics row of the current launch (so every launch
makes progress), then a random 0-1.2 chunk intervals, so kills land inside
chunks, evaluations, feedback sessions and checkpoint saves alike.

  python benchmarks/kill_resume.py --kills 10 --out runs/kill_resume \
      --config experiments/configs/mrn.py:tiny

Prints one line per kill and a verdict, writes ``<out>/result.json``; exits 1
when the runs differ.
"""

import argparse
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from mrn_jax import checkpoint, logger  # noqa: E402  pylint: disable=wrong-import-position


def _steps(workdir):
  try:
    return [int(r["step"]) for r in logger.read_metrics(workdir)]
  except (OSError, KeyError, ValueError):
    return []


def _launch(args, workdir, log):
  cmd = [sys.executable, "-m", "experiments.train", "--config", args.config,
         "--workdir", workdir, f"--compilation_cache={args.cache}",
         "--config.progress_bar=False", *[f"--config.{s}" for s in args.set]]
  return subprocess.Popen(cmd, cwd=ROOT, stdout=log, stderr=subprocess.STDOUT)


def _compare(a, b):
  """A list of differences (empty when the runs are bit-identical)."""
  diffs = []
  ca = checkpoint.Checkpointer(os.path.join(a, "checkpoints"))
  cb = checkpoint.Checkpointer(os.path.join(b, "checkpoints"))
  if ca.steps()[-1:] != cb.steps()[-1:]:
    diffs.append(f"last checkpoints {ca.steps()} vs {cb.steps()}")
    return diffs, 0, 0
  la, lb = ca.restore_flat(), cb.restore_flat()
  if sorted(la) != sorted(lb):
    diffs.append("different leaves")
  for k in sorted(set(la) & set(lb)):
    if la[k].shape != lb[k].shape or not np.array_equal(
        la[k], lb[k], equal_nan=True):
      diffs.append(f"leaf {k} differs")
  ra, rb = logger.read_metrics(a), logger.read_metrics(b)
  if [r["step"] for r in ra] != [r["step"] for r in rb]:
    diffs.append(f"rows {[r['step'] for r in ra]} vs {[r['step'] for r in rb]}")
  for x, y in zip(ra, rb):
    if x != y:
      keys = [k for k in set(x) | set(y) if x.get(k) != y.get(k)]
      diffs.append(f"row {x['step']}: {keys[:5]}")
  return diffs, len(la), len(ra)


def main():
  p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  p.add_argument("--config", default="experiments/configs/mrn.py:tiny")
  p.add_argument("--set", nargs="*", default=[
      "num_train_steps=4000", "checkpoint_frequency=500",
      "eval_frequency=1000"], help="config overrides, field=value")
  p.add_argument("--kills", type=int, default=10)
  p.add_argument("--seed", type=int, default=0, help="of the kill times")
  p.add_argument("--out", default="runs/kill_resume")
  p.add_argument("--cache", default="runs/kill_resume_cache")
  args = p.parse_args()
  # The runs are launched from the repository root: make both paths absolute
  # from where this command runs.
  args.out, args.cache = os.path.abspath(args.out), os.path.abspath(args.cache)
  rng = random.Random(args.seed)
  shutil.rmtree(args.out, ignore_errors=True)
  os.makedirs(args.out)
  ref, run = os.path.join(args.out, "ref"), os.path.join(args.out, "run")
  ref_log = open(os.path.join(args.out, "ref.log"), "w")
  start = time.monotonic()
  reference = _launch(args, ref, ref_log)
  kills, launch, interval = [], 0, None
  while True:
    launch += 1
    log = open(os.path.join(args.out, f"run-{launch}.log"), "w")
    before = _steps(run)
    proc = _launch(args, run, log)
    if len(kills) >= args.kills:
      rc = proc.wait()
      break
    # A row past every row so far (two on the first launch, to measure the
    # time between rows).
    seen, times = before, []
    while proc.poll() is None and len(times) < (2 if interval is None else 1):
      steps = _steps(run)
      if steps and steps[-1] > (seen[-1] if seen else 0):
        times.append(time.monotonic())
        seen = steps
      time.sleep(0.02)
    if proc.poll() is not None:
      rc = proc.returncode
      break  # finished before the kill
    if interval is None:
      interval = times[1] - times[0]
    delay = rng.uniform(0, 1.2 * interval)
    time.sleep(delay)
    if proc.poll() is not None:
      rc = proc.returncode
      break
    at = _steps(run)[-1:]
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    kills.append({"launch": launch, "resumed_after_row": before[-1:],
                  "last_row_at_kill": at, "delay_after_new_row_s":
                  round(delay, 2)})
    print(f"kill {len(kills):2d}: launch {launch}, rows up to {at} "
          f"(+{delay:.2f} s after a new row)", flush=True)
  reference.wait()
  if rc != 0 or reference.returncode != 0:
    print(f"a run failed: killed run rc={rc}, reference rc="
          f"{reference.returncode}; logs in {args.out}")
    sys.exit(1)
  diffs, leaves, rows = _compare(ref, run)
  result = {"config": args.config, "set": args.set, "kills": kills,
            "launches": launch, "leaves_compared": leaves,
            "rows_compared": rows, "differences": diffs,
            "identical": not diffs,
            "wall_s": round(time.monotonic() - start, 1)}
  with open(os.path.join(args.out, "result.json"), "w") as f:
    json.dump(result, f, indent=2)
  print(f"{len(kills)} kills, {launch} launches; {leaves} leaves and {rows} "
        f"rows compared: " + ("bit-identical" if not diffs else
                              f"DIFFERENT: {diffs[:5]}"))
  sys.exit(0 if not diffs else 1)


if __name__ == "__main__":
  main()

"""Ours against the official code at one budget: a figure per task, a table.

Usage (from the repository root, in the project's environment)::

  python benchmarks/official_learning/side_by_side.py \\
      --ours runs/reproduce/side_by_side --official runs/official \\
      [--out runs/side_by_side_report] [--steps 20000,50000,100000]

``--ours`` holds our cells as ``mrn-reproduce --suite side_by_side`` writes
them (``<algo>/<task>/``, every seed of a cell in one run directory);
``--official`` is ``harness.py run``'s ``--out``. A task's metric is the
true return (DM Control) or the success rate (Meta-world).

For each task, method and step of ``--steps``, the table gives each side's
mean ± std over its seeds (std with ddof 0, as every table of the project),
the p-value of Welch's t-test between the sides, whether ours meets the
acceptance rule (our mean ≥ the official mean − one official std; "—" with
fewer than 2 official seeds) and the wall time of a run on each side, with
the env steps it covers: ours the sum of the run's ``time/wall_s`` column
(one process trains all of a cell's seeds), the official one
``harness.json``'s (one process a seed), the mean over the finished runs
of the longest protocol (a run kept from a shorter protocol is left out).
Each figure draws ours solid and the official code's dashed, mean ± std.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import harness  # noqa: E402  (this directory)

from experiments import plot, stats  # noqa: E402

STEPS = (20_000, 50_000, 100_000)
METHODS = ("sac", "pebble", "mrn")


def task_key(task: str) -> str:
  """The harness's spelling of a task (``button-press`` → ``button_press``)."""
  return harness.ALIASES.get(task, task)


def is_metaworld(task: str) -> bool:
  return task_key(task) != "walker_walk" and task_key(task) in harness.TASKS


def metric_of(task: str) -> str:
  return "eval/success" if is_metaworld(task) else "eval/episode_return"


def _wall_s(workdir: str) -> tuple[float, int] | None:
  """A run's wall time, the sum of its first seed's ``time/wall_s``, and the
  last step it covers."""
  total, seed, step = 0.0, None, 0
  with open(os.path.join(workdir, "metrics.csv")) as f:
    for row in csv.DictReader(f):
      seed = row.get("seed", "") if seed is None else seed
      if row.get("seed", "") == seed:
        if not row.get("time/wall_s"):
          return None  # a run from before the column existed
        total += float(row["time/wall_s"])
        step = max(step, int(float(row["step"])))
  return total, step


def our_runs(root: str) -> dict:
  """``{(task, method): {"curves": {seed: (steps, values)}, "wall_s": [one
  per run], "seeds_per_run": n}}`` of every cell under ``root`` (its files,
  such as the report ``mrn-reproduce`` writes there, are passed over)."""
  out = {}
  for algo in sorted(os.listdir(root)) if os.path.isdir(root) else []:
    if not os.path.isdir(os.path.join(root, algo)):
      continue
    for task in sorted(os.listdir(os.path.join(root, algo))):
      workdir = os.path.join(root, algo, task)
      if not os.path.isfile(os.path.join(workdir, "metrics.csv")):
        continue
      runs = plot.load_runs(workdir, metric_of(task))
      entry = out.setdefault((task_key(task), algo), dict(
          curves={}, wall_s=[], seeds_per_run=len(runs)))
      for _, _, seed, steps, values in runs:
        entry["curves"][seed] = (steps, values)
      entry["wall_s"].append(_wall_s(workdir))
  return out


def official_runs(out: str) -> dict:
  """The same shape as :func:`our_runs`, from ``harness.collect``."""
  runs, evals = harness.collect(out)
  result = {}
  for run in runs:
    key = (run["task"], run["method"])
    entry = result.setdefault(key, dict(curves={}, wall_s=[],
                                        seeds_per_run=1))
    field = "success" if is_metaworld(run["task"]) else "true_return"
    rows = [e for e in evals if (e["task"], e["method"], e["seed"]) ==
            (run["task"], run["method"], run["seed"])]
    entry["curves"][run["seed"]] = (
        np.array([e["step"] for e in rows]),
        np.array([e[field] for e in rows], dtype=np.float64))
    entry["wall_s"].append((run["wall_s"], run["steps"]) if run["finished"]
                           else None)
  return result


def values_at(entry: dict | None, step: int) -> np.ndarray:
  """Each seed's value at ``step`` (seeds that have not reached it left
  out)."""
  if entry is None:
    return np.zeros(0)
  return np.array([v[list(s).index(step)] for s, v in entry["curves"].values()
                   if step in list(s)], dtype=np.float64)


def _mean_wall(entry: dict | None) -> tuple[float | None, int | None]:
  """The mean wall time of an entry's runs that cover the most env steps,
  and those steps."""
  walls = [w for w in (entry or {}).get("wall_s", []) if w is not None]
  if not walls:
    return None, None
  steps = max(s for _, s in walls)
  return float(np.mean([w for w, s in walls if s == steps])), steps


def table(ours: dict, official: dict, steps=STEPS) -> list[dict]:
  """One row per task, method and step that either side has."""
  rows = []
  keys = sorted(set(ours) | set(official),
                key=lambda k: (k[0], METHODS.index(k[1])
                               if k[1] in METHODS else len(METHODS), k[1]))
  for key in keys:
    a, b = ours.get(key), official.get(key)
    ours_wall, official_wall = _mean_wall(a), _mean_wall(b)
    for step in steps:
      x, y = values_at(a, step), values_at(b, step)
      if not x.size and not y.size:
        continue
      test = stats.welch(x, y)
      meets = (None if x.size == 0 or y.size < 2
               else bool(x.mean() >= y.mean() - y.std()))
      rows.append(dict(
          task=key[0], method=key[1], step=step,
          ours_n=int(x.size), ours_mean=_mean(x), ours_std=_std(x),
          official_n=int(y.size), official_mean=_mean(y),
          official_std=_std(y), welch_p=test.p, meets=meets,
          ours_wall_s=ours_wall[0], ours_wall_steps=ours_wall[1],
          ours_seeds_per_run=(a or {}).get("seeds_per_run"),
          official_wall_s=official_wall[0],
          official_wall_steps=official_wall[1]))
  return rows


def _mean(x):
  return float(x.mean()) if x.size else math.nan


def _std(x):
  return float(x.std()) if x.size else math.nan


def _cell(mean, std, n, fmt):
  return "—" if n == 0 else f"{mean:{fmt}} ± {std:{fmt}} ({n})"


def markdown(rows: list[dict]) -> str:
  lines = ["| task | method | step | ours (seeds) | official (seeds) | "
           "Welch p | ours ≥ official − std | wall per run, ours "
           "(seeds in it, to step) | official (1 seed, to step) |",
           "|---|---|---|---|---|---|---|---|---|"]
  for r in rows:
    fmt = ".2f" if is_metaworld(r["task"]) else ".0f"
    p = "—" if math.isnan(r["welch_p"]) else f"{r['welch_p']:.2g}"
    meets = {None: "—", True: "yes", False: "**no**"}[r["meets"]]
    ours_wall = ("—" if r["ours_wall_s"] is None else
                 f"{r['ours_wall_s'] / 60:.0f} min "
                 f"({r['ours_seeds_per_run']}, {r['ours_wall_steps'] // 1000}k)")
    official_wall = ("—" if r["official_wall_s"] is None else
                     f"{r['official_wall_s'] / 60:.0f} min "
                     f"({r['official_wall_steps'] // 1000}k)")
    lines.append(
        f"| {r['task']} | {r['method']} | {r['step'] // 1000}k | "
        f"{_cell(r['ours_mean'], r['ours_std'], r['ours_n'], fmt)} | "
        f"{_cell(r['official_mean'], r['official_std'], r['official_n'], fmt)}"
        f" | {p} | {meets} | {ours_wall} | {official_wall} |")
  return "\n".join(lines) + "\n"


def plot_task(task: str, ours: dict, official: dict, path: str) -> None:
  """Ours solid, the official code's dashed, mean ± std, one colour per
  method."""
  import matplotlib
  matplotlib.use("Agg")
  import matplotlib.pyplot as plt
  fig, ax = plt.subplots(figsize=(6, 4))
  for i, method in enumerate(METHODS):
    for side, runs, style in (("ours", ours, "-"), ("official", official,
                                                    "--")):
      entry = runs.get((task, method))
      if not entry or not entry["curves"]:
        continue
      (steps, values, _), = plot.summarise(  # the steps every seed has
          [(method, task, seed, s, v)
           for seed, (s, v) in entry["curves"].items()],
          metric_of(task)).values()
      if not steps.size:
        continue
      mean, std = values.mean(0), values.std(0)
      ax.plot(steps, mean, style, color=f"C{i}",
              label=f"{method}, {side} (n={values.shape[0]})")
      ax.fill_between(steps, mean - std, mean + std, color=f"C{i}",
                      alpha=0.15)
  ax.set_title(f"{task}: ours solid, official dashed (mean ± std)")
  ax.set_xlabel("env steps")
  ax.set_ylabel(metric_of(task).split("/")[1])
  ax.legend(fontsize=7)
  fig.tight_layout()
  fig.savefig(path, dpi=100)
  plt.close(fig)


def main(argv=None) -> int:
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("--ours", required=True,
                      help="mrn-reproduce's <root>/side_by_side")
  parser.add_argument("--official", default=harness.DEFAULT_OUT,
                      help="harness.py run's --out")
  parser.add_argument("--out", default="runs/side_by_side_report",
                      help="the figures, table.md and table.json go here")
  parser.add_argument("--steps", default=",".join(map(str, STEPS)))
  args = parser.parse_args(argv)
  steps = [int(s) for s in args.steps.split(",")]
  ours, official = our_runs(args.ours), official_runs(args.official)
  if not ours and not official:
    print(f"no runs under {args.ours} or {args.official}", file=sys.stderr)
    return 1
  os.makedirs(args.out, exist_ok=True)
  rows = table(ours, official, steps)
  text = markdown(rows)
  print(text, end="")
  with open(os.path.join(args.out, "table.md"), "w") as f:
    f.write(text)
  with open(os.path.join(args.out, "table.json"), "w") as f:
    json.dump(rows, f, indent=1)
  for task in sorted({k[0] for k in list(ours) + list(official)}):
    path = os.path.join(args.out, f"{task}.png")
    plot_task(task, ours, official, path)
    print(f"wrote {path}")
  return 0


if __name__ == "__main__":
  sys.exit(main())

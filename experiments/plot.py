"""Learning curves and a results table from run directories.

Usage::

  python experiments/plot.py RUN_DIR [RUN_DIR ...] [--out curves.png]
      [--metric eval/episode_return[,eval/success]] [--max_step 0]

Runs are grouped by ``algo`` and ``task`` from each ``config.json``; the
table prints, per group, the mean ± std over runs of the metric at the last
step that every run of the group reached, and the plot shows the mean curve
with a ±std band.
"""

from __future__ import annotations

import argparse
import collections
import csv
import json
import os

import numpy as np


def load_runs(workdir: str, metric: str) -> list:
  """[(algo, task, seed, steps, values)] of one run directory: one entry per
  seed (a run of ``num_seeds`` seeds has a ``seed`` column)."""
  with open(os.path.join(workdir, "config.json")) as f:
    config = json.load(f)
  series = collections.defaultdict(lambda: ([], []))
  with open(os.path.join(workdir, "metrics.csv")) as f:
    for row in csv.DictReader(f):
      if row.get(metric):
        steps, values = series[int(row.get("seed") or config["seed"])]
        steps.append(int(row["step"]))
        values.append(float(row[metric]))
  return [(config["algo"], config["task"], seed, np.array(steps),
           np.array(values)) for seed, (steps, values) in sorted(
               series.items())]


def summarise(runs, metric: str):
  """{(algo, task): (common steps, (n_runs, n_steps) values, seeds)}."""
  groups = collections.defaultdict(list)
  for algo, task, seed, steps, values in runs:
    groups[(algo, task)].append((seed, steps, values))
  out = {}
  for key, members in groups.items():
    common = sorted(set.intersection(*[set(s.tolist()) for _, s, _ in members]))
    table = np.array([[v[list(s).index(c)] for c in common]
                      for _, s, v in members])
    out[key] = (np.array(common), table, [m[0] for m in members])
  return out


def main(argv=None):
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("runs", nargs="+")
  parser.add_argument("--metric", default="eval/episode_return",
                      help="one metric, or several comma-separated (one "
                      "panel each)")
  parser.add_argument("--max_step", type=int, default=0,
                      help="leave out rows after this step (0: keep all)")
  parser.add_argument("--out", default="")
  args = parser.parse_args(argv)
  metrics = args.metric.split(",")
  panels = []
  for metric in metrics:
    runs = []
    for r in args.runs:
      if not os.path.exists(os.path.join(r, "metrics.csv")):
        print(f"skipping {r}: no metrics.csv yet")
        continue
      for algo, task, seed, steps, values in load_runs(r, metric):
        if args.max_step:
          keep = steps <= args.max_step
          steps, values = steps[keep], values[keep]
        runs.append((algo, task, seed, steps, values))
    groups = summarise(runs, metric)
    panels.append((metric, groups))
    print(f"| algo | task | seeds | last common step | {metric} mean ± std |")
    print("|---|---|---|---|---|")
    for (algo, task), (steps, table, seeds) in sorted(groups.items()):
      if len(steps) == 0:
        continue
      last = table[:, -1]
      print(f"| {algo} | {task} | {len(seeds)} | {steps[-1]} | "
            f"{last.mean():.2f} ± {last.std():.2f} |")
  if args.out:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, len(panels), figsize=(6 * len(panels), 4),
                             squeeze=False)
    for ax, (metric, groups) in zip(axes[0], panels):
      for (algo, task), (steps, table, seeds) in sorted(groups.items()):
        mean, std = table.mean(0), table.std(0)
        n = len(seeds)
        ax.plot(steps, mean, label=f"{algo} {task} ({n} seed{'s' * (n != 1)})")
        ax.fill_between(steps, mean - std, mean + std, alpha=0.2)
      ax.set_xlabel("environment steps")
      ax.set_ylabel(metric)
      ax.legend(fontsize="small")
    fig.tight_layout()
    fig.savefig(args.out, dpi=120)
    print(f"wrote {args.out}")


if __name__ == "__main__":
  main()

"""What the benchmark scripts share: the median wall time of a call, XLA's
FLOP count of a program, and the results file.

Imported by the scripts beside it (they put ``benchmarks/`` on the path), so
no script needs to import another one for these."""

from __future__ import annotations

import json
import statistics
import time


def median_time(fn, repeats: int) -> float:
  """Median wall time of ``fn()`` (which must block) over ``repeats`` calls."""
  times = []
  for _ in range(repeats):
    start = time.perf_counter()
    fn()
    times.append(time.perf_counter() - start)
  return statistics.median(times)


def write_json(path: str, results: dict) -> None:
  """Writes ``results`` as sorted, indented JSON to ``path`` if it is set."""
  if path:
    with open(path, "w") as f:
      json.dump(results, f, indent=1, sort_keys=True)


def compiled_flops(compiled) -> float:
  """XLA's FLOP count of one call of a compiled program."""
  cost = compiled.cost_analysis()
  if isinstance(cost, (list, tuple)):
    cost = cost[0]
  return float(cost.get("flops", float("nan")))


def flops_of(jitted, *args) -> float:
  """XLA's FLOP count of one call of a jitted function."""
  return compiled_flops(jitted.lower(*args).compile())

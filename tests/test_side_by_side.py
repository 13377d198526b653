"""Welch's t-test by hand, and the side-by-side report of our runs against
the official code's (benchmarks/official_learning/side_by_side.py) on run
directories written here."""

import csv
import importlib.util
import json
import math
import os

import numpy as np
import pytest

from experiments import stats

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _student_t_tail(t, dof, n=400_001):
  """P[T > t] for Student's T (t >= 0): 1/2 minus the trapezoid rule on its
  density over [0, t]."""
  x = np.linspace(0.0, t, n)
  log_c = (math.lgamma((dof + 1) / 2) - math.lgamma(dof / 2)
           - 0.5 * math.log(dof * math.pi))
  density = np.exp(log_c - (dof + 1) / 2 * np.log1p(x * x / dof))
  return 0.5 - float(np.sum((density[1:] + density[:-1]) / 2 * np.diff(x)))


def test_welch_against_hand_computed_values():
  # a: mean 2.5, s² 5/3; b: mean 6, s² 10. s²/n: 5/12 and 2.
  result = stats.welch([1, 2, 3, 4], [2, 4, 6, 8, 10])
  se2 = 5 / 12 + 2
  assert result.t == pytest.approx(-3.5 / math.sqrt(se2), rel=1e-12)
  assert result.t == pytest.approx(-2.25144, abs=1e-5)
  dof = se2 ** 2 / ((5 / 12) ** 2 / 3 + 2 ** 2 / 4)
  assert result.dof == pytest.approx(dof, rel=1e-12)
  assert result.dof == pytest.approx(5.52079, abs=1e-5)
  assert result.p == pytest.approx(2 * _student_t_tail(abs(result.t), dof),
                                   rel=1e-5)
  assert stats.welch([2, 4, 6, 8, 10], [1, 2, 3, 4]).t == -result.t


def test_welch_has_nothing_to_test_with_one_value_or_no_spread():
  assert all(math.isnan(v) for v in stats.welch([1.0], [2.0, 3.0]))
  assert all(math.isnan(v) for v in stats.welch([1.0, 1.0], [2.0, 2.0]))
  same = stats.welch([1.0, 1.0], [1.0, 2.0, 3.0])  # one side's spread
  assert same.p == pytest.approx(2 * _student_t_tail(abs(same.t), same.dof),
                                 rel=1e-5)


def _module():
  path = os.path.join(ROOT, "benchmarks", "official_learning",
                      "side_by_side.py")
  spec = importlib.util.spec_from_file_location("side_by_side", path)
  module = importlib.util.module_from_spec(spec)
  spec.loader.exec_module(module)
  return module


def _our_cell(root, algo, task, values, walls):
  """A run directory of len(values) seeds, with ``values[seed][step]``
  (steps 0, 20k, 50k) and each row's wall seconds."""
  d = root / algo / task
  d.mkdir(parents=True)
  metric = "eval/success" if task != "walker_walk" else "eval/episode_return"
  (d / "config.json").write_text(json.dumps(dict(algo=algo, task=task,
                                                 seed=3)))
  with open(d / "metrics.csv", "w", newline="") as f:
    w = csv.writer(f)
    w.writerow(["step", "seed", metric, "time/wall_s"])
    for i, step in enumerate((0, 20_000, 50_000)):
      for seed, series in enumerate(values):
        w.writerow([step, 3 + seed, series[i], walls[i]])


def _official_run(out, task, method, seed, returns, wall_s, finished=True,
                  steps=100_000):
  d = out / task / method / f"seed{seed}"
  d.mkdir(parents=True)
  (d / "harness.json").write_text(json.dumps(dict(
      seed=seed, finished=finished, wall_s=wall_s,
      protocol=dict(steps=steps))))
  with open(d / "eval.csv", "w", newline="") as f:
    w = csv.writer(f)
    w.writerow(["step", "episode", "episode_reward", "true_episode_reward"])
    for step, value in zip((0, 20_000, 50_000), returns):
      w.writerow([step, 1, -1.0, value])


def test_the_report_compares_each_step_and_adds_up_wall_times(tmp_path):
  side = _module()
  ours, official = tmp_path / "ours", tmp_path / "official"
  _our_cell(ours, "pebble", "walker_walk",
            [[10, 195, 300], [20, 205, 280], [30, 200, 290]], [60, 500, 700])
  _official_run(official, "walker_walk", "pebble", 1, [15, 200, 300], 3000)
  _official_run(official, "walker_walk", "pebble", 2, [25, 220, 500], 3600)
  # A run of a shorter protocol: its values count, its wall time does not
  # (a 50k run's time beside 100k runs' is no run's time).
  _official_run(official, "walker_walk", "pebble", 3, [20, 200], 1000,
                steps=50_000)
  _official_run(official, "walker_walk", "mrn", 1, [5, 50, 80], 4000,
                finished=False)
  # mrn-reproduce's report beside the cells, as it writes it.
  (ours / "results.md").write_text("| suite |\n")
  (ours / "walker_walk.png").write_bytes(b"\x89PNG")
  rows = side.table(side.our_runs(str(ours)),
                    side.official_runs(str(official)), (20_000, 50_000))
  by = {(r["method"], r["step"]): r for r in rows}
  assert sorted(by) == [("mrn", 20_000), ("mrn", 50_000),
                        ("pebble", 20_000), ("pebble", 50_000)]
  r = by["pebble", 20_000]
  assert (r["ours_n"], r["official_n"]) == (3, 3)
  assert r["ours_mean"] == pytest.approx(200)
  assert r["ours_std"] == pytest.approx(math.sqrt(50 / 3))  # ddof 0
  assert r["official_mean"] == pytest.approx(620 / 3)
  assert r["official_std"] == pytest.approx(math.sqrt(800 / 9))
  assert r["welch_p"] == pytest.approx(
      stats.welch([195, 205, 200], [200, 220, 200]).p)
  assert r["meets"] is True  # 200 >= 206.7 - 9.4
  # 290 < 400 - 100 (the official std with ddof 0; with ddof 1 it would be
  # 141 and 290 would pass).
  assert by["pebble", 50_000]["meets"] is False
  # One process trained the 3 seeds: its wall time is one seed's rows'.
  assert r["ours_wall_s"] == 1260 and r["ours_seeds_per_run"] == 3
  assert r["ours_wall_steps"] == 50_000
  assert r["official_wall_s"] == 3300  # seeds 1 and 2; seed 3 ran to 50k
  assert r["official_wall_steps"] == 100_000
  m = by["mrn", 50_000]
  assert m["ours_n"] == 0 and m["meets"] is None
  assert m["official_wall_s"] is None  # unfinished: no wall time
  text = side.markdown(rows)
  assert ("| walker_walk | pebble | 20k | 200 ± 4 (3) | 207 ± 9 (3) | "
          in text) and "**no**" in text
  assert "| 21 min (3, 50k) | 55 min (100k) |" in text
  path = str(tmp_path / "walker_walk.png")
  side.plot_task("walker_walk", side.our_runs(str(ours)),
                 side.official_runs(str(official)), path)
  assert os.path.getsize(path) > 1000


def test_meta_world_is_compared_on_success(tmp_path):
  side = _module()
  ours = tmp_path / "ours"
  _our_cell(ours, "sac", "button-press", [[0, 0.2, 0.5], [0, 0.4, 0.9]],
            [1, 1, 1])
  rows = side.table(side.our_runs(str(ours)), {}, (50_000,))
  assert [(r["task"], r["ours_mean"]) for r in rows] == [
      ("button_press", pytest.approx(0.7))]
  assert side.metric_of("button-press") == "eval/success"
  assert side.metric_of("walker_walk") == "eval/episode_return"


def _harness():
  path = os.path.join(ROOT, "benchmarks", "official_learning", "harness.py")
  spec = importlib.util.spec_from_file_location("official_harness", path)
  module = importlib.util.module_from_spec(spec)
  spec.loader.exec_module(module)
  return module


def test_a_cell_finished_at_fewer_steps_is_kept_aside_and_run_again(tmp_path):
  import argparse
  harness = _harness()
  short, full = harness.protocol(steps=50_000), harness.protocol()
  run_dir = tmp_path / "walker_walk" / "mrn" / "seed2"
  run_dir.mkdir(parents=True)
  harness.write_record(str(run_dir), dict(seed=2, finished=True, wall_s=9.0,
                                          protocol=short))
  args = argparse.Namespace(dry_run=False, sac_unsup_steps=None, threads=1)
  # The same protocol: skipped, nothing moved or run.
  record = harness.run_cell("/nonexistent-python", str(tmp_path), "walker_walk",
                            "mrn", 2, str(tmp_path), short, args)
  assert record["protocol"] == short and run_dir.is_dir()
  # 100k asked where 50k finished: the 50k run is kept, the cell runs again
  # (here a command that fails at once, so the new record says unfinished).
  harness.run_cell("/bin/false", str(tmp_path), "walker_walk", "mrn", 2,
                   str(tmp_path), full, args)
  kept = tmp_path / "walker_walk" / "mrn" / "seed2.steps50000"
  assert kept.is_dir()
  assert harness.read_record(str(kept))["protocol"] == short
  new = harness.read_record(str(run_dir))
  assert new["protocol"] == full and not new["finished"]
  # The kept run is not read as a second seed 2.
  runs, _ = harness.collect(str(tmp_path))
  assert [r["run_dir"] for r in runs] == [str(run_dir)]

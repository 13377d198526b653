"""Seeds over processes (``jax.distributed``): each process joins once, so
each runs in a subprocess. (Seeds and envs over devices: tests/test_seeds.py.)
"""

import csv
import os
import signal
import socket
import subprocess
import sys
import time

import numpy as np
import pytest

from mrn_jax import hosts

import cli_runs
import conftest
import test_seeds

# One worker for this file and tests/test_seeds.py: the two-process test
# runs that file's config, so they share compiled programs.
pytestmark = pytest.mark.xdist_group(test_seeds.XDIST_GROUP)

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
# The test run's compilation cache: the subprocesses share its programs.
_CACHE = cli_runs.cache_flag()


def _env(**extra):
  env = dict(os.environ, JAX_PLATFORMS="cpu", **extra)
  env["PYTHONPATH"] = ROOT + os.pathsep + env.get("PYTHONPATH", "")
  return env


def test_share_splits_seeds_into_contiguous_blocks():
  assert [hosts.share(5, i, 2) for i in range(2)] == [(0, 3), (3, 2)]
  assert [hosts.share(4, i, 4) for i in range(4)] == [(i, 1) for i in range(4)]
  with pytest.raises(ValueError, match="num_seeds=1 is fewer than the 2"):
    hosts.share(1, 0, 2)


def _free_port() -> int:
  with socket.socket() as s:
    s.bind(("127.0.0.1", 0))
    return s.getsockname()[1]


def _rows(workdir):
  with open(os.path.join(workdir, "metrics.csv")) as f:
    return {(int(r["step"]), int(r["seed"])): r for r in csv.DictReader(f)}


def test_two_processes_train_their_seeds_like_one_process(seeds_runs,
                                                          tmp_path):
  """``mrn-train --coordinator`` in two local processes (jax.distributed,
  gloo on CPU): each trains one of the 2 seeds of tests/test_seeds.py's
  MRN probe config in its own run directory, and every value that the
  one-process run of both seeds (that file's runs, in this process) gives
  is the same seed's logged value within 1% (the processes run
  single-seed programs, the one process a vmapped pair: their last-bit
  differences, see tests/test_seeds.py, grow through 600 steps to about
  0.15% in the evaluation returns' std); counts (labels, sessions, bilevel
  steps, updates) exactly, and they follow the config's schedule: sessions
  of 5, 5 and 2 labels at 200, 300 and 400, two bilevel steps (N = 50) in
  each chunk after a session while labels remain."""
  _, (_, together), _ = seeds_runs
  common = ["--config", os.path.join(ROOT, "experiments/configs/mrn.py") +
            ":probe", "--config.num_seeds=2", "--config.seed=3", _CACHE,
            *[f"--config.{k}={v}" for k, v in test_seeds.PROBE_CHANGES.items()]]
  cli = [sys.executable, os.path.join(ROOT, "experiments", "train.py")]
  port = _free_port()
  procs = [subprocess.Popen(
      cli + common + ["--workdir", str(tmp_path / "multi"),
                      f"--coordinator=127.0.0.1:{port}",
                      "--num_processes=2", f"--process_id={i}"],
      cwd=ROOT, env=_env(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
      text=True) for i in range(2)]
  outputs = [p.communicate(timeout=600)[0] for p in procs]
  for p, output in zip(procs, outputs):
    assert p.returncode == 0, output[-3000:]
  assert "process 1 of 2: seeds 4-4" in outputs[1]
  assert "all 2 processes are done" in outputs[0]
  apart = {**_rows(tmp_path / "multi" / "process_0"),
           **_rows(tmp_path / "multi" / "process_1")}
  steps = [test_seeds.CHUNK * (i + 1) for i in range(len(together) - 1)]
  assert sorted(apart) == sorted((step, seed) for step in [0] + steps
                                 for seed in (3, 4))
  for seed in (3, 4):  # MRN's schedule, exactly
    rows = [apart[(step, seed)] for step in steps]
    assert [float(r["pbrl/total_feedback"]) for r in rows] == [
        0, 0, 5, 10, 12, 12], seed
    assert [float(r["pbrl/num_sessions"]) for r in rows] == [
        0, 0, 1, 2, 3, 3], seed
    assert [float(r["meta/steps"]) for r in rows] == [0, 0, 1, 2, 0, 0], seed
  compared = 0
  for i, step in enumerate(steps):
    for j, seed in enumerate((3, 4)):
      want = dict(together[i][j])
      if step == steps[-1]:
        want.update(together[-1][j])  # the final evaluation
      row = apart[(step, seed)]
      for name, value in want.items():
        where = f"step {step}, seed {seed}: {name}"
        assert row.get(name, "") != "", where
        if name in ("pbrl/total_feedback", "pbrl/labelled_pairs",
                    "pbrl/num_sessions", "pbrl/labelled", "meta/steps",
                    "training/updates_fraction"):
          assert float(row[name]) == value, where
        np.testing.assert_allclose(float(row[name]), value, rtol=1e-2,
                                   atol=1e-3, err_msg=where)
        compared += 1
  assert compared >= 80


def _wait_for_row(workdir, step, procs, timeout=300):
  """Returns once ``workdir``'s metrics.csv has the row of ``step``."""
  deadline = time.monotonic() + timeout
  while time.monotonic() < deadline:
    assert all(p.poll() is None for p in procs), "a process ended early"
    try:
      if any(s == step for s, _ in _rows(workdir)):
        return
    except (OSError, KeyError, ValueError):
      pass
    time.sleep(0.2)
  raise AssertionError(f"no row of step {step} in {workdir}")


def test_a_failed_process_stops_the_others_with_its_name(tmp_path):
  """Process 1 of 2 is stopped (SIGTERM, exit 143) once both have logged
  step 200: it saves
  its checkpoint and says so to the others; process 0 stops at its next
  chunk boundary with a checkpoint, naming process 1 and its exit (exit 3),
  instead of training on and waiting at the final barrier for ever."""
  # SAC's probe: the failure's path is the same for every algorithm, and
  # SAC's programs trace and compile in a fraction of MRN's time.
  common = ["--config", os.path.join(ROOT, "experiments/configs/sac.py") +
            ":probe", "--config.num_seeds=2", "--config.seed=5",
            "--config.num_train_steps=100000", "--config.eval_frequency=200",
            "--config.replay_capacity=400", _CACHE]
  cli = [sys.executable, os.path.join(ROOT, "experiments", "train.py")]
  port = _free_port()
  workdir = tmp_path / "multi"
  procs = [subprocess.Popen(
      cli + common + ["--workdir", str(workdir),
                      f"--coordinator=127.0.0.1:{port}",
                      "--num_processes=2", f"--process_id={i}"],
      cwd=ROOT, env=_env(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
      text=True) for i in range(2)]
  try:
    for i in range(2):  # both are training (neither still compiling)
      _wait_for_row(workdir / f"process_{i}", 200, procs)
    procs[1].send_signal(signal.SIGTERM)
    outputs = [p.communicate(timeout=120)[0] for p in procs]
  finally:
    for p in procs:
      if p.poll() is None:
        p.kill()
  assert procs[1].returncode == 143, outputs[1][-3000:]
  assert procs[0].returncode == 3, outputs[0][-3000:]
  last = outputs[0].strip().splitlines()[-1]
  assert last.startswith("error: process 1 of 2 stopped (exit 143: "), last
  assert "checkpoint" in last, last
  for i in range(2):  # each stopped with a checkpoint, far from the end
    steps = sorted(int(s) for s in os.listdir(
        workdir / f"process_{i}" / "checkpoints") if s.isdigit())
    assert steps and 200 <= steps[-1] < 100000, (i, steps, outputs[i][-3000:])


def test_mjx_states_keep_their_placement_over_two_devices(tmp_path):
  """Real MJX states (tiny MRN on cheetah_run and button-press) over 2 host
  devices (``tests/device_checks.py mjx``), on the env axis (one seed's 2
  envs) and the seed axis (2 seeds): placed, then a program pinned to the
  placement and compiled ahead of time, as the run's chunk is, takes its
  own output twice, every leaf staying where the placement puts it. Their
  env states hold zero-size arrays (the fields of what a model lacks).
  One seed's 3 envs use one of the 2 devices, and say so."""
  import json
  subprocess.run([sys.executable, os.path.join(ROOT, "tests",
                                               "device_checks.py"),
                  str(tmp_path), "mjx"], check=True, cwd=ROOT, timeout=600,
                 env=_env(XLA_FLAGS=conftest.xla_flags_with_devices(2)))
  found = json.loads((tmp_path / "mjx.json").read_text())
  for task in ("cheetah_run", "button-press"):
    for axis, what in (("envs", "2 envs"), ("seeds", "2 seeds")):
      got = found[f"{task}/{axis}"]
      where = f"{task}, {axis}: {got}"
      assert got["error"] is None and got["moved"] == [], where
      assert got["placement"] == f"{what} over 2 of 2 devices (cpu)", where
      assert got["steps"] == 2 and got["zero_size"] >= 10, where
      assert got["env_state_split"] and got["idle"] is None, where
      assert got["critic_split"] == (axis == "seeds"), where
  uneven = found["uneven"]
  assert uneven["placement"] == "3 envs over 1 of 2 devices (cpu)"
  assert not uneven["active"]
  assert uneven["idle"] == (
      "1 of 2 devices idle: 3 envs split evenly over gcd(3, 2) = 1 device; "
      "make num_envs a multiple of 2 to use every device")

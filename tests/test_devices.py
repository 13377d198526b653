"""Seeds (or envs) over devices, and seeds over processes.

Both need a fresh process: the host device count is fixed when JAX starts,
and ``jax.distributed`` is joined once per process.
"""

import csv
import json
import os
import socket
import subprocess
import sys

import numpy as np
import pytest

from mrn_jax import hosts

pytestmark = pytest.mark.xdist_group("devices")

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _env(**extra):
  env = dict(os.environ, JAX_PLATFORMS="cpu", **extra)
  env["PYTHONPATH"] = ROOT + os.pathsep + env.get("PYTHONPATH", "")
  return env


def test_seed_and_env_axes_sharded_over_two_devices_match_one(tmp_path):
  """With 2 host devices, the seed axis (2 seeds) and, with one seed, the
  env axis (2 envs) are split over both, and every state leaf and metric
  after 5 chunks (3 feedback sessions, bilevel steps) is the one-device
  result: bit for bit with seeds, since each device runs the same per-seed
  program; within 1e-5 with envs, where XLA gathers the envs' transitions
  and may reorder reductions over them."""
  out = tmp_path / "devices.json"
  subprocess.run(
      [sys.executable, os.path.join(ROOT, "tests", "device_checks.py"),
       str(out)], check=True, cwd=ROOT, timeout=600,
      env=_env(XLA_FLAGS="--xla_force_host_platform_device_count=2"))
  result = json.loads(out.read_text())
  assert result["devices"] == 2
  seeds, envs = result["seeds"], result["envs"]
  assert seeds["placement"].startswith("2 seeds over 2 device")
  assert envs["placement"].startswith("2 envs over 2 device")
  assert seeds["one_device"].startswith("2 seeds over 1 device")
  assert seeds["device_counts"] == [2]  # every leaf on both devices
  assert envs["env_state_devices"] == 2 and envs["critic_devices"] == 2
  for case in (seeds, envs):
    assert case["bilevel_steps"] > 0 and min(case["labels"]) == 12
  assert seeds["state_diff"] == 0.0 and seeds["metrics_diff"] == 0.0
  assert envs["state_diff"] < 1e-5 and envs["metrics_diff"] < 1e-5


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


def test_two_processes_train_their_seeds_like_one_process(tmp_path):
  """``mrn-train --coordinator`` in two local processes (jax.distributed,
  gloo on CPU): each trains one of the 2 seeds in its own run directory,
  and every logged value of each seed is the one-process run's, within the
  tolerance of tests/test_seeds.py (one process runs the seeds vmapped)."""
  common = ["--config", os.path.join(ROOT, "experiments/configs/mrn.py") +
            ":probe", "--config.num_seeds=2", "--config.seed=5",
            "--config.num_train_steps=400", "--config.eval_frequency=200",
            "--config.sac.matmul_dtype=float32", "--compilation_cache="]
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
  assert "process 1 of 2: seeds 6-6" in outputs[1]
  assert "all 2 processes are done" in outputs[0]
  single = subprocess.run(cli + common + ["--workdir", str(tmp_path / "one")],
                          cwd=ROOT, env=_env(), capture_output=True,
                          text=True, timeout=600)
  assert single.returncode == 0, single.stdout[-2000:] + single.stderr[-2000:]
  together = _rows(tmp_path / "one")
  apart = {**_rows(tmp_path / "multi" / "process_0"),
           **_rows(tmp_path / "multi" / "process_1")}
  assert sorted(apart) == sorted(together)
  assert {seed for _, seed in apart} == {5, 6}
  compared = 0
  for key, row in together.items():
    for name, value in row.items():
      if name in ("step", "seed", "training/steps_per_s") or value == "":
        continue
      np.testing.assert_allclose(float(apart[key][name]), float(value),
                                 rtol=1e-3, atol=1e-4, err_msg=f"{key} {name}")
      compared += 1
  assert compared > 100

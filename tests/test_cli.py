"""End to end through the CLI: a tiny SAC run writes its run directory, and a
second launch on the same workdir resumes from the checkpoint."""

import csv
import json
import os
import subprocess
import sys


ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _cli(*args, timeout=900):
  cmd = [sys.executable, "-m", "experiments.train", *args]
  return subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True,
                        timeout=timeout, check=False)


def _rows(workdir):
  with open(os.path.join(workdir, "metrics.csv")) as f:
    return list(csv.DictReader(f))


def test_sac_cli_run_on_cheetah_writes_the_run_directory(tmp_path):
  workdir = str(tmp_path / "run")
  out = _cli("--config", "experiments/configs/sac.py:tiny", "--workdir",
             workdir, "--compilation_cache=", "--config.progress_bar=False",
             "--config.log_frequency=250", "--config.eval_frequency=500",
             "--config.num_seed_steps=250", "--config.num_train_steps=500")
  assert out.returncode == 0, out.stderr[-3000:]
  assert "true return" in out.stdout
  rows = _rows(workdir)
  assert [int(r["step"]) for r in rows] == [0, 250, 500]
  assert float(rows[-1]["training/updates_fraction"]) == 1.0
  assert float(rows[-1]["training/critic_loss"]) > 0
  assert rows[-1]["eval/episode_return"] != ""
  config = json.load(open(os.path.join(workdir, "config.json")))
  assert config["algo"] == "sac" and config["task"] == "cheetah_run"
  assert os.listdir(os.path.join(workdir, "tb"))
  assert os.listdir(os.path.join(workdir, "checkpoints"))


def test_relaunch_resumes_from_the_checkpoint(tmp_path):
  workdir = str(tmp_path / "run")
  common = ["--config", "experiments/configs/sac.py:tiny", "--workdir", workdir,
            f"--compilation_cache={tmp_path / 'cache'}",
            "--config.task=point_probe", "--config.env_overrides.episode_length=50",
            "--config.progress_bar=False", "--config.log_frequency=100",
            "--config.eval_frequency=200", "--config.checkpoint_frequency=100",
            "--config.num_seed_steps=100", "--config.replay_capacity=1000"]
  first = _cli(*common, "--config.num_train_steps=200")
  assert first.returncode == 0, first.stderr[-3000:]
  second = _cli(*common, "--config.num_train_steps=400")
  assert second.returncode == 0, second.stderr[-3000:]
  steps = [int(r["step"]) for r in _rows(workdir)]
  assert steps == [0, 100, 200, 300, 400], steps  # resumed at 200


def test_cli_rejects_bad_config_before_compiling():
  out = _cli("--config", "experiments/configs/sac.py:tiny",
             "--config.batch_size=-3", timeout=120)
  assert out.returncode != 0
  assert "config.batch_size" in out.stderr


def test_cli_bad_inputs_fail_in_one_line_before_compiling(tmp_path):
  blocker = tmp_path / "file"
  blocker.write_text("x")
  cases = [
      (["--config", "experiments/configs/nope.py:tiny"], "nope.py"),
      (["--config", "experiments/configs/sac.py:tiny", "--config.foo=1"],
       "unknown config field 'foo' in --config.foo=1"),
      (["--config", "experiments/configs/sac.py:tiny", "--workdir",
        str(blocker)], "is not a directory"),
  ]
  for args, expected in cases:
    out = _cli(*args, "--compilation_cache=", timeout=120)
    assert out.returncode == 2, (args, out.stderr[-2000:])
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), out.stderr
    assert expected in lines[0], lines[0]
  assert os.listdir(tmp_path) == ["file"]  # nothing written

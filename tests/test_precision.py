"""Precision fixed at launch: ``sac.matmul_dtype='auto'`` resolves per
machine (bf16 on a CPU with native bf16 matmuls, f32 elsewhere), so a run
stores what it resolved to, and a resume that would resolve differently is
refused unless the dtype is set explicitly."""

import json

import pytest

from experiments.configs import sac
from mrn_jax import logger, train
from mrn_jax.rl import networks


def _config(matmul_dtype="auto"):
  """test_robustness.py's probe run (its programs come out of the suite's
  compilation cache), one chunk long."""
  config = sac.get_config("tiny")
  config.task, config.env_overrides.episode_length = "point_probe", 50
  config.num_train_steps, config.num_seed_steps = 100, 100
  config.log_frequency, config.eval_frequency = 100, 400
  config.checkpoint_frequency, config.num_eval_episodes = 200, 2
  config.replay_capacity, config.progress_bar = 1000, False
  config.sac.matmul_dtype = matmul_dtype
  return config


def test_a_run_stores_its_resolved_dtype_and_a_resume_must_resolve_alike(
    tmp_path, monkeypatch, capsys):
  workdir = str(tmp_path)
  monkeypatch.setattr(networks, "cpu_has_native_bf16", lambda: True)
  train.train(_config(), workdir)
  with open(tmp_path / "config.json") as f:
    assert json.load(f)["sac"]["matmul_dtype"] == "bfloat16"
  out = capsys.readouterr().out
  assert out.splitlines()[0] == ("update-to-data ratio 1 (SAC updates per env "
                                 "step): 1 per vectorised step of 1 env"), out
  assert "placement: 1 env over 1 of 1 device (cpu)" in out, out
  # The same workdir on a machine where 'auto' means float32.
  monkeypatch.setattr(networks, "cpu_has_native_bf16", lambda: False)
  with pytest.raises(logger.RunDirError) as refused:
    train.train(_config(), workdir)
  message = str(refused.value)
  assert "\n" not in message
  assert (f"workdir {workdir} holds a run of sac.matmul_dtype='bfloat16', and "
          "'auto' resolves to 'float32' on this machine") in message, message
  assert "--config.sac.matmul_dtype=bfloat16" in message, message
  # Set explicitly, the dtype is the user's: the same one, or another.
  for explicit in ("bfloat16", "float32"):
    train.train(_config(explicit), workdir)  # complete: nothing to train
    assert "is complete" in capsys.readouterr().out

"""Runs you can trust: kill/resume bit-identity, corrupted checkpoints, the
NaN/Inf guard, SIGTERM, the stall watchdog, bad input.

The kill chain drives ``python -m experiments.train`` on the probe task in
subprocesses (SIGKILL twice, SIGTERM once, a truncated checkpoint, then the
end) and compares the result leaf by leaf and row by row with an
uninterrupted run started alongside it.
"""

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import threading
import time

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from experiments.configs import sac
from mrn_jax import checkpoint, config as config_lib, logger, train
from mrn_jax import watchdog as wd_lib

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
STEPS = 1200

pytestmark = pytest.mark.xdist_group("robustness")


def _args(workdir, cache):
  return ["--config", "experiments/configs/sac.py:tiny", "--workdir", workdir,
          f"--compilation_cache={cache}", "--config.task=point_probe",
          "--config.env_overrides.episode_length=50",
          "--config.progress_bar=False", "--config.log_frequency=100",
          "--config.eval_frequency=300", "--config.checkpoint_frequency=300",
          "--config.num_seed_steps=100", "--config.replay_capacity=2000",
          "--config.num_eval_episodes=2", f"--config.num_train_steps={STEPS}"]


def _launch(workdir, cache):
  return subprocess.Popen(
      [sys.executable, "-m", "experiments.train", *_args(workdir, cache)],
      cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _logged_steps(workdir):
  try:
    return [int(r["step"]) for r in logger.read_metrics(workdir)]
  except (OSError, KeyError, ValueError):
    return []


def _signal_after_row(proc, workdir, step, signum, timeout=300):
  """Sends ``signum`` once metrics.csv has the row of ``step``."""
  deadline = time.monotonic() + timeout
  while time.monotonic() < deadline:
    if proc.poll() is not None:
      raise AssertionError(f"run ended before step {step}: "
                           f"{proc.stderr.read()[-2000:]}")
    if step in _logged_steps(workdir):
      proc.send_signal(signum)
      return proc.communicate(timeout=timeout)
    time.sleep(0.02)
  proc.kill()
  raise AssertionError(f"no row for step {step} within {timeout} s")


def _assert_same_run(a, b):
  """Final checkpoints equal leaf by leaf, metrics.csv equal row by row."""
  ckpt_a = checkpoint.Checkpointer(os.path.join(a, "checkpoints"))
  ckpt_b = checkpoint.Checkpointer(os.path.join(b, "checkpoints"))
  assert ckpt_a.steps()[-1] == ckpt_b.steps()[-1] == STEPS
  leaves_a, leaves_b = ckpt_a.restore_flat(), ckpt_b.restore_flat()
  assert sorted(leaves_a) == sorted(leaves_b)
  for k in leaves_a:
    np.testing.assert_array_equal(leaves_a[k], leaves_b[k], err_msg=k)
  rows_a, rows_b = logger.read_metrics(a), logger.read_metrics(b)
  assert [r["step"] for r in rows_a] == [r["step"] for r in rows_b]
  for ra, rb in zip(rows_a, rows_b):
    assert ra == rb, (ra["step"], {k: (ra.get(k), rb.get(k))
                                   for k in set(ra) | set(rb)
                                   if ra.get(k) != rb.get(k)})


def _data_file(step_dir):
  """The biggest file orbax reads the arrays from (``default/d/``; the
  per-process ``ocdbt.process_0/`` copy is not read back)."""
  data = os.path.join(step_dir, "default", "d")
  return max((os.path.join(data, f) for f in os.listdir(data)),
             key=os.path.getsize)


def _truncate_a_data_file(step_dir):
  path = _data_file(step_dir)
  with open(path, "r+b") as f:
    f.truncate(os.path.getsize(path) // 2)


def test_killed_terminated_and_corrupted_run_ends_bit_identical(tmp_path):
  cache, ref, run = (str(tmp_path / n) for n in ("cache", "ref", "run"))
  # The uninterrupted run goes alongside the first (killed) launch.
  reference = _launch(ref, cache)
  # 1. SIGKILL in the chunk after step 400 (resumes from 300, redoes 400).
  out, _ = _signal_after_row(_launch(run, cache), run, 400, signal.SIGKILL)
  # 2. SIGKILL right after the row of 600 is written: during (or just after)
  #    the checkpoint of 600.
  out, _ = _signal_after_row(_launch(run, cache), run, 600, signal.SIGKILL)
  assert "resuming from the checkpoint at step 300" in out
  # 3. SIGTERM (in the chunk after 700): a checkpoint at the next chunk
  #    boundary, off the checkpoint_frequency grid, and exit code 143.
  proc = _launch(run, cache)
  out, err = _signal_after_row(proc, run, 700, signal.SIGTERM)
  assert proc.returncode == 143, err[-2000:]
  assert "SIGTERM" in err and "checkpoint saved" in err
  saved = checkpoint.Checkpointer(os.path.join(run, "checkpoints")).steps()
  last_row = _logged_steps(run)[-1]
  assert saved[-1] == last_row and last_row % 300 != 0, (saved, last_row)
  # 4. Truncate a data file of that checkpoint: the relaunch warns, falls
  #    back to the previous one (600) and still ends bit-identical.
  _truncate_a_data_file(os.path.join(run, "checkpoints", str(saved[-1])))
  proc = _launch(run, cache)
  out, err = proc.communicate(timeout=600)
  assert proc.returncode == 0, err[-3000:]
  assert f"checkpoint {os.path.join(run, 'checkpoints')}/{saved[-1]} is " \
         "unreadable" in err
  assert "resuming from the checkpoint at step 600" in out
  assert os.path.isdir(os.path.join(run, "checkpoints", f"corrupt-{saved[-1]}"))
  out, err = reference.communicate(timeout=600)
  assert reference.returncode == 0, err[-3000:]
  _assert_same_run(ref, run)
  # The seed chunk produced no SAC losses: empty cells, not 0.
  row = logger.read_metrics(ref)[1]
  assert row["step"] == "100" and row["training/critic_loss"] == ""


# -- in-process runs -------------------------------------------------------

def _probe(**changes):
  c = sac.get_config("tiny")
  c.task = "point_probe"
  c.env_overrides.episode_length = 50
  c.num_train_steps = 800
  c.num_seed_steps = 100
  c.log_frequency = 100
  c.eval_frequency = 400
  c.checkpoint_frequency = 200
  c.num_eval_episodes = 2
  c.replay_capacity = 1000
  c.progress_bar = False
  for k, v in changes.items():
    c[k] = v
  return c


def test_nan_reward_stops_the_run_and_keeps_the_last_good_checkpoint(
    tmp_path, monkeypatch):
  insert = train.replay.insert

  def poisoned_insert(buffer, obs, action, next_obs, true_reward, reward,
                      *rest):
    # The environment's reward turns NaN from env step 450 on.
    nan = buffer.position + jnp.arange(obs.shape[0]) >= 450
    true_reward = jnp.where(nan, jnp.nan, true_reward)
    reward = jnp.where(nan, jnp.nan, reward)
    return insert(buffer, obs, action, next_obs, true_reward, reward, *rest)

  monkeypatch.setattr(train.replay, "insert", poisoned_insert)
  workdir = str(tmp_path)
  with pytest.raises(train.NonFiniteError) as e:
    train.train(_probe(), workdir)
  message = str(e.value)
  assert "non-finite values in steps 400-500" in message, message
  assert "training/critic_loss=nan" in message
  assert "last good checkpoint: step 400" in message
  ckpt = checkpoint.Checkpointer(os.path.join(workdir, "checkpoints"))
  assert ckpt.steps()[-1] == 400
  state = ckpt.restore_flat()
  assert all(np.isfinite(v).all() for v in state.values()
             if np.issubdtype(v.dtype, np.floating))
  # The bad row is logged for diagnosis; nothing after it.
  assert _logged_steps(workdir)[-1] == 500


def test_watchdog_dumps_stacks_of_a_chunk_blocked_in_xla(tmp_path,
                                                         monkeypatch):
  fired, release = [], threading.Event()
  chunk = train.Trainer._chunk

  def stalling_chunk(self, ts):
    def stall(step):
      if int(step) == 300:
        release.wait(120)  # blocks the XLA program, not Python code
    jax.debug.callback(stall, ts.env_steps)
    return chunk(self, ts)

  def fake_exit(code):
    fired.append(code)
    release.set()

  monkeypatch.setattr(train.Trainer, "_chunk", stalling_chunk)
  monkeypatch.setattr(wd_lib, "exit_process", fake_exit)
  workdir = str(tmp_path)
  start = time.monotonic()
  train.train(_probe(num_train_steps=400, watchdog_min_s=2.0,
                     watchdog_factor=5.0), workdir)
  assert fired == [75]  # the exit code the README and the CLI promise
  assert time.monotonic() - start < 100
  text = open(os.path.join(workdir, "stall-300.txt")).read()
  assert "train chunk of steps 300-400" in text
  assert "== Python stacks (all threads) ==" in text
  assert "in train" in text  # the main thread, waiting on XLA
  assert "Thread 0x" in text  # faulthandler's thread headers
  native = text.split("== native stacks (gdb) ==", 1)[1]
  if shutil.which("gdb") and shutil.which("timeout"):
    # gdb's backtrace of every thread: thread headers and numbered frames
    assert f"(process {os.getpid()}) detached" in native, native[-2000:]
    assert "LWP" in native and re.search(r"^#0 ", native, re.M), native[:2000]
    assert len(re.findall(r"^Thread \d+ ", native, re.M)) > 1, native[:2000]
  else:
    assert "gdb not found" in native


def test_watchdog_deadlines_follow_the_median_per_kind():
  wd = wd_lib.Watchdog("/nonexistent", factor=20, min_s=600, exit=None)
  try:
    assert wd.deadline("chunk:update") == 20 * 600
    assert wd.deadline("compile") == max(20 * 600, wd_lib.COMPILE_S)
    wd.history["chunk:update"].extend([100.0, 50.0, 40.0])
    assert wd.deadline("chunk:update") == 20 * 50
    wd.history["eval"].extend([1.0])
    assert wd.deadline("eval") == 600
  finally:
    wd.stop()
  assert not wd_lib.Watchdog("/x", factor=0, min_s=600).enabled


def test_feedback_deadline_counts_only_the_sessions():
  """Steps between sessions return at once; timing them filled the
  history with zeros, so a first SURF session of 10 minutes hit the floor
  deadline (watchdog_min_s) and the run was killed at every relaunch."""
  import types
  from mrn_jax import pbrl_phases
  schedule = types.SimpleNamespace(unsup_end=1000,
                                   config=sac.get_config("tiny"))
  schedule.config.reward.num_interact = 500
  pbrl = types.SimpleNamespace(
      waits_for_human=False,
      session_due=lambda step: pbrl_phases.RewardPhases.session_due(
          schedule, step))
  trainer = types.SimpleNamespace(pbrl=pbrl)
  wd = wd_lib.Watchdog("/nonexistent", factor=20, min_s=600, exit=None)
  try:
    for step in range(0, 3000, 250):
      with train._feedback_watch(trainer, wd, step):  # pylint: disable=protected-access
        pass
    assert len(wd.history["feedback"]) == 4  # 1000, 1500, 2000, 2500
    assert wd.deadline("feedback") == 600
    assert [pbrl.session_due(s) for s in (750, 1000, 1250, 1500)] == [
        False, True, False, True]
  finally:
    wd.stop()


# -- checkpoints and bad input (no compile) --------------------------------

def _tree(n):
  return {"a": jnp.arange(4.0) + n, "empty": jnp.zeros((0, 2)),
          "n": jnp.array(n, jnp.int32), "big": jnp.ones((500, 3)) * n}


@pytest.mark.parametrize("damage", ["truncate_data", "truncate_metadata",
                                    "flip_data"])
def test_damaged_latest_checkpoint_falls_back_to_the_previous(tmp_path,
                                                              damage):
  directory = str(tmp_path / "ckpt")
  ckpt = checkpoint.Checkpointer(directory)
  ckpt.save(10, _tree(1))
  ckpt.save(20, _tree(2))
  latest = os.path.join(directory, "20")
  if damage == "truncate_metadata":
    path = os.path.join(latest, "_CHECKPOINT_METADATA")
    with open(path, "r+b") as f:
      f.truncate(os.path.getsize(path) // 2)
  elif damage == "truncate_data":
    _truncate_a_data_file(latest)
  else:
    path = _data_file(latest)
    raw = bytearray(open(path, "rb").read())
    raw[len(raw) // 2] ^= 0xFF
    open(path, "wb").write(bytes(raw))
  warnings = []
  again = checkpoint.Checkpointer(directory, warn=warnings.append)
  restored = again.restore_latest(_tree(0))
  assert int(restored["n"]) == 1 and again.restored_step == 10
  assert len(warnings) == 1 and "20 is unreadable" in warnings[0]
  assert sorted(os.listdir(directory)) == ["10", "corrupt-20"]
  again.save(20, _tree(3))  # the run goes on and saves over the gap
  assert int(checkpoint.Checkpointer(directory).restore_latest(
      _tree(0))["n"]) == 3


def test_checkpoint_of_another_config_names_the_leaf(tmp_path):
  ckpt = checkpoint.Checkpointer(str(tmp_path))
  ckpt.save(10, _tree(1))
  other = {**_tree(0), "big": jnp.ones((600, 3))}
  with pytest.raises(checkpoint.CheckpointError, match=r"\['big'\] \(500, 3\)"):
    checkpoint.Checkpointer(str(tmp_path)).restore_latest(other)
  assert checkpoint.Checkpointer(str(tmp_path)).steps() == [10]  # untouched


def test_checkpoint_of_a_newer_format_is_refused(tmp_path):
  ckpt = checkpoint.Checkpointer(str(tmp_path))
  ckpt.save(10, _tree(1))
  path = tmp_path / "10" / "_CHECKPOINT_METADATA"
  meta = json.loads(path.read_text())
  meta["custom_metadata"]["mrn_jax_format"] = checkpoint.FORMAT + 1
  path.write_text(json.dumps(meta))
  with pytest.raises(checkpoint.CheckpointError, match="newer than this"):
    checkpoint.Checkpointer(str(tmp_path)).restore_latest(_tree(0))


def test_workdir_of_another_config_is_refused_before_anything_runs(tmp_path):
  workdir = str(tmp_path)
  logger.check_workdir(workdir, _probe())  # empty: fine
  with open(os.path.join(workdir, "config.json"), "w") as f:
    f.write(_probe(seed=3).to_json_best_effort())
  logger.check_workdir(workdir, _probe(seed=3, num_train_steps=5000))
  # A buffer sized by num_train_steps (replay_capacity = 0) pins it.
  sized = _probe(seed=3, replay_capacity=0)
  with open(os.path.join(workdir, "config.json"), "w") as f:
    f.write(sized.to_json_best_effort())
  longer = _probe(seed=3, replay_capacity=0, num_train_steps=5000)
  with pytest.raises(logger.RunDirError, match=r"replay_capacity=0 \(the "
                     "replay buffer holds num_train_steps transitions\)"):
    train.train(longer, workdir)
  with open(os.path.join(workdir, "config.json"), "w") as f:
    f.write(_probe(seed=3).to_json_best_effort())
  with pytest.raises(logger.RunDirError, match="seed=0 here, 3 there"):
    train.train(_probe(), workdir)
  assert os.listdir(workdir) == ["config.json"]  # nothing else written


def test_unwritable_workdir_is_refused(tmp_path):
  blocker = tmp_path / "file"
  blocker.write_text("x")
  with pytest.raises(logger.RunDirError, match="not a directory"):
    logger.check_workdir(str(blocker), _probe())
  with pytest.raises(logger.RunDirError, match="not writable"):
    logger.check_workdir(str(blocker / "run"), _probe())


@pytest.mark.parametrize("field, value, expected", [
    ("watchdog_factor", -1.0, "config.watchdog_factor"),
    ("watchdog_min_s", float("nan"), "config.watchdog_min_s"),
])
def test_bad_watchdog_fields(field, value, expected):
  with pytest.raises(config_lib.ConfigError, match=expected):
    config_lib.validate(_probe(**{field: value}))


def test_partial_last_csv_row_is_dropped_on_resume(tmp_path):
  path = tmp_path / "metrics.csv"
  path.write_text("step,a,b\n0,1.0,\n100,2.0,3.0\n200,4.")
  fields, rows = logger._read_rows(str(path), resume_step=1000)
  assert fields == ["step", "a", "b"]
  assert [r["step"] for r in rows] == ["0", "100"] and rows[0]["b"] == ""

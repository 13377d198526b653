"""Runs you can trust: kill/resume bit-identity, corrupted checkpoints, the
NaN/Inf guard (exit 1), SIGTERM and SIGINT (exit 143, 130), the stall
watchdog, bad input.

The kill chain drives ``python -m experiments.train`` on the probe task in
subprocesses (SIGKILL twice, SIGTERM once, a truncated checkpoint, then the
end) and compares the result leaf by leaf and row by row with an
uninterrupted run started alongside it; a second chain does the same for
MRN across feedback sessions and bilevel steps (SIGKILL, then SIGINT).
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

import cli_runs
import test_seeds

from experiments.configs import sac
from mrn_jax import checkpoint, config as config_lib, logger, replay, runner
from mrn_jax import train
from mrn_jax.offpolicy import trainer as offpolicy_trainer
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


def _launch_mrn(workdir, steps):
  """``mrn-train`` on tests/test_seeds.py's MRN probe config (whose programs
  other tests compile into the test run's cache) for ``steps`` steps, a
  checkpoint and an evaluation every 100, a 600-transition buffer whatever
  ``steps``: sessions at 200, 300 and 400 (5, 5 and 2 labels), two bilevel
  steps in each 100-step chunk from 200 to 400."""
  changes = {**test_seeds.PROBE_CHANGES, "num_train_steps": steps,
             "replay_capacity": 600, "checkpoint_frequency": 100,
             "eval_frequency": 100}
  return subprocess.Popen(
      [sys.executable, "-m", "experiments.train", "--config",
       "experiments/configs/mrn.py:probe", "--workdir", workdir,
       cli_runs.cache_flag(), *[f"--config.{k}={v}" for k, v in
                                changes.items()]],
      cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def test_pbrl_run_killed_and_interrupted_matches_the_uninterrupted_run(
    tmp_path):
  """MRN on the probe, 600 steps: SIGKILL once the checkpoint of step 300
  is on disk (5 labels, ψ trained by a session and moved by bilevel steps;
  the relaunch resumes from it and redoes the session at 300), then SIGINT
  at the row of 400 (before or after the session at 400, the bilevel steps
  after it): exit 130 with a checkpoint at the chunk boundary where it
  stopped (400 or 500). That checkpoint equals an uninterrupted 500-step
  run's at the same step leaf by leaf (ψ and its Adam state, the labelled
  pairs, SAC, the buffer, the keys), and the rows up to it equal that run's
  rows, labels and bilevel steps included.

  The uninterrupted run launches first, the killed run once it has
  compiled, so the killed run's launches load its programs from the cache.
  """
  ref, run = str(tmp_path / "ref"), str(tmp_path / "run")
  reference = _launch_mrn(ref, 500)  # keeps the checkpoints of 400 and 500
  deadline = time.monotonic() + 600
  while 0 not in _logged_steps(ref):  # compiled, evaluated at step 0
    assert reference.poll() is None and time.monotonic() < deadline, (
        reference.communicate()[1][-3000:])
    time.sleep(0.1)
  proc = _launch_mrn(run, 600)
  while not os.path.isdir(os.path.join(run, "checkpoints", "300")):
    assert proc.poll() is None and time.monotonic() < deadline, (
        proc.communicate()[1][-3000:])
    time.sleep(0.02)  # orbax renames the finished checkpoint to "300"
  proc.kill()  # SIGKILL
  proc.wait()
  proc = _launch_mrn(run, 600)
  out, err = _signal_after_row(proc, run, 400, signal.SIGINT)
  assert proc.returncode == 130, err[-3000:]
  resumed = int(re.search(r"resuming from the checkpoint at step (\d+)",
                          out).group(1))
  assert resumed >= 300, out[-2000:]
  assert "SIGINT" in err and "checkpoint saved" in err, err[-2000:]
  stop = _logged_steps(run)[-1]
  saved = checkpoint.Checkpointer(os.path.join(run, "checkpoints")).steps()
  assert saved[-1] == stop and stop in (400, 500), (saved, stop)
  _, err = reference.communicate(timeout=600)
  assert reference.returncode == 0, err[-3000:]
  leaves_ref = checkpoint.Checkpointer(
      os.path.join(ref, "checkpoints")).restore_flat(stop)
  leaves = checkpoint.Checkpointer(
      os.path.join(run, "checkpoints")).restore_flat(stop)
  assert sorted(leaves) == sorted(leaves_ref)
  for k in leaves:
    np.testing.assert_array_equal(leaves[k], leaves_ref[k], err_msg=k)
  rows = logger.read_metrics(run)
  rows_ref = logger.read_metrics(ref)[:len(rows)]
  assert [int(r["step"]) for r in rows] == list(range(0, stop + 1, 100))
  for r, r_ref in zip(rows, rows_ref):
    assert r == r_ref, (r["step"], {k: (r.get(k), r_ref.get(k))
                                    for k in set(r) | set(r_ref)
                                    if r.get(k) != r_ref.get(k)})
  # The sessions (logged a row later) and the bilevel steps per chunk.
  assert [r["pbrl/total_feedback"] for r in rows[2:]] == [
      "0.0", "5.0", "10.0", "12.0"][:len(rows) - 2]
  assert [r["meta/steps"] for r in rows[2:]] == [
      "0.0", "1.0", "2.0", "0.0"][:len(rows) - 2]


# -- in-process runs -------------------------------------------------------

# The in-process runs' changes to sac.py:tiny.
_PROBE = {"task": "point_probe", "env_overrides.episode_length": 50,
          "num_train_steps": 800, "num_seed_steps": 100, "log_frequency": 100,
          "eval_frequency": 400, "checkpoint_frequency": 200,
          "num_eval_episodes": 2, "replay_capacity": 1000,
          "progress_bar": False}


def _probe(**changes):
  c = sac.get_config("tiny")
  c.env_overrides.episode_length = _PROBE["env_overrides.episode_length"]
  for k, v in {**_PROBE, **changes}.items():
    if k != "env_overrides.episode_length":
      c[k] = v
  return c


_cli_main = cli_runs.run_cli


def test_nan_reward_stops_the_run_and_keeps_the_last_good_checkpoint(
    tmp_path, monkeypatch):
  insert = replay.insert

  def poisoned_insert(buffer, obs, action, next_obs, true_reward, reward,
                      *rest, **options):
    # The environment's reward turns NaN from env step 450 on.
    nan = buffer.position + jnp.arange(obs.shape[0]) >= 450
    true_reward = jnp.where(nan, jnp.nan, true_reward)
    reward = jnp.where(nan, jnp.nan, reward)
    return insert(buffer, obs, action, next_obs, true_reward, reward, *rest,
                  **options)

  monkeypatch.setattr(replay, "insert", poisoned_insert)
  workdir = str(tmp_path)
  # Through the CLI (in this process, so the poisoned insert holds), with
  # _probe()'s config: exit 1 and the trainer's message in one line.
  code, _, err = _cli_main(
      "--config", "experiments/configs/sac.py:tiny", "--workdir", workdir,
      cli_runs.cache_flag(),
      *[f"--config.{k}={v}" for k, v in _PROBE.items()])
  assert code == 1, err[-3000:]
  message = err.strip().splitlines()[-1]
  assert message.startswith("error: non-finite values in steps 400-500"), (
      err[-3000:])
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
  chunk = offpolicy_trainer.Trainer._chunk

  def stalling_chunk(self, ts):
    def stall(step):
      if int(step) == 300:
        release.wait(120)  # blocks the XLA program, not Python code
    jax.debug.callback(stall, ts.env_steps)
    return chunk(self, ts)

  def fake_exit(code):
    fired.append(code)
    release.set()

  monkeypatch.setattr(offpolicy_trainer.Trainer, "_chunk", stalling_chunk)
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
  from mrn_jax import reward_phases
  schedule = types.SimpleNamespace(unsup_end=1000,
                                   config=sac.get_config("tiny"))
  schedule.config.reward.num_interact = 500
  pbrl = types.SimpleNamespace(
      waits_for_human=False,
      session_due=lambda step: reward_phases.RewardPhases.session_due(
          schedule, step))
  trainer = types.SimpleNamespace(reward_phases=pbrl)
  wd = wd_lib.Watchdog("/nonexistent", factor=20, min_s=600, exit=None)
  try:
    for step in range(0, 3000, 250):
      with runner._feedback_watch(trainer, wd, step):  # pylint: disable=protected-access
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

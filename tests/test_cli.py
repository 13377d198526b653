"""End to end through the CLI: a SAC run on the probe writes its run
directory, a second launch on the same workdir resumes from the checkpoint, and bad input
(a table of them) fails in one line before anything is compiled."""

import csv
import json
import os
import socket
import subprocess
import sys
import time

import pytest

import cli_runs


ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _cli(*args, timeout=900):
  cmd = [sys.executable, "-m", "experiments.train", *args]
  return subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True,
                        timeout=timeout, check=False)


def _rows(workdir):
  with open(os.path.join(workdir, "metrics.csv")) as f:
    return list(csv.DictReader(f))


# The probe's run, in this process, with the test run's compilation cache
# (tests/conftest.py): the two tests below compile the same programs once.
_CACHE = cli_runs.cache_flag()
PROBE_RUN = ["--config", "experiments/configs/sac.py:tiny", _CACHE,
             "--config.task=point_probe",
             "--config.env_overrides.episode_length=50",
             "--config.progress_bar=False", "--config.log_frequency=100",
             "--config.eval_frequency=200", "--config.checkpoint_frequency=100",
             "--config.num_seed_steps=100", "--config.replay_capacity=1000"]


def test_sac_cli_run_writes_the_run_directory(tmp_path):
  workdir = str(tmp_path / "run")
  start = time.perf_counter()
  code, out, err = cli_runs.run_cli(*PROBE_RUN, "--workdir", workdir,
                                    "--config.num_train_steps=200")
  elapsed = time.perf_counter() - start
  assert code == 0, err[-3000:]
  assert "true return" in out
  rows = _rows(workdir)
  assert [int(r["step"]) for r in rows] == [0, 100, 200]
  # Updates start once more than num_seed_steps (100) transitions are stored:
  # in the chunk of steps 100-199, every iteration but the first.
  assert float(rows[-1]["training/updates_fraction"]) == pytest.approx(0.99)
  assert float(rows[-1]["training/critic_loss"]) > 0
  assert rows[-1]["eval/episode_return"] != ""
  config = json.load(open(os.path.join(workdir, "config.json")))
  assert config["algo"] == "sac" and config["task"] == "point_probe"
  assert os.listdir(os.path.join(workdir, "tb"))
  assert sorted(os.listdir(os.path.join(workdir, "checkpoints"))) == [
      "100", "200"]
  # time/wall_s: each row's own seconds (start-up, evaluations and
  # checkpoints too), so they add up to the run's wall time: more than its
  # train chunks alone, less than the whole call.
  wall = [float(r["time/wall_s"]) for r in rows]
  chunks = sum(100 / float(r["training/steps_per_s"]) for r in rows[1:])
  assert min(wall) > 0 and chunks < sum(wall) <= elapsed, (wall, chunks)


def test_relaunch_resumes_from_the_checkpoint(tmp_path):
  workdir = str(tmp_path / "run")
  common = [*PROBE_RUN, "--workdir", workdir]
  code, _, err = cli_runs.run_cli(*common, "--config.num_train_steps=200")
  assert code == 0, err[-3000:]
  before = _rows(workdir)
  # checkpoints_kept may change on a resume: the relaunch keeps 3, not 2.
  code, out, err = cli_runs.run_cli(*common, "--config.num_train_steps=400",
                                    "--config.checkpoints_kept=3")
  assert code == 0, err[-3000:]
  assert "resuming from the checkpoint at step 200" in out, out[-2000:]
  assert sorted(os.listdir(os.path.join(workdir, "checkpoints"))) == [
      "200", "300", "400"]
  rows = _rows(workdir)
  steps = [int(r["step"]) for r in rows]
  assert steps == [0, 100, 200, 300, 400], steps  # resumed at 200
  # Rows 0-200 are the first run's, timings included (a retraining from
  # step 0 writes the same values but not the same steps/s).
  assert [{k: r.get(k, "") for k in before[0]} for r in rows[:3]] == before
  assert before[1]["training/steps_per_s"]


# -- bad input: one line on stderr, exit 2, before anything is compiled ----

SAC, PEBBLE, MRN = (f"experiments/configs/{name}.py:tiny"
                    for name in ("sac", "pebble", "mrn"))
HUMAN = ["--config", PEBBLE, "--config.reward.teacher=human"]


_main = cli_runs.run_cli


def _file(tmp_path):
  (tmp_path / "file").write_text("x")
  return ["--workdir", str(tmp_path / "file")]


def _config_json(tmp_path, text):
  (tmp_path / "run").mkdir()
  (tmp_path / "run" / "config.json").write_text(text)
  return ["--workdir", str(tmp_path / "run")]


def _other_run(tmp_path):
  from experiments.configs import sac
  other = sac.get_config("tiny")
  other.seed = 3
  return _config_json(tmp_path, other.to_json_best_effort())


def _checkpoint(tmp_path, newer=False):
  """A run directory whose checkpoint is not this config's state (or of a
  format newer than this mrn_jax's)."""
  import jax.numpy as jnp
  from mrn_jax import checkpoint
  directory = tmp_path / "run" / "checkpoints"
  checkpoint.Checkpointer(str(directory)).save(500, {"a": jnp.zeros(3)})
  if newer:
    path = directory / "500" / "_CHECKPOINT_METADATA"
    meta = json.loads(path.read_text())
    meta["custom_metadata"]["mrn_jax_format"] = checkpoint.FORMAT + 1
    path.write_text(json.dumps(meta))
  return ["--workdir", str(tmp_path / "run")]


def _labels(tmp_path, text):
  (tmp_path / "run").mkdir()
  (tmp_path / "run" / "labels.jsonl").write_text(text)
  return ["--workdir", str(tmp_path / "run")]


def _taken_port(tmp_path, sockets):
  del tmp_path
  s = socket.socket()
  s.bind(("127.0.0.1", 0))
  s.listen()
  sockets.append(s)
  return [f"--config.human.port={s.getsockname()[1]}"]


def _no_gl(monkeypatch):
  from mrn_jax import render

  def no_context(*args, **kwargs):
    raise ImportError("libEGL.so.1: cannot open shared object file")
  monkeypatch.setattr(render.scene.mujoco, "Renderer", no_context)


# (id, arguments, extra arguments from tmp_path (or None), exit code, the
# message's part). Every row fails before compiling.
BAD_INPUTS = [
    # config fields
    ("batch_size", ["--config", SAC, "--config.batch_size=-3"], None, 2,
     "config.batch_size: must be a positive integer, got -3"),
    ("task", ["--config", SAC, "--config.task=nope"], None, 2,
     "config.task: unknown task 'nope'; registered tasks: acrobot_swingup"),
    ("algo", ["--config", SAC, "--config.algo=sacc"], None, 2,
     "config.algo: unknown algorithm 'sacc'"),
    ("teacher", ["--config", MRN, "--config.reward.teacher=persn"], None, 2,
     "config.reward.teacher"),
    ("video_frequency", ["--config", SAC, "--config.video_frequency=7"],
     None, 2, "config.video_frequency: must be 0 (no videos) or a"),
    ("video_of_a_probe", ["--config", SAC, "--config.task=point_probe",
                          "--config.video_frequency=500"], None, 2,
     "config.video_frequency: 'point_probe' is a probe"),
    ("video_width", ["--config", SAC, "--config.video_frequency=500",
                     "--config.video_width=95"], None, 2,
     "config.video_width: H.264 needs even sizes, got 95"),
    ("matmul_dtype", ["--config", SAC, "--config.sac.matmul_dtype=f16"],
     None, 2, "config.sac.matmul_dtype: unknown dtype 'f16'"),
    ("human_port_range", [*HUMAN, "--config.human.port=70000"], None, 2,
     "config.human.port: must be 0 (any free port) or a port number"),
    ("human_seeds", [*HUMAN, "--config.num_seeds=2"], None, 2,
     "config.num_seeds: reward.teacher='human' labels one seed's"),
    # CLI flags
    ("unknown_flag", ["--config", SAC, "--bogus"], None, 2,
     "Unknown command line flag 'bogus'"),
    ("config_file", ["--config", "experiments/configs/nope.py:tiny"], None, 2,
     "nope.py"),
    ("config_field", ["--config", SAC, "--config.foo=1"], None, 2,
     "unknown config field 'foo' in --config.foo=1"),
    ("config_value", ["--config", SAC, "--config.batch_size=abc"], None, 2,
     "--config.batch_size"),
    ("positional", ["--config", SAC, "extra"], None, 2,
     "unexpected arguments: ['extra']"),
    ("process_id", ["--config", SAC, "--coordinator=127.0.0.1:1",
                    "--num_processes=2", "--process_id=2"], None, 2,
     "--process_id=2 is not in 0..1"),
    # run directories
    ("workdir_file", ["--config", SAC], _file, 2, "is not a directory"),
    ("workdir_other_config", ["--config", SAC], _other_run, 2,
     "holds a run of another config (seed=0 here, 3 there"),
    ("workdir_config_json", ["--config", SAC],
     lambda p: _config_json(p, "{not json"), 2, "config.json is unreadable"),
    # checkpoints
    ("checkpoint_other_state", ["--config", SAC, "--config.task=point_probe"],
     _checkpoint, 2, "does not match this run's state"),
    ("checkpoint_newer_format", ["--config", SAC, "--config.task=point_probe"],
     lambda p: _checkpoint(p, newer=True), 2, "newer than this mrn_jax's"),
    # label files (a person's run)
    ("labels_damaged", HUMAN, lambda p: _labels(
        p, '{"session": 0, "pair": 0, "label": "left"}\nnot json\n'
        '{"session": 0, "pair": 1, "label": "left"}\n'), 2,
     "labels.jsonl:2: "),
    ("labels_bad_value", HUMAN, lambda p: _labels(
        p, '{"session": 0, "pair": 0, "label": "better"}\n'
        '{"session": 0, "pair": 1, "label": "left"}\n'), 2,
     "labels.jsonl:1: label must be one of left, right, equal, skip"),
    # the machine
    ("human_port_taken", HUMAN, "port", 2,
     "config.human.port: 127.0.0.1:"),
    ("no_gl_for_videos", ["--config", SAC, "--config.video_frequency=500"],
     "no_gl", 2, "cannot create an off-screen OpenGL context"),
    ("no_gl_for_a_person", HUMAN, "no_gl", 2,
     "cannot create an off-screen OpenGL context"),
]


@pytest.mark.parametrize("args, extra, code, message",
                         [row[1:] for row in BAD_INPUTS],
                         ids=[row[0] for row in BAD_INPUTS])
def test_bad_inputs_fail_in_one_line_before_compiling(
    tmp_path, monkeypatch, args, extra, code, message):
  """``mrn-train`` with a bad input: exit ``code``, one ``error:`` line that
  says ``message``, nothing compiled, no run directory made."""
  sockets = []
  if extra == "port":
    extra = lambda p: _taken_port(p, sockets)
  elif extra == "no_gl":
    _no_gl(monkeypatch)
    extra = None
  more = [] if extra is None else extra(tmp_path)
  if "--workdir" not in more:
    more += ["--workdir", str(tmp_path / "run")]
  before = sorted(os.listdir(tmp_path))
  try:
    got, out, err = _main(*args, *more, "--compilation_cache=",
                          "--config.progress_bar=False")
  finally:
    for s in sockets:
      s.close()
  lines = err.strip().splitlines()
  assert got == code, (got, out[-2000:], err[-3000:])
  assert len(lines) == 1 and lines[0].startswith("error: "), err
  assert message in lines[0], lines[0]
  assert "compiling" not in out, out
  if "run" not in before:  # a bad input makes no run directory
    assert not os.path.exists(tmp_path / "run") or not os.listdir(
        tmp_path / "run"), os.listdir(tmp_path / "run")


def test_an_unreachable_coordinator_fails_in_one_line(tmp_path):
  """``--coordinator`` that nobody serves: one line and exit 2 once
  ``--coordinator_timeout`` has passed (jax.distributed would abort the
  process from C++ after minutes)."""
  with socket.socket() as s:
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]  # free, and nobody listens on it
  out = _cli("--config", SAC, "--workdir", str(tmp_path / "run"),
             "--compilation_cache=", f"--coordinator=127.0.0.1:{port}",
             "--num_processes=2", "--process_id=1",
             "--coordinator_timeout=1", timeout=120)
  lines = out.stderr.strip().splitlines()
  assert out.returncode == 2, out.stderr[-3000:]
  assert len(lines) == 1, out.stderr[-3000:]
  assert lines[0].startswith(f"error: cannot reach the coordinator "
                             f"127.0.0.1:{port}"), lines[0]


def test_the_first_line_states_the_update_to_data_ratio(tmp_path):
  """The run's first console line names the ratio (off-policy algorithms).
  The workdir is a file, so the run stops after that line, before anything
  is compiled."""
  workdir = tmp_path / "a_file"
  workdir.write_text("")
  code, out, err = _main("--config", SAC, "--workdir", str(workdir),
                         "--config.update_to_data=0.5", "--config.num_envs=2")
  assert code == 2 and "is not a directory" in err, err
  assert out.splitlines()[0].startswith("mrn_jax: sac on cheetah_run"), out
  assert ", update-to-data ratio 0.5, workdir " in out.splitlines()[0], out

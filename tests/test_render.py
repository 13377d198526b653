"""Rendering: frames, cameras, annotations, H.264 MP4s, and ``mrn-render`` on
a tiny cheetah_run run (64×48 frames, 10-step episodes)."""

import json
import os

import jax
import numpy as np
import pytest

from experiments import render as render_cli
from experiments.configs import sac
from mrn_jax import checkpoint, envs, logger, render, runner, seeds, train

pytestmark = pytest.mark.xdist_group("render")
SMALL = dict(width=64, height=48)
EPISODE_LENGTH = 10


def _qpos0(task):
  return np.array(envs.make(task).mj_model.qpos0)


def _body_mask(frame):
  """Pixels of the DMC bodies' orange ``self`` material."""
  r, g, b = (frame[..., i].astype(int) for i in range(3))
  return (r > 120) & (r > b + 60) & (g > 50)


def test_frames_have_the_shape_and_are_not_blank():
  qpos = np.stack([_qpos0("cheetah_run")] * 2)
  qpos[1, 3:] += 0.6  # bend every joint
  video = render.frames("cheetah_run", qpos, **SMALL)
  assert video.shape == (2, 48, 64, 3) and video.dtype == np.uint8
  assert video[0].std() > 10 and _body_mask(video[0]).sum() > 20
  assert np.abs(video[0].astype(int) - video[1]).sum() > 0  # another pose


@pytest.mark.parametrize("task", ["walker_walk", "quadruped_walk"])
def test_the_tracking_camera_follows_the_body(task):
  at_origin = _qpos0(task)
  moved = at_origin.copy()
  moved[0] += 5.0  # walker's rootx, quadruped's free joint x: 5 m on
  video = render.frames(task, np.stack([at_origin, moved]), **SMALL)
  masks = [_body_mask(f) for f in video]
  assert masks[0].sum() > 30
  assert abs(masks[1].sum() - masks[0].sum()) < 0.2 * masks[0].sum()
  centroids = [np.argwhere(m).mean(0) for m in masks]
  assert np.abs(centroids[0] - centroids[1]).max() < 3  # pixels


def test_no_gl_context_says_what_to_install(monkeypatch):
  def no_context(*args, **kwargs):
    raise ImportError("libEGL.so.1: cannot open shared object file")

  monkeypatch.setattr(render.scene.mujoco, "Renderer", no_context)
  with pytest.raises(render.RenderError, match="apt-get install libegl1"):
    render.frames("cheetah_run", _qpos0("cheetah_run")[None], width=62,
                  height=46)  # a size no other test caches


def test_metaworld_frames_show_the_hand_the_box_and_the_goal():
  env = envs.make("button-press")
  reset = np.array(env.mj_model.qpos0)
  reset[:7] = np.asarray(env.settled_hand[0])[:7]
  qpos = np.stack([reset] * 2)  # the arm at its reset pose, in view
  qpos[1, 1:4] += (0.1, -0.1, 0.1)  # the arm's joints j1..j3
  still, hand_moved = render.frames("button-press", qpos, **SMALL)
  assert np.abs(still.astype(int) - hand_moved).sum() > 1000
  box_moved = render.frames("button-press", qpos[:1], body_pos=(0.1, 0.9, 0.115),
                            **SMALL)[0]
  assert np.abs(still.astype(int) - box_moved).sum() > 1000
  with_goal = render.frames("button-press", qpos[:1], goal=(0.0, 0.6, 0.1),
                            **SMALL)[0]
  assert np.abs(still.astype(int) - with_goal).sum() > 100
  # The cached scene goes back to the model's own box position.
  again = render.frames("button-press", qpos[:1], **SMALL)[0]
  np.testing.assert_array_equal(again, still)


def test_annotate_writes_text_on_each_frame():
  video = render.frames("cheetah_run", np.stack([_qpos0("cheetah_run")] * 3),
                        width=160, height=120)
  same = render.annotate(video, ["return 12.3", "success no"])
  assert same.shape == video.shape
  assert all((same[i] != video[i]).any() for i in range(3))
  per_frame = render.annotate(video, [["a"], ["b"], ["return 99999.9"]])
  assert (per_frame[0] != per_frame[2]).any()
  with pytest.raises(ValueError, match="lists of lines"):
    render.annotate(video, [["a"], ["b"]])


def test_mp4_is_h264_and_keeps_its_frames(tmp_path):
  rng = np.random.default_rng(0)
  video = rng.integers(0, 255, (7, 47, 63, 3), dtype=np.uint8)  # odd sizes
  path = render.write_video(video, str(tmp_path / "v" / "x.mp4"), fps=20)
  info = render.video_info(path)
  assert info["codec"].startswith("h264"), info
  assert info["frames"] == 7 and info["size"] == (64, 48), info
  assert info["fps"] == 20
  head = open(path, "rb").read()
  assert head[4:8] == b"ftyp" and b"avc1" in head  # ISO MP4, H.264 track
  with pytest.raises(ValueError, match="no frames"):
    render.write_video([], str(tmp_path / "empty.mp4"), fps=20)


def test_segment_pair_videos_writes_two_mp4s(tmp_path):
  qpos = np.stack([_qpos0("cheetah_run")] * 4)
  paths = render.segment_pair_videos("cheetah_run", qpos, qpos + 0.3,
                                     str(tmp_path), "pair3", fps=40, **SMALL)
  assert [os.path.basename(p) for p in paths] == ["pair3_0.mp4", "pair3_1.mp4"]
  assert [render.video_info(p)["frames"] for p in paths] == [4, 4]


def test_episode_lines_show_the_return_and_success():
  lines = render.episode_lines(np.array([0.5, 1.25]), np.array([0.0, 1.0]),
                               ["sac"])
  assert lines == [["sac", "return 0.5", "success no"],
                   ["sac", "return 1.2", "success yes"]]
  assert render.episode_lines(np.array([2.0]), None) == [["return 2.0"]]


def _tiny_config(**changes):
  config = sac.get_config("tiny")
  config.num_envs = 1
  config.num_train_steps = 20
  config.num_seed_steps = 10
  config.log_frequency = 10
  config.eval_frequency = 20
  config.batch_size = 8
  config.sac.hidden_dim = 16
  config.env_overrides.episode_length = EPISODE_LENGTH
  config.progress_bar = False
  for key, value in changes.items():
    config[key] = value
  return config


def _write_run(workdir, config, steps=(10, 20)):
  """A run directory as ``mrn-train`` leaves it: ``config.json`` written by
  the trainer's logger and checkpoints of its ``TrainState`` by its
  Checkpointer, filled with random numbers, different per seed (training
  would add compile minutes and test nothing more here). Returns the
  trainer and the state saved at the last step."""
  trainer = train.make_trainer(config)
  abstract = render_cli._abstract_state(trainer)  # pylint: disable=protected-access
  rng = np.random.default_rng(1)

  def fill(s):
    if np.issubdtype(s.dtype, np.floating):
      return (0.1 * rng.standard_normal(s.shape)).astype(s.dtype)
    return np.zeros(s.shape, s.dtype)

  states = [jax.tree.map(fill, abstract) for _ in range(trainer.num_seeds)]
  state = states[0] if trainer.num_seeds == 1 else seeds.stack(states)
  logger.RunLogger(workdir, config, config.num_train_steps, False).close()
  ckpt = checkpoint.Checkpointer(os.path.join(workdir, "checkpoints"))
  for step in steps:
    state = state.replace(env_steps=np.int32(step))
    ckpt.save(step, state)
  return trainer, state


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
  """``(workdir, trainer, last state)`` of a two-seed SAC cheetah_run run
  (10-step episodes), checkpoints at steps 10 and 20."""
  workdir = str(tmp_path_factory.mktemp("render_run"))
  return (workdir, *_write_run(workdir, _tiny_config(num_seeds=2)))


def test_mrn_render_writes_every_episode(tiny_run, tmp_path, capsys):
  out = str(tmp_path / "run.mp4")
  code = render_cli.main(["--workdir", tiny_run[0], "--episodes", "2",
                          "--seed_index", "1",
                          "--width", "64", "--height", "48", "--out", out])
  assert code == 0, capsys.readouterr().err
  info = render.video_info(out)
  assert info["codec"].startswith("h264")
  assert info["frames"] == 2 * EPISODE_LENGTH
  assert info["fps"] == pytest.approx(1 / envs.make("cheetah_run").dt)
  assert "step 20" in capsys.readouterr().out


def test_mrn_render_names_the_steps_there(tiny_run, capsys):
  assert render_cli.main(["--workdir", tiny_run[0], "--step", "15"]) == 2
  assert "steps there: 10, 20" in capsys.readouterr().err


def test_mrn_render_without_a_checkpoint_says_so(tmp_path, capsys):
  assert render_cli.main(["--workdir", str(tmp_path)]) == 2
  assert "no run in" in capsys.readouterr().err
  with open(tmp_path / "config.json", "w") as f:
    json.dump({"algo": "sac", "task": "cheetah_run"}, f)
  assert render_cli.main(["--workdir", str(tmp_path)]) == 2
  assert "no checkpoint in" in capsys.readouterr().err


def test_restore_picks_the_seed_of_a_seeded_run(tiny_run):
  workdir, trainer, saved = tiny_run
  state = render_cli.restore_state(trainer, workdir, 20, seed_index=1)
  want = seeds.unstack(saved, 1)
  for a, b in zip(jax.tree.leaves(state), jax.tree.leaves(want)):
    np.testing.assert_array_equal(a, b)
  other = render_cli.restore_state(trainer, workdir, 20, seed_index=0)
  assert any(not np.array_equal(a, b) for a, b in zip(
      jax.tree.leaves(other.sac.actor_params),
      jax.tree.leaves(state.sac.actor_params)))
  with pytest.raises(render_cli.RunError, match="num_seeds=2"):
    render_cli.restore_state(trainer, workdir, 20, seed_index=2)


@pytest.mark.parametrize("damage", ["missing_leaf", "flipped_byte"])
def test_restore_refuses_a_damaged_checkpoint(tiny_run, tmp_path, monkeypatch,
                                              damage):
  """``mrn-render`` reads checkpoints the way a relaunch does: a leaf missing
  from the data, or data that fail their checksum, is an error naming the
  checkpoint (never a leaf of zeros or of flipped bytes)."""
  _, trainer, saved = tiny_run
  workdir = str(tmp_path)
  ckpt = checkpoint.Checkpointer(os.path.join(workdir, "checkpoints"))
  full = checkpoint._flat  # pylint: disable=protected-access
  if damage == "missing_leaf":  # the actor's first kernel is not written
    monkeypatch.setattr(checkpoint, "_flat", lambda state: {
        k: v for k, v in full(state).items() if k != "leaf_00001"})
  ckpt.save(20, saved)
  monkeypatch.setattr(checkpoint, "_flat", full)
  if damage == "flipped_byte":  # the leaves' values (not orbax's index)
    data = os.path.join(workdir, "checkpoints", "20", "default", "d")
    path = max((os.path.join(data, f) for f in os.listdir(data)),
               key=os.path.getsize)
    raw = bytearray(open(path, "rb").read())
    raw[len(raw) // 3] ^= 0x01
    open(path, "wb").write(bytes(raw))
  with pytest.raises(render_cli.RunError, match=f"{workdir}/checkpoints/20"):
    render_cli.restore_state(trainer, workdir, 20)


def test_an_older_config_json_gets_the_new_fields_defaults(tmp_path):
  saved = json.loads(_tiny_config().to_json_best_effort())
  del saved["num_seeds"]  # a field added after the run was made
  with open(tmp_path / "config.json", "w") as f:
    json.dump(saved, f)
  config = render_cli.load_config(str(tmp_path))
  assert config.num_seeds == 1 and config.sac.hidden_dim == 16
  assert config.env_overrides.episode_length == EPISODE_LENGTH


def test_video_frequency_is_checked_by_name():
  from experiments.configs import sac
  from mrn_jax import config as config_lib
  config = sac.get_config("tiny")
  config.video_frequency = config.log_frequency * 2
  config_lib.validate(config)
  for bad in (-config.log_frequency, config.log_frequency + 1):
    config.video_frequency = bad
    with pytest.raises(config_lib.ConfigError, match="config.video_frequency"):
      config_lib.validate(config)
  probe = sac.get_config("probe")
  probe.video_frequency = probe.log_frequency
  with pytest.raises(config_lib.ConfigError, match="probe"):
    config_lib.validate(probe)


def test_a_task_renders_from_one_thread_then_another():
  """An EGL context stays current in the thread that made it: a second
  thread (the trainer's, then the main one's) gets its own scene."""
  import threading
  qpos = np.zeros((1, envs.make("cheetah_run").mj_model.nq))
  out = {}
  thread = threading.Thread(target=lambda: out.update(
      first=render.frames("cheetah_run", qpos, width=32, height=24)))
  thread.start()
  thread.join()
  second = render.frames("cheetah_run", qpos, width=32, height=24)
  np.testing.assert_array_equal(out["first"], second)


def test_write_video_writes_the_runs_video_and_its_preview(tiny_run):
  """``runner.write_video`` (``video_frequency``): seed 0's episodes in
  ``videos/step_<N>.mp4``, a preview to the logger, one env for the run."""
  workdir, trainer, saved = tiny_run

  class Log:
    def __init__(self):
      self.videos = []

    def add_video(self, step, tag, frames, fps):
      self.videos.append((step, tag, frames.shape, fps))

  log, episodes = Log(), trainer.config.video_episodes
  path = runner.write_video(trainer, saved, workdir, 20, log)
  assert path == os.path.join(workdir, "videos", "step_20.mp4")
  assert render.video_info(path)["frames"] == episodes * EPISODE_LENGTH
  (step, tag, shape, fps), = log.videos
  assert (step, tag) == (20, "eval/video")
  assert shape[0] == -(-episodes * EPISODE_LENGTH // 4)  # every 4th frame
  assert shape[1:] == (render.DEFAULT_HEIGHT // 2, render.DEFAULT_WIDTH // 2,
                       3)
  assert fps == pytest.approx(1 / envs.make("cheetah_run").dt / 4)
  hits = runner._unbatched_env.cache_info().hits  # pylint: disable=protected-access
  runner.write_video(trainer, saved, workdir, 30, log)
  assert runner._unbatched_env.cache_info().hits == hits + 1  # pylint: disable=protected-access
  assert os.path.exists(os.path.join(workdir, "videos", "step_30.mp4"))


def test_a_failed_video_write_is_a_warning_and_the_run_goes_on(
    tiny_run, monkeypatch, capsys):
  """``video_frequency``: a video that cannot be written (here a full disk)
  warns in one line and returns ``None``; the trainer's loop goes on."""
  workdir, trainer, saved = tiny_run

  def full_disk(*args, **kwargs):
    raise OSError(28, "No space left on device")

  monkeypatch.setattr(render, "policy_video", full_disk)
  assert runner.write_video(trainer, saved, workdir, 40, None) is None
  lines = capsys.readouterr().err.strip().splitlines()
  assert len(lines) == 1, lines
  assert lines[0].startswith("warning: no video at step 40 ("), lines[0]
  assert "No space left on device" in lines[0] and "goes on" in lines[0]

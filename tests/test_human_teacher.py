"""A person as the teacher: the session cut at the labels, the recorded
physics positions, and the config checks (no browser here; see
tests/test_label_browser.py)."""

import os

import jax
import numpy as np
import pytest

from experiments.configs import mrn, pebble
from mrn_jax import config as config_lib, reward
from mrn_jax.human import labels as human_labels

ENVS, LENGTH, QUERIES, H, NQ = 2, 30, 6, 5, 3


def _store(key):
  store = reward.init_episode_store(ENVS, LENGTH, 2, 1, max_episodes=4,
                                    render_size=NQ)
  obs = jax.random.normal(key, (2 * LENGTH, ENVS, 2))

  def step(s, o):  # true reward = obs[0]; render state (obs, obs[0] + 100)
    render = jax.numpy.concatenate([o, o[:, :1] + 100.0], axis=1)
    return reward.add_step(s, o, o[:, :1] * 0.5, o[:, 0], render), None
  return jax.lax.scan(step, store, obs)[0]


def _setup(seed: int):
  """A key, an optimizer, a filled store, a reward learner, no labels."""
  key = jax.random.PRNGKey(seed)
  optimizer = reward.make_reward_optimizer()
  state = reward.init_reward_learner(key, 2, 1, optimizer, hidden_size=16,
                                     depth=1)
  return (key, optimizer, jax.jit(_store)(key), state,
          reward.init_preferences(32, H, 2, 1))


def test_human_session_with_the_oracles_labels_is_the_oracle_session():
  """Select, label on the host, update: with the oracle's labels the state
  is the scripted oracle session's, leaf for leaf."""
  key, optimizer, store, state, prefs = _setup(0)
  trainer = reward.make_reward_trainer(optimizer, max_epochs=3)
  scripted = jax.jit(reward.make_feedback_session(
      reward.make_teacher("oracle"), trainer, feed_type=1,
      num_queries=QUERIES, segment_length=H))
  select, update = reward.make_human_session(
      trainer, feed_type=1, num_queries=QUERIES, segment_length=H)
  for first in (True, False):
    want_state, want_prefs, want_metrics = scripted(state, prefs, store, key,
                                                    first)
    pairs = jax.jit(select)(state, prefs, store, key, first)
    # the person's labels: here the oracle's, from the true rewards
    label = (pairs.reward1.sum(-1) > pairs.reward0.sum(-1)).astype(
        np.float32)
    valid = np.ones(QUERIES, bool)
    got_state, got_prefs, got_metrics = jax.jit(update)(
        state, prefs, pairs.replace(render_state0=None, render_state1=None),
        label, valid, key)
    # The stored pairs and labels bit for bit; the reward learner after
    # its update to the last bits (two programs, whose kernels XLA may
    # round differently: 1e-9 apart here without LLVM's optimisations).
    for a, b in zip(jax.tree.leaves(want_prefs), jax.tree.leaves(got_prefs)):
      np.testing.assert_array_equal(a, b)
    for a, b in zip(jax.tree.leaves(want_state), jax.tree.leaves(got_state)):
      np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-8)
    assert int(got_metrics["reward/labelled"]) == QUERIES
    # the pairs' physics positions are the ones recorded with their obs
    np.testing.assert_array_equal(pairs.render_state0[..., :2], pairs.obs0)
    np.testing.assert_array_equal(pairs.render_state1[..., 2],
                                  pairs.obs1[..., 0] + 100.0)


def test_skipped_pairs_cost_no_budget_and_are_not_stored():
  key, optimizer, store, state, prefs = _setup(1)
  select, update = reward.make_human_session(
      reward.make_reward_trainer(optimizer, max_epochs=2), feed_type=0,
      num_queries=QUERIES, segment_length=H)
  pairs = select(state, prefs, store, key, True)
  label = np.array([0, 1, 0.5, 0, 1, 0], np.float32)
  valid = np.array([True, False, True, False, True, True])
  _, new_prefs, metrics = update(state, prefs, pairs, label, valid, key)
  assert int(metrics["reward/labelled"]) == 4 == int(new_prefs.count)
  np.testing.assert_array_equal(new_prefs.label[:4], [0, 0.5, 1, 0])
  np.testing.assert_array_equal(new_prefs.obs0[1], pairs.obs0[2])


def test_a_store_that_records_render_states_refuses_a_step_without_one():
  store = reward.init_episode_store(1, 4, 2, 1, render_size=NQ)
  with pytest.raises(ValueError, match="render_state"):
    reward.add_step(store, np.zeros((1, 2)), np.zeros((1, 1)), np.zeros(1))
  plain = reward.init_episode_store(1, 4, 2, 1)
  assert plain.render_state is None  # nothing extra in a scripted run's state


@pytest.mark.parametrize("change, field", [
    (lambda c: setattr(c, "num_seeds", 2), "num_seeds"),
    (lambda c: setattr(c.reward, "surf", True), "reward.teacher"),
    (lambda c: setattr(c.human, "video_width", 321), "human.video_width"),
    (lambda c: setattr(c.human, "port", 70000), "human.port"),
    (lambda c: setattr(c, "task", "point_probe"), "reward.teacher"),
])
def test_person_config_checks_name_the_field(change, field):
  config = pebble.get_config("tiny")
  config.reward.teacher = "human"
  config_lib.validate(config)
  change(config)
  with pytest.raises(config_lib.ConfigError, match=f"config.{field}"):
    config_lib.validate(config)


def test_unknown_teacher_lists_human():
  config = mrn.get_config("tiny")
  config.reward.teacher = "persn"
  with pytest.raises(config_lib.ConfigError, match="human"):
    config_lib.validate(config)


def test_a_metaworld_render_state_carries_qpos_and_the_episodes_scene():
  """Meta-world moves a body and a goal per episode (info, not qpos): the
  stored render state splits back into both, as rendering needs them."""
  from mrn_jax import envs
  from mrn_jax.human import teacher
  env = envs.make("button-press", 2)
  state = jax.jit(env.reset)(jax.random.PRNGKey(3))
  rows = np.asarray(teacher.render_state(state))
  single = envs.make("button-press")
  assert rows.shape == (2, teacher.render_size(single))
  sizes = teacher.scene_sizes(single)
  assert set(sizes) == {"body_pos", "target_pos"}
  for i in range(2):
    qpos, scene = teacher.split_render_state(rows[i][None], single.mj_model.nq,
                                             sizes)
    np.testing.assert_array_equal(qpos[0], state.data.qpos[i])
    np.testing.assert_array_equal(scene["body_pos"], state.info["body_pos"][i])
    np.testing.assert_array_equal(scene["goal"], state.info["target_pos"][i])
  assert not np.allclose(rows[0], rows[1])  # two episodes, two scenes


def _first_frame(path):
  import imageio_ffmpeg
  reader = imageio_ffmpeg.read_frames(path)
  meta = next(reader)
  width, height = meta["size"]
  frame = np.frombuffer(next(reader), np.uint8).reshape(height, width, 3)
  reader.close()
  return frame.astype(int)


def test_a_metaworld_pairs_videos_show_each_segments_own_scene(tmp_path):
  """The query videos of a Meta-world pair draw each segment's episode
  scene (moved box, goal), not the model's default one (fb640fd)."""
  from mrn_jax import envs, render
  from mrn_jax.human import teacher as teacher_lib
  task, steps, size = "button-press", 3, dict(width=96, height=72)
  state = jax.jit(envs.make(task, 2).reset)(jax.random.PRNGKey(3))
  rows = np.asarray(teacher_lib.render_state(state))  # (2 episodes, k)
  segments = np.repeat(rows[:, None], steps, axis=1)  # (2, H, k)
  person = teacher_lib.HumanTeacher(str(tmp_path), task, say=lambda _: None,
                                    **size)
  try:
    person.server.open_session(0, 1, {})
    person._render(0, {"obs0": segments[:1], "render_state0": segments[:1],
                       "render_state1": segments[1:]})
  finally:
    person.close()
  single = envs.make(task)
  for i in range(2):
    qpos, scene = teacher_lib.split_render_state(
        segments[i], single.mj_model.nq, teacher_lib.scene_sizes(single))
    video = _first_frame(
        human_labels.pair_video_paths(str(tmp_path), 0, 0)[i])
    own = render.frames(task, qpos[:1], **scene, **size)[0]
    default = render.frames(task, qpos[:1], **size)[0]
    other_qpos, other_scene = teacher_lib.split_render_state(
        segments[1 - i], single.mj_model.nq, teacher_lib.scene_sizes(single))
    other = render.frames(task, qpos[:1], **other_scene, **size)[0]
    for wrong in (default, other):  # where the scenes' pictures differ
      where = np.abs(own.astype(int) - wrong).sum(-1) > 90
      assert where.sum() > 20
      err_own = np.abs(video - own)[where].mean()
      assert err_own < 0.3 * np.abs(video - wrong)[where].mean()


def _api(url, path, body=None):
  """The label server's JSON API at the page's ``url`` (with its token)."""
  import json
  import urllib.error
  import urllib.parse
  import urllib.request
  parts = urllib.parse.urlsplit(url)
  token = urllib.parse.parse_qs(parts.query)["token"][0]
  data = None if body is None else json.dumps(body).encode()
  request = urllib.request.Request(
      f"{parts.scheme}://{parts.netloc}{path}", data=data,
      headers={"X-Label-Token": token, "Content-Type": "application/json"})
  try:
    with urllib.request.urlopen(request, timeout=10) as f:
      return f.status, json.loads(f.read())
  except urllib.error.HTTPError as e:
    return e.code, json.loads(e.read())


def test_a_render_failure_reaches_the_page_and_the_console_and_stops(
    tmp_path, monkeypatch):
  """The renderer fails on a session's second pair, after the person has
  labelled the first: the page's state says why, the console gets one line
  with the cause, ``label`` raises at once instead of waiting for pairs that
  will never come, and the first pair's label stays in labels.jsonl."""
  import threading
  import time
  from mrn_jax import envs, render
  from mrn_jax.human import teacher as teacher_lib
  labelled = threading.Event()
  calls = []

  def render_pair(task, qpos0, qpos1, folder, stem, *args, **kwargs):
    calls.append(stem)
    if len(calls) == 2:  # the second pair, once the first is labelled
      labelled.wait(30)
      raise render.RenderError("cannot create an off-screen OpenGL context "
                               "(MUJOCO_GL='egl': EGL_BAD_ALLOC)")
    for side in (0, 1):  # stand-in videos: the page is not played here
      with open(os.path.join(folder, f"{stem}_{side}.mp4"), "wb") as f:
        f.write(b"mp4")

  monkeypatch.setattr(render, "segment_pair_videos", render_pair)
  said = []
  person = teacher_lib.HumanTeacher(str(tmp_path), "cheetah_run",
                                    say=said.append, width=32, height=24)
  nq = envs.make("cheetah_run").mj_model.nq
  pairs = {f: np.zeros((3, 2, nq if f.startswith("render") else 1),
                       np.float32) for f in teacher_lib.PAIR_FIELDS}
  outcome = {}

  def label():
    try:
      outcome["labels"] = person.label(0, pairs, {"labels_left": 3})
    except Exception as e:  # pylint: disable=broad-except
      outcome["error"] = e

  thread = threading.Thread(target=label, daemon=True)
  try:
    thread.start()
    deadline = time.monotonic() + 30
    while _api(person.url, "/api/next")[1].get("pair") is None:
      assert time.monotonic() < deadline, "pair 0 was never published"
      time.sleep(0.05)
    status, _ = _api(person.url, "/api/label",
                     {"session": 0, "pair": 0, "label": "left"})
    assert status == 200
    labelled.set()
    thread.join(10)
    assert not thread.is_alive(), "label() still waits for unrendered pairs"
    state = _api(person.url, "/api/state")[1]
  finally:
    person.close()
  error = outcome.get("error")
  assert isinstance(error, teacher_lib.LabellingFailed), outcome
  assert str(error).startswith("rendering pair 1 of session 0 failed: "
                               "RenderError: cannot create an off-screen")
  assert state["status"] == "failed"
  assert "EGL_BAD_ALLOC" in state["failure"], state
  failed = [line for line in said if "failed" in line]
  assert len(failed) == 1 and "\n" not in failed[0], said
  assert "pair 1 of session 0" in failed[0] and "EGL_BAD_ALLOC" in failed[0]
  assert [(r["pair"], r["label"]) for r in person.log.load()] == [(0, "left")]

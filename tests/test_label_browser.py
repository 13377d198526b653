"""The labelling page in headless Chromium (Selenium), on real H.264 videos.

``.ci/run`` installs Debian's ``chromium`` and ``chromium-driver`` when they
are missing. ``MRN_SCREENSHOT=1`` also writes ``docs/labelling_page.png``.
"""

import json
import os
import shutil
import subprocess
import tempfile
import threading

import imageio_ffmpeg
import pytest
from selenium import webdriver
from selenium.webdriver.chrome.service import Service
from selenium.webdriver.common.action_chains import ActionChains
from selenium.webdriver.common.by import By
from selenium.webdriver.common.keys import Keys
from selenium.webdriver.support.ui import WebDriverWait

from mrn_jax.human import LabelLog, LabelServer, log_path

pytestmark = pytest.mark.xdist_group("label_browser")  # one Chromium

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CHROME_FLAGS = ("--headless=new", "--no-sandbox", "--disable-gpu",
                "--disable-quic", "--no-first-run",
                "--disable-background-networking",
                "--disable-component-update", "--disable-sync",
                "--autoplay-policy=no-user-gesture-required",
                "--window-size=1280,900")
SECONDS = (0.8, 1.4)  # the two segments differ in length: they must loop
                      # together, the shorter waiting for the longer
WAIT_S = 20


def _ffmpeg(*args):
  subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-y", "-loglevel", "error",
                  "-f", "lavfi", "-i", *args], check=True, capture_output=True)


def _make_mp4(path, seconds, pattern):
  """A tiny browser-playable H.264 MP4 of one of ffmpeg's test patterns."""
  _ffmpeg(f"{pattern}=size=160x120:rate=10", "-t", str(seconds),
          "-c:v", "libx264", "-pix_fmt", "yuv420p", path)
  return path


def _make_png(path):
  """A real PNG (one frame of a test pattern) to stand for the curve."""
  _ffmpeg("testsrc=size=320x160", "-frames:v", "1", str(path))


@pytest.fixture(scope="module")
def videos(tmp_path_factory):
  """Segment 0 and segment 1 of every pair (two real MP4s, shared)."""
  folder = tmp_path_factory.mktemp("videos")
  return tuple(_make_mp4(str(folder / f"segment_{side}.mp4"), seconds,
                         pattern)
               for side, seconds, pattern in zip((0, 1), SECONDS,
                                                 ("testsrc", "testsrc2")))


@pytest.fixture(scope="module")
def driver():
  """One headless Chromium for the whole module."""
  chromium = shutil.which("chromium")
  chromedriver = shutil.which("chromedriver")
  if not (chromium and chromedriver):
    pytest.fail("headless Chromium is missing (chromium and chromedriver); "
                ".ci/run installs them: apt-get install -y chromium "
                "chromium-driver")
  options = webdriver.ChromeOptions()
  options.binary_location = chromium
  for flag in CHROME_FLAGS:
    options.add_argument(flag)
  with tempfile.TemporaryDirectory() as profile:
    options.add_argument(f"--user-data-dir={profile}")
    browser = webdriver.Chrome(options=options,
                               service=Service(chromedriver))
    browser.set_script_timeout(WAIT_S)
    try:
      yield browser
    finally:
      browser.quit()


def _server(workdir, num_pairs, videos, ready):
  """A started server with session 0 open and pairs ``ready`` added."""
  server = LabelServer(str(workdir), log=LabelLog(log_path(str(workdir))))
  server.start()
  server.open_session(0, num_pairs, {"labels_left": 10, "accuracy": 0.75})
  for pair in ready:
    server.add_pair(0, pair, *videos)
  return server


def _waiter(server):
  """A thread that calls ``wait_for_labels`` and keeps what it returns."""
  result = {}
  thread = threading.Thread(target=lambda: result.update(
      server.wait_for_labels(0, timeout=4 * WAIT_S)), daemon=True)
  thread.start()
  return thread, result


def _until(driver, condition, what):
  return WebDriverWait(driver, WAIT_S).until(lambda d: condition(d), what)


def _shown_pair(driver):
  section = driver.find_element(By.ID, "pair")
  return None if section.get_attribute("hidden") is not None else (
      section.get_attribute("data-pair"))


def _wait_for_pair(driver, pair):
  _until(driver, lambda d: _shown_pair(d) == str(pair),
         f"the page never showed pair {pair}")


def _press(driver, key):
  ActionChains(driver).send_keys(key).perform()


_SAMPLE_TIMES = """
const done = arguments[arguments.length - 1];
const v = [0, 1].map((i) => document.getElementById("video" + i));
const samples = [], start = performance.now();
(function tick() {
  samples.push(v.map((x) => [x.readyState, x.duration, x.currentTime]));
  if (performance.now() - start < 3200) setTimeout(tick, 20);
  else done(samples);
})();
"""


def _wraps(times):
  """Indices where a video's currentTime jumped back (it restarted)."""
  return [i for i in range(1, len(times)) if times[i] < times[i - 1] - 0.2]


def _check_videos_play_in_sync(driver):
  _until(driver, lambda d: d.execute_script(
      "return [0, 1].every((i) => document.getElementById('video' + i)"
      ".readyState >= 2)"), "the videos never became playable")
  samples = driver.execute_async_script(_SAMPLE_TIMES)
  for side, seconds in enumerate(SECONDS):
    ready, duration, _ = samples[-1][side]
    assert ready >= 2 and duration == pytest.approx(seconds, abs=0.15)
    times = [s[side][2] for s in samples]
    assert max(times) > min(times), f"video {side} is not playing"
  wraps = [_wraps([s[side][2] for s in samples]) for side in (0, 1)]
  assert wraps[1], "the longer video never looped"
  assert len(wraps[0]) == len(wraps[1]), (
      f"the videos looped apart (sample indices of restarts): {wraps}")
  for i in wraps[1]:  # right after a restart both are near the start
    assert abs(samples[i][0][2] - samples[i][1][2]) < 0.35, samples[i]


def _log_labels(server):
  return [(r["pair"], r["label"]) for r in server.log.load()]


def test_label_a_session_by_click_key_and_skip(driver, videos, tmp_path):
  server = _server(tmp_path, 3, videos, ready=(0, 1))
  waiter, result = _waiter(server)
  try:
    driver.get(server.url)
    _wait_for_pair(driver, 0)
    _check_videos_play_in_sync(driver)
    assert driver.find_element(By.ID, "accuracy").text == "75.0 %"
    assert driver.find_element(By.ID, "labels-left").text == "10"
    assert driver.find_element(By.ID, "remaining").text == "3 of 3"
    if os.environ.get("MRN_SCREENSHOT") == "1":
      driver.save_screenshot(os.path.join(ROOT, "docs", "labelling_page.png"))
    driver.find_element(By.ID, "btn-left").click()
    _wait_for_pair(driver, 1)
    server.add_pair(0, 2, *videos)  # rendered while pair 1 is on screen
    _press(driver, "d")
    _wait_for_pair(driver, 2)
    _press(driver, Keys.SPACE)
    waiter.join(WAIT_S)
    assert result == {0: 0.0, 1: 1.0, 2: None}
    assert _log_labels(server) == [(0, "left"), (1, "right"), (2, "skip")]
    _until(driver, lambda d: "waiting for the trainer" in
           d.find_element(By.ID, "status").text, "no 'waiting' message")
    assert driver.find_element(By.ID, "labels-left").text == "8"
    _make_png(tmp_path / "curve.png")
    server.set_curve(str(tmp_path / "curve.png"))
    _until(driver, lambda d: d.execute_script(
        "const i = document.getElementById('curve');"
        "return i.complete && i.naturalWidth > 0"), "the curve never showed")
  finally:
    server.close()


def test_two_tabs_on_one_pair_count_one_label(driver, videos, tmp_path):
  server = _server(tmp_path, 2, videos, ready=(0, 1))
  waiter, result = _waiter(server)
  first = driver.current_window_handle
  try:
    driver.get(server.url)
    _wait_for_pair(driver, 0)
    driver.switch_to.new_window("tab")
    second = driver.current_window_handle
    driver.get(server.url)
    _wait_for_pair(driver, 0)
    driver.switch_to.window(first)
    _press(driver, "a")  # pair 0: left, from the first tab
    _wait_for_pair(driver, 1)
    driver.switch_to.window(second)
    _press(driver, "d")  # pair 0 again: 409, the tab moves on
    _wait_for_pair(driver, 1)
    assert driver.find_element(By.ID, "error").get_attribute("hidden")
    _press(driver, "e")  # pair 1: equal, from the second tab
    driver.switch_to.window(first)
    _press(driver, "s")  # pair 1 again: 409, nothing left to show
    _until(driver, lambda d: _shown_pair(d) is None, "the tab kept pair 1")
    waiter.join(WAIT_S)
    assert result == {0: 0.0, 1: 0.5}
    assert _log_labels(server) == [(0, "left"), (1, "equal")]
    with open(server.log.path) as f:
      assert [json.loads(line)["pair"] for line in f] == [0, 1]
  finally:
    for handle in driver.window_handles:
      if handle != first:
        driver.switch_to.window(handle)
        driver.close()
    driver.switch_to.window(first)
    server.close()


def _image_summaries(tb_dir):
  """``(tag, step)`` of every image summary in a TensorBoard event dir
  (TFRecord framing: length, its CRC, the Event, its CRC)."""
  import glob
  import struct

  from tensorboardX.proto import event_pb2
  found = []
  for path in glob.glob(os.path.join(tb_dir, "events.out.tfevents*")):
    with open(path, "rb") as f:
      data = f.read()
    i = 0
    while i + 12 <= len(data):
      (n,) = struct.unpack("<Q", data[i:i + 8])
      event = event_pb2.Event.FromString(data[i + 12:i + 12 + n])
      i += 12 + n + 4
      found += [(v.tag, event.step) for v in event.summary.value
                if v.HasField("image")]
  return found


def _label_shown_pairs(driver, actions):
  """Labels pairs 0, 1, ... of the open session with ``actions`` (a key, or
  ``("click", button id)``), each once the page shows it."""
  for pair, action in enumerate(actions):
    _wait_for_pair(driver, pair)
    if isinstance(action, tuple):
      driver.find_element(By.ID, action[1]).click()
    else:
      _press(driver, action)


def test_a_tiny_cartpole_run_is_labelled_in_the_page_and_resumes_from_the_log(
    driver, tmp_path):
  """reward.teacher='human' on a real run: the trainer renders its queries,
  the page labels both sessions (clicks and keys, one skip), the labels
  land in the preference dataset and labels.jsonl, training goes on to the
  next session and the end; a relaunch from before the second session asks
  nothing and ends bit-identical."""
  import jax
  import numpy as np

  from experiments.configs import pebble
  from mrn_jax import checkpoint, train

  config = pebble.get_config("tiny")  # 5 pairs per session
  # cartpole_swingup: the test ran 116 s on it against 150 s on walker_walk
  # (whose programs compile in 2/3 of cheetah_run's time).
  config.task = "cartpole_swingup"
  config.reward.teacher = "human"
  config.num_seed_steps = config.unsup.num_unsup_steps = 250
  config.reward.num_interact = 250
  config.num_train_steps = 1000  # sessions at 500 and 750
  config.log_frequency = config.checkpoint_frequency = 250
  config.eval_frequency = 1000
  config.video_frequency = 1000  # and a video of the policy at the end
  config.progress_bar = False
  screenshot = os.environ.get("MRN_SCREENSHOT") == "1"
  if not screenshot:  # tiny videos; the screenshot uses the default size
    config.human.video_width, config.human.video_height = 96, 72
    config.video_width, config.video_height = 96, 72
  workdir = str(tmp_path / "run")
  outcome = {}

  def run():
    try:
      outcome["metrics"] = train.train(config, workdir)
    except BaseException as e:  # reported by the test below
      outcome["error"] = e

  trainer_thread = threading.Thread(target=run, daemon=True)
  trainer_thread.start()
  url_path = os.path.join(workdir, "labelling", "page_url.txt")
  WebDriverWait(driver, 600).until(
      lambda d: os.path.exists(url_path) or "error" in outcome,
      "the run never started its label server")
  assert "error" not in outcome, outcome
  with open(url_path) as f:
    driver.get(f.read().strip())
  WebDriverWait(driver, 600).until(lambda d: _shown_pair(d) == "0",
                                   "no pair of session 0 was shown")
  assert driver.find_element(By.ID, "labels-left").text == "20"
  _until(driver, lambda d: d.execute_script(
      "return [0, 1].every((i) => document.getElementById('video' + i)"
      ".duration > 0)"), "the rendered videos never played")
  if screenshot:
    driver.save_screenshot(os.path.join(ROOT, "docs", "labelling_page.png"))
  _label_shown_pairs(driver, [("click", "btn-left"), "d", "e", Keys.SPACE,
                              ("click", "btn-right")])
  # Training goes on to the next session; the page shows its curve.
  WebDriverWait(driver, 600).until(
      lambda d: d.find_element(By.ID, "session").text.strip().endswith("1")
      or "error" in outcome, "session 1 never came")
  assert "error" not in outcome, outcome
  assert driver.find_element(By.ID, "labels-left").text == "16"
  _until(driver, lambda d: d.execute_script(
      "const i = document.getElementById('curve');"
      "return i.complete && i.naturalWidth > 0"), "no learning curve")
  _label_shown_pairs(driver, ["a", "d", "a", "d", "a"])
  trainer_thread.join(600)
  assert not trainer_thread.is_alive() and "error" not in outcome, outcome
  assert outcome["metrics"]["pbrl/total_feedback"] == 9  # one skip

  with open(log_path(workdir)) as f:
    records = [json.loads(line) for line in f]
  assert [(r["session"], r["pair"], r["label"]) for r in records] == [
      (0, 0, "left"), (0, 1, "right"), (0, 2, "equal"), (0, 3, "skip"),
      (0, 4, "right"), (1, 0, "left"), (1, 1, "right"), (1, 2, "left"),
      (1, 3, "right"), (1, 4, "left")]
  from mrn_jax import render
  video = render.video_info(os.path.join(workdir, "videos", "step_1000.mp4"))
  assert video["codec"] == "h264" and video["frames"] == 250  # 1 episode
  assert screenshot or video["size"] == (96, 72)  # video_width, _height
  assert ("eval/video", 1000) in _image_summaries(os.path.join(workdir, "tb"))
  template = jax.eval_shape(train.make_trainer(config).init_state,
                            jax.random.PRNGKey(0))  # shapes only
  ckpt = checkpoint.Checkpointer(os.path.join(workdir, "checkpoints"))
  final = ckpt.restore_latest(template)
  prefs = final.pbrl.prefs
  assert int(prefs.count) == 9 == int(final.pbrl.total_feedback)
  np.testing.assert_array_equal(prefs.label[:9],
                                [0, 1, 0.5, 1, 0, 1, 0, 1, 0])
  # The stored pairs are the ones shown: session 0's pair 4 is dataset row 3.
  shown = np.load(os.path.join(workdir, "labelling", "session_0",
                               "pairs.npz"))
  np.testing.assert_array_equal(prefs.obs0[3], shown["obs0"][4])

  # A relaunch from the checkpoint before session 1 reuses its labels: it
  # asks nothing (no page is open) and ends where the first run ended.
  assert ckpt.steps() == [750, 1000]
  ckpt.manager.delete(1000)
  train.train(config, workdir)
  again = checkpoint.Checkpointer(
      os.path.join(workdir, "checkpoints")).restore_latest(template)
  for a, b in zip(jax.tree.leaves(final), jax.tree.leaves(again)):
    np.testing.assert_array_equal(a, b)
  with open(log_path(workdir)) as f:
    assert len(f.readlines()) == 10

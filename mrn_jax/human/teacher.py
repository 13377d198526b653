"""The ``human`` teacher (``reward.teacher = "human"``): the host side.

At a feedback session the trainer selects the query pairs in its compiled
program (:func:`mrn_jax.reward.make_human_session`) and hands them to
:meth:`HumanTeacher.label`, which

1. keeps them in ``<workdir>/labelling/session_<k>/pairs.npz`` (a relaunch
   shows the same pairs again, and ``mrn-label`` can label them offline);
2. renders each pair to two MP4s in a background thread and publishes each
   pair to the label server (:class:`mrn_jax.human.LabelServer`) as soon as it is
   rendered, so the person labels the first pairs while the rest render;
3. waits until every pair has a label (left, right, equal) or was skipped.

If a pair cannot be rendered, the page says so (the cause, in one line), the
console gets the same line and :meth:`HumanTeacher.label` raises
:class:`LabellingFailed` at once: the trainer then stops with a checkpoint.

Every label is appended to ``<workdir>/labels.jsonl`` by the server as it
is given, so a crash or relaunch loses none: labels already there for the
session are not asked again. Skipped pairs cost no budget, as with the
scripted skip teacher. The label is the probability that the right
segment (segment 1) is preferred: left 0, right 1, equal 0.5.
"""

from __future__ import annotations

import csv
import os
import queue
import threading
import time
from typing import Callable

import jax
import numpy as np

from mrn_jax.human import labels
from mrn_jax.human.server import LabelServer

PAIR_FIELDS = ("obs0", "action0", "reward0", "render_state0", "obs1",
               "action1", "reward1", "render_state1")
def _scene_fields() -> dict:
  """``mrn_jax.render``'s ``SCENE_FIELDS``: the State.info fields that place
  a Meta-world episode's scene (in the order they follow qpos in a render
  state) -> ``render.frames``' keyword arguments. Imported when used, so
  importing this module (the trainer does) does not start the renderer's
  package."""
  from mrn_jax.render.episodes import SCENE_FIELDS
  return SCENE_FIELDS


def render_state(env_state):
  """What rendering a batch of env states needs, one flat row per env:
  qpos, then each scene field (:func:`_scene_fields`) the state has (pure,
  jittable)."""
  qpos = env_state.data.qpos
  parts = [qpos] + [env_state.info[f].reshape(qpos.shape[0], -1)
                    for f in _scene_fields() if f in env_state.info]
  return jax.numpy.concatenate(parts, axis=-1)


def scene_sizes(env) -> dict:
  """Sizes of the scene fields an unbatched ``env`` has."""
  state = jax.eval_shape(env.reset, jax.random.PRNGKey(0))
  return {f: int(np.prod(state.info[f].shape)) for f in _scene_fields()
          if f in state.info}


def render_size(env) -> int:
  """Length of a :func:`render_state` row of ``env``."""
  return int(env.mj_model.nq) + sum(scene_sizes(env).values())


def split_render_state(rows: np.ndarray, nq: int, sizes: dict):
  """``(H, k)`` render states -> ``(qpos (H, nq), scene)``, scene being
  :func:`mrn_jax.render.frames`' keyword arguments from the segment's
  first step (the scene is fixed within an episode)."""
  scene, start = {}, nq
  for field, size in sizes.items():
    value = rows[0, start:start + size]
    scene[_scene_fields()[field]] = value.reshape(-1, 3) if (
        field == "body_pos" and size > 3) else value
    start += size
  return rows[:, :nq], scene


class LabellingInterrupted(Exception):
  """The run was asked to stop while it waited for labels."""


class LabellingFailed(RuntimeError):
  """A session's pairs could not be rendered: the person was told on the
  page, the labels given so far are in labels.jsonl."""


def session_dir(workdir: str, session: int) -> str:
  """Where a session's pairs and videos live (``labels.pair_video_paths``)."""
  return os.path.dirname(labels.pair_video_paths(workdir, session, 0)[0])


def save_pairs(path: str, pairs: dict) -> None:
  """Writes a session's pairs (numpy arrays by :data:`PAIR_FIELDS`)
  atomically."""
  os.makedirs(os.path.dirname(path), exist_ok=True)
  tmp = path + ".tmp.npz"
  np.savez(tmp, **{k: pairs[k] for k in PAIR_FIELDS})
  os.replace(tmp, path)


def load_pairs(path: str) -> dict:
  with np.load(path) as data:
    return {k: data[k] for k in PAIR_FIELDS}


def write_curve(workdir: str, path: str, metric: str = "eval/episode_return"
                ) -> bool:
  """Plots ``metric`` against env steps from ``metrics.csv``; False if
  there is nothing to plot yet."""
  steps, values = [], []
  csv_path = os.path.join(workdir, "metrics.csv")
  if not os.path.exists(csv_path):
    return False
  with open(csv_path) as f:
    for row in csv.DictReader(f):
      if row.get(metric):
        steps.append(int(row["step"]))
        values.append(float(row[metric]))
  if not steps:
    return False
  import matplotlib
  matplotlib.use("Agg")
  import matplotlib.pyplot as plt
  fig, ax = plt.subplots(figsize=(4.5, 2.8))
  ax.plot(steps, values, marker="o", markersize=3)
  ax.set_xlabel("env steps")
  ax.set_ylabel(metric.split("/", 1)[1].replace("_", " "))
  ax.set_title("evaluation (true reward)")
  ax.grid(alpha=0.3)
  fig.tight_layout()
  tmp = path + ".tmp.png"
  fig.savefig(tmp, dpi=90)
  plt.close(fig)
  os.replace(tmp, path)
  return True


def failure_line(session: int, pair: int, error: Exception) -> str:
  """One line: which pair could not be rendered, and why."""
  cause = " ".join(str(error).split()) or "(no message)"
  return (f"rendering pair {pair} of session {session} failed: "
          f"{type(error).__name__}: {cause}")


class HumanTeacher:
  """Serves query pairs to a person in a browser and returns the labels.

  Args:
    workdir: the run directory.
    task: the task's registry name (for rendering).
    host, port: where the label server listens (port 0: any free port).
    width, height, fps: the videos' size and frame rate.
    say: prints the URL and progress.
  """

  def __init__(self, workdir: str, task: str, *, host: str = "127.0.0.1",
               port: int = 0, width: int = 320, height: int = 240,
               fps: int = 20, say: Callable[[str], None] = print):
    from mrn_jax import envs
    self.workdir, self.task = workdir, task
    env = envs.make(task)
    self.nq, self.scene_sizes = int(env.mj_model.nq), scene_sizes(env)
    self.size, self.fps, self.say = (width, height), fps, say
    self.log = labels.LabelLog(labels.log_path(workdir))
    self.server = LabelServer(workdir, host=host, port=port, log=self.log)
    self.url = self.server.start()  # prints the URL, with its token
    # ... and keeps it in the run directory (a lost terminal, or a script)
    self.url_path = os.path.join(workdir, "labelling", "page_url.txt")
    os.makedirs(os.path.dirname(self.url_path), exist_ok=True)
    with open(self.url_path, "w") as f:
      f.write(self.url + "\n")
    self.curve_path = os.path.join(workdir, "labelling", "curve.png")
    self._jobs: queue.Queue = queue.Queue()
    self._failure: str | None = None  # why rendering stopped, if it did
    self._render_thread = threading.Thread(target=self._render_jobs,
                                           daemon=True, name="render-pairs")
    self._render_thread.start()

  def label(self, session: int, pairs: dict, info: dict,
            should_stop: Callable[[], bool] = lambda: False):
    """Labels of one session's pairs.

    Args:
      session: the session's number (0 for the run's first).
      pairs: numpy arrays by :data:`PAIR_FIELDS`, P pairs. If the session's
        ``pairs.npz`` exists (a relaunch) its pairs are used instead.
      info: shown on the page (labels left, the reward model's accuracy).
      should_stop: polled while waiting; True raises
        :class:`LabellingInterrupted` (the labels given so far are kept).

    Raises:
      LabellingFailed: a pair could not be rendered (the page and the
        console say why; the labels given so far are kept).

    Returns:
      ``(pairs, label (P,) float32, valid (P,) bool)``: the pairs labelled
      (from ``pairs.npz`` on a relaunch), and the labels; skipped pairs are
      not valid.
    """
    path = os.path.join(session_dir(self.workdir, session), "pairs.npz")
    if os.path.exists(path):
      pairs = load_pairs(path)
    else:
      save_pairs(path, pairs)
    num_pairs = len(pairs["obs0"])
    if write_curve(self.workdir, self.curve_path):
      self.server.set_curve(self.curve_path)
    self.server.open_session(session, num_pairs, info)
    rendered = threading.Event()
    self._jobs.put((session, pairs, rendered))
    self.say(f"session {session}: {num_pairs} pairs to label at {self.url}")
    start = time.monotonic()
    while True:
      try:
        values = self.server.wait_for_labels(session, timeout=0.5)
        break
      except TimeoutError:
        pass
      except RuntimeError:
        if self._failure is None:
          raise
      self._check_rendering()
      if should_stop():
        raise LabellingInterrupted(f"stopped while waiting for the labels "
                                   f"of session {session}")
    while not rendered.is_set():  # the last pairs' videos are written
      rendered.wait(0.5)
      self._check_rendering()
      if should_stop():
        raise LabellingInterrupted(f"stopped while rendering session "
                                   f"{session}")
    label = np.array([0.0 if values[i] is None else values[i]
                      for i in range(num_pairs)], np.float32)
    valid = np.array([values[i] is not None for i in range(num_pairs)])
    self.say(f"session {session}: {int(valid.sum())} labels, "
             f"{num_pairs - int(valid.sum())} skipped, in "
             f"{time.monotonic() - start:.0f} s")
    return pairs, label, valid

  def _check_rendering(self) -> None:
    """Raises :class:`LabellingFailed` once rendering has stopped."""
    if self._failure is None and not self._render_thread.is_alive():
      self._failure = "the render thread stopped"
    if self._failure is not None:
      raise LabellingFailed(self._failure)

  def _render_jobs(self) -> None:
    """The render thread: one for the run, since a GL context stays with
    the thread that made it current (EGL). A failure stops it, after the
    page and the console were told (:func:`failure_line`)."""
    while True:
      job = self._jobs.get()
      if job is None:
        return
      session, pairs, rendered = job
      pair = [0]  # the pair being rendered, for the message
      try:
        self._render(session, pairs, pair)
      except Exception as e:  # pylint: disable=broad-except
        self._failure = failure_line(session, pair[0], e)
        self.server.fail(self._failure)
        self.say(f"error: {self._failure}")
        return
      finally:
        rendered.set()

  def _render(self, session: int, pairs: dict, pair=None) -> None:
    """Renders each pair (unless its videos exist) and publishes it;
    ``pair[0]`` is the pair being rendered."""
    from mrn_jax import render
    width, height = self.size
    for i in range(len(pairs["obs0"])):
      if pair is not None:
        pair[0] = i
      if self.log.has(session, i):  # labelled before a relaunch
        continue
      paths = labels.pair_video_paths(self.workdir, session, i)
      if not all(os.path.exists(p) for p in paths):
        (qpos0, scene0), (qpos1, scene1) = (
            split_render_state(pairs[f][i], self.nq, self.scene_sizes)
            for f in ("render_state0", "render_state1"))
        render.segment_pair_videos(
            self.task, qpos0, qpos1,
            os.path.dirname(paths[0]),
            os.path.basename(paths[0]).removesuffix("_0.mp4"),  # the stem
            self.fps, width=width, height=height, scene0=scene0,
            scene1=scene1)
      self.server.add_pair(session, i, *paths)

  def close(self) -> None:
    self._jobs.put(None)
    self.server.close()

"""Frames of MuJoCo states: a task's model, its camera, one render per qpos.

A frame is a ``qpos`` set into an ``MjData`` of the task's ``mj_model``,
``mj_forward`` and one ``mujoco.Renderer`` render. The DMC-style bodies
(walker, cheetah, quadruped) are seen through the model's own ``trackcom``
camera, the Meta-world scenes through a fixed camera over the table.
Meta-world moves one body per episode through the model
(``info["body_pos"]``, e.g. the button box) and has a goal point that is no
geom (``info["target_pos"]``); pass them as ``body_pos`` and ``goal``.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import importlib
import os
import threading
from typing import Iterator

import mujoco
import numpy as np

from mrn_jax import envs

DEFAULT_WIDTH, DEFAULT_HEIGHT = 320, 240
INSTALL_HINT = (
    "headless rendering needs MUJOCO_GL=egl (the default) with "
    "`apt-get install libegl1 libgl1-mesa-dri`, or MUJOCO_GL=osmesa with "
    "`apt-get install libosmesa6`")
GOAL_RGBA = (0.1, 0.9, 0.1, 0.6)
GOAL_RADIUS = 0.02


@dataclasses.dataclass(frozen=True)
class FreeCamera:
  """A camera given by what it looks at (``mjCAMERA_FREE``, or
  ``mjCAMERA_TRACKING`` of ``track_body``: then ``lookat`` follows it)."""

  lookat: tuple[float, float, float]
  distance: float
  azimuth: float
  elevation: float
  track_body: str | None = None

  def make(self, model: mujoco.MjModel) -> mujoco.MjvCamera:
    camera = mujoco.MjvCamera()
    camera.lookat[:] = self.lookat
    camera.distance, camera.azimuth = self.distance, self.azimuth
    camera.elevation = self.elevation
    if self.track_body is None:
      camera.type = mujoco.mjtCamera.mjCAMERA_FREE
    else:
      camera.type = mujoco.mjtCamera.mjCAMERA_TRACKING
      camera.trackbodyid = model.body(self.track_body).id
    return camera


# Meta-world: from the robot's side of the table, a little to its left and
# above (the door opens towards it), so the hand, the objects (y 0.6-0.95)
# and the goals are in view.
METAWORLD_CAMERA = FreeCamera(lookat=(-0.08, 0.68, 0.12), distance=1.1,
                              azimuth=75.0, elevation=-32.0)
# The camera per task: the name of one of its XML's ``trackcom`` cameras, or
# a FreeCamera. quadruped's own cameras are too close (``x``: legs leave a
# 4:3 frame) or too far (``y``); this one follows its torso from the side.
TASK_CAMERAS = {
    "walker_walk": "side", "cheetah_run": "side",
    "quadruped_walk": FreeCamera((0.0, 0.0, 0.0), distance=3.0,
                                 azimuth=-90.0, elevation=-30.0,
                                 track_body="torso"),
}
TASK_CAMERAS["quadruped_run"] = TASK_CAMERAS["quadruped_walk"]
# A task with neither an entry above nor a tracking camera in its XML: follow
# body 1 from the side.
FALLBACK_CAMERA = FreeCamera(lookat=(0.0, 0.0, 0.0), distance=3.0,
                             azimuth=90.0, elevation=-15.0)


class RenderError(RuntimeError):
  """No off-screen OpenGL context could be made (the message says what to
  install)."""


def _use_gl_setting() -> None:
  """Makes MuJoCo's GL backend the one ``MUJOCO_GL`` names now: MuJoCo reads
  the variable when it is imported, which may have been before this module
  set its default."""
  from mujoco.rendering.classic import gl_context  # pylint: disable=g-import-not-at-top
  wanted = os.environ.get("MUJOCO_GL", "").lower().strip()
  if getattr(gl_context, "_MUJOCO_GL", wanted) != wanted:
    importlib.reload(gl_context)


def _xml_tracking_camera(model: mujoco.MjModel):
  """The name of the model's first camera that tracks a moving body, or
  ``None``."""
  tracking = (mujoco.mjtCamLight.mjCAMLIGHT_TRACK,
              mujoco.mjtCamLight.mjCAMLIGHT_TRACKCOM)
  for i in range(model.ncam):
    if model.cam_mode[i] in tracking and model.cam_bodyid[i] > 0:
      return model.camera(i).name
  return None


def camera_for(task: str, model: mujoco.MjModel):
  """What :func:`frames` renders ``task`` through: an XML camera name or an
  ``MjvCamera``. Order: :data:`TASK_CAMERAS`, the fixed Meta-world camera,
  the XML's first tracking camera, a tracking camera on body 1."""
  camera = TASK_CAMERAS.get(task)
  if camera is None and envs.get_spec(task).family == "metaworld":
    camera = METAWORLD_CAMERA
  if camera is None:
    camera = _xml_tracking_camera(model) or dataclasses.replace(
        FALLBACK_CAMERA, track_body=model.body(1).name)
  return camera if isinstance(camera, str) else camera.make(model)


@functools.lru_cache(maxsize=None)
def _task_model(task: str) -> tuple[mujoco.MjModel, str | None]:
  """The task's ``mj_model`` and the name of the body its episodes move
  (Meta-world's ``MOVABLE_BODY``, else ``None``)."""
  env = envs.make(task)
  return env.mj_model, getattr(env.unwrapped, "MOVABLE_BODY", None)


class _Scene:
  """One task's model copy, data, renderer and camera at one frame size.

  A lock makes each frame's (body position, forward, render) atomic; each
  thread renders through its own scene (:func:`_scene`).
  """

  def __init__(self, task: str, width: int, height: int):
    model, movable = _task_model(task)
    self.model = copy.copy(model)  # its offscreen size and body_pos change
    self.model.vis.global_.offwidth = max(width, model.vis.global_.offwidth)
    self.model.vis.global_.offheight = max(height,
                                           model.vis.global_.offheight)
    self.data = mujoco.MjData(self.model)
    self.movable_body = None if movable is None else self.model.body(movable).id
    self.default_body_pos = self.model.body_pos.copy()
    self.camera = camera_for(task, self.model)
    self.lock = threading.Lock()
    _use_gl_setting()
    try:
      self.renderer = mujoco.Renderer(self.model, height, width)
    except Exception as e:  # pylint: disable=broad-except
      backend = os.environ.get("MUJOCO_GL", "")
      raise RenderError(
          f"cannot create an off-screen OpenGL context (MUJOCO_GL={backend!r}:"
          f" {type(e).__name__}: {e}); {INSTALL_HINT}") from e

  def render(self, qpos: np.ndarray, body_pos=None, goal=None) -> np.ndarray:
    """One frame of ``qpos`` (the moving body at ``body_pos``, if given)."""
    if body_pos is not None and self.movable_body is None:
      raise ValueError("body_pos given for a task that moves no body")
    with self.lock:
      self.model.body_pos[:] = self.default_body_pos
      if body_pos is not None:
        self.model.body_pos[self.movable_body] = np.asarray(body_pos)
      self.data.qpos[:] = qpos
      mujoco.mj_forward(self.model, self.data)
      self.renderer.update_scene(self.data, camera=self.camera)
      if goal is not None:
        _add_sphere(self.renderer.scene, goal)
      return self.renderer.render()


def _add_sphere(scene: mujoco.MjvScene, pos) -> None:
  """A translucent goal marker added to an updated scene."""
  if scene.ngeom >= scene.maxgeom:
    return
  mujoco.mjv_initGeom(scene.geoms[scene.ngeom], mujoco.mjtGeom.mjGEOM_SPHERE,
                      np.array([GOAL_RADIUS, 0.0, 0.0]),
                      np.asarray(pos, np.float64), np.eye(3).reshape(-1),
                      np.asarray(GOAL_RGBA, np.float32))
  scene.ngeom += 1


def check_renderer(task: str) -> None:
  """Makes one small off-screen renderer of ``task`` and renders a frame,
  so a run that will render fails before it compiles anything.

  Raises:
    RenderError: no off-screen OpenGL (the message says what to install).
  """
  scene = _Scene(envs.registry.resolve_name(task), 32, 24)
  try:
    scene.render(scene.model.qpos0)
  finally:
    scene.renderer.close()


@functools.lru_cache(maxsize=16)
def _thread_scene(task: str, width: int, height: int, thread: int) -> _Scene:
  del thread  # part of the cache key only
  return _Scene(envs.registry.resolve_name(task), width, height)


def _scene(task: str, width: int, height: int) -> _Scene:
  """The calling thread's scene: an EGL context, once made current in a
  thread, cannot be made current in another (EGL_BAD_ACCESS), so each
  thread that renders gets its own (a trainer thread, then the main one)."""
  return _thread_scene(task, width, height, threading.get_ident())


def iter_frames(task: str, qpos: np.ndarray, *, width: int = DEFAULT_WIDTH,
                height: int = DEFAULT_HEIGHT, body_pos=None,
                goal=None) -> Iterator[np.ndarray]:
  """:func:`frames` one at a time (for long videos that need not be held in
  memory at once)."""
  qpos = np.asarray(qpos, np.float64)
  if qpos.ndim != 2:
    raise ValueError(f"qpos must be (T, nq), got shape {qpos.shape}")
  scene = _scene(task, int(width), int(height))
  if qpos.shape[1] != scene.model.nq:
    raise ValueError(f"qpos has {qpos.shape[1]} columns; {task} has nq="
                     f"{scene.model.nq}")
  for q in qpos:
    yield scene.render(q, body_pos, goal)


def frames(task: str, qpos: np.ndarray, *, width: int = DEFAULT_WIDTH,
           height: int = DEFAULT_HEIGHT, body_pos=None,
           goal=None) -> np.ndarray:
  """Renders each row of ``qpos`` as one frame.

  Args:
    task: a registered task name (``envs.list_tasks()``) with a MuJoCo model.
    qpos: ``(T, nq)`` joint positions, e.g. ``state.data.qpos`` over time.
    width: frame width in pixels.
    height: frame height in pixels.
    body_pos: Meta-world: ``(3,)`` position of the task's moving body in this
      episode (``state.info["body_pos"]``); ``None`` keeps the model's.
    goal: optional ``(3,)`` world point drawn as a green sphere (Meta-world's
      ``state.info["target_pos"]``).

  Returns:
    ``(T, height, width, 3)`` uint8 RGB frames.

  Raises:
    RenderError: no off-screen OpenGL (the message says what to install).
  """
  out = list(iter_frames(task, qpos, width=width, height=height,
                         body_pos=body_pos, goal=goal))
  if not out:
    return np.zeros((0, int(height), int(width), 3), np.uint8)
  return np.stack(out)

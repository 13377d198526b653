"""Headless frames and MP4 videos of MuJoCo states (``mujoco.Renderer``).

* :mod:`.scene`: :func:`frames` of ``qpos`` rows, the camera of each task.
* :mod:`.video`: :func:`annotate`, :func:`write_video` (H.264 MP4),
  :func:`segment_pair_videos` (the two videos of a query pair).
* :mod:`.episodes`: :func:`policy_episodes` / :func:`rollout`, the episodes
  of a policy in one env, to render.
* :mod:`.run_video`: :func:`policy_video`, the annotated MP4 of a trainer's
  deterministic policy (``mrn-render``, the trainer's ``video_frequency``).

Off-screen GL: ``MUJOCO_GL`` defaults to ``egl`` (set here, before MuJoCo
first reads it; if MuJoCo was imported earlier, the setting is re-read when
the first renderer is made). ``MUJOCO_GL=osmesa`` is the software fallback.

Typical use::

  from mrn_jax import render
  video = render.frames("walker_walk", qpos)        # (T, 240, 320, 3) uint8
  video = render.annotate(video, ["return 12.3"])
  render.write_video(video, "walker.mp4", fps=40)
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

# pylint: disable=wrong-import-position
from mrn_jax.render.episodes import (Rollout, episode_lines, policy_episodes,
                                     rollout)
from mrn_jax.render.scene import (DEFAULT_HEIGHT, DEFAULT_WIDTH, RenderError,
                                  camera_for, check_renderer, frames,
                                  iter_frames)
from mrn_jax.render.video import (annotate, annotate_frame,
                                  segment_pair_videos, video_info, write_video)
from mrn_jax.render.run_video import control_fps, policy_of, policy_video

__all__ = ["DEFAULT_HEIGHT", "DEFAULT_WIDTH", "RenderError", "Rollout",
           "annotate", "annotate_frame", "camera_for", "check_renderer",
           "control_fps",
           "episode_lines",
           "frames", "iter_frames", "policy_episodes", "policy_of",
           "policy_video", "rollout",
           "segment_pair_videos", "video_info", "write_video"]

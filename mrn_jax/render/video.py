"""Text on frames, H.264 MP4 files, and the two videos of a query pair.

Videos are written by the ffmpeg binary that ``imageio-ffmpeg`` ships, as
H.264 in yuv420p (even sizes) with ``+faststart``, which browsers play.
"""

from __future__ import annotations

import contextlib
import functools
import os
import warnings
from typing import Iterable, Sequence

import numpy as np

from mrn_jax.render import scene as scene_lib


@functools.lru_cache(maxsize=8)
def _font(size: int):
  from PIL import ImageFont  # pylint: disable=g-import-not-at-top
  try:
    return ImageFont.load_default(size=size)
  except (TypeError, OSError, ImportError):  # Pillow without FreeType
    return ImageFont.load_default()


def annotate_frame(frame: np.ndarray, lines: Sequence[str]) -> np.ndarray:
  """``frame`` (H, W, 3) uint8 with ``lines`` written in its top-left
  corner, white on a dark outline."""
  from PIL import Image, ImageDraw  # pylint: disable=g-import-not-at-top
  image = Image.fromarray(np.ascontiguousarray(frame, np.uint8))
  draw = ImageDraw.Draw(image)
  size = max(8, image.height // 16)
  font = _font(size)
  x = y = max(2, size // 4)
  for line in lines:
    draw.text((x, y), line, fill=(255, 255, 255), font=font,
              stroke_width=max(1, size // 10), stroke_fill=(0, 0, 0))
    y += size + max(1, size // 5)
  return np.array(image)


def annotate(frames: np.ndarray, lines) -> np.ndarray:
  """Text drawn on every frame.

  Args:
    frames: ``(T, H, W, 3)`` uint8.
    lines: ``list[str]``, the same lines on every frame, or one list of
      lines per frame (length T), e.g. a return that grows.

  Returns:
    New ``(T, H, W, 3)`` uint8 frames.
  """
  frames = np.asarray(frames)
  if lines and not isinstance(lines[0], str):
    if len(lines) != len(frames):
      raise ValueError(f"{len(lines)} lists of lines for {len(frames)} frames")
    per_frame = lines
  else:
    per_frame = [lines] * len(frames)
  if not len(frames):
    return frames.copy()
  return np.stack([annotate_frame(f, l) for f, l in zip(frames, per_frame)])


def _even(frame: np.ndarray) -> np.ndarray:
  """``frame`` padded by edge pixels to even height and width (yuv420p)."""
  h, w = frame.shape[:2]
  return np.pad(frame, ((0, h % 2), (0, w % 2), (0, 0)), mode="edge")


@contextlib.contextmanager
def _subprocess_fork_ok():
  """Silences JAX's warning about ``os.fork`` for ffmpeg's subprocess: a
  fork that execs at once runs none of the parent's threads' code."""
  with warnings.catch_warnings():
    warnings.filterwarnings("ignore", message="os.fork", category=RuntimeWarning)
    yield


def write_video(frames: Iterable[np.ndarray], path: str, fps: float) -> str:
  """Writes an H.264 MP4 (yuv420p, ``+faststart``) that browsers play.

  Args:
    frames: ``(T, H, W, 3)`` uint8, or any iterable of ``(H, W, 3)`` frames
      (streamed to the encoder, so long videos need not fit in memory). Odd
      sizes are padded to even ones.
    path: the ``.mp4`` file to write (its folder is created).
    fps: frames per second.

  Returns:
    ``path``.
  """
  import imageio_ffmpeg  # pylint: disable=g-import-not-at-top
  os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
  writer, size = None, None
  try:
    for count, frame in enumerate(frames):
      frame = _even(np.asarray(frame, np.uint8))
      if writer is None:
        size = (frame.shape[1], frame.shape[0])
        writer = imageio_ffmpeg.write_frames(
            path, size, fps=float(fps), codec="libx264", quality=None,
            pix_fmt_in="rgb24", pix_fmt_out="yuv420p", macro_block_size=2,
            output_params=["-crf", "23", "-preset", "veryfast",
                           "-movflags", "+faststart"])
        with _subprocess_fork_ok():
          writer.send(None)  # starts ffmpeg
      elif (frame.shape[1], frame.shape[0]) != size:
        raise ValueError(f"frame {count} is {frame.shape[1]}x"
                         f"{frame.shape[0]}, the video {size[0]}x{size[1]}")
      writer.send(np.ascontiguousarray(frame))
  finally:
    if writer is not None:
      writer.close()
  if writer is None:
    raise ValueError(f"no frames to write to {path}")
  return path


def video_info(path: str) -> dict:
  """``{"codec", "frames", "fps", "size"}`` of a video, read with
  imageio-ffmpeg's ffmpeg (``frames`` counts decoded frames)."""
  import imageio_ffmpeg  # pylint: disable=g-import-not-at-top
  with _subprocess_fork_ok():
    reader = imageio_ffmpeg.read_frames(path)
    meta = next(reader)
    reader.close()
    count, _ = imageio_ffmpeg.count_frames_and_secs(path)
  return {"codec": meta["codec"], "frames": int(count),
          "fps": float(meta["fps"]), "size": tuple(meta["size"])}


def segment_pair_videos(task: str, qpos0: np.ndarray, qpos1: np.ndarray,
                        out_dir: str, stem: str, fps: float, *,
                        width: int = scene_lib.DEFAULT_WIDTH,
                        height: int = scene_lib.DEFAULT_HEIGHT,
                        scene0: dict | None = None,
                        scene1: dict | None = None) -> tuple[str, str]:
  """The two MP4s of a query pair, ``<out_dir>/<stem>_0.mp4`` and ``_1``.

  Args:
    task: the task of the segments.
    qpos0: ``(H, nq)`` joint positions of segment 0.
    qpos1: ``(H, nq)`` of segment 1.
    out_dir: folder of the videos (created).
    stem: file name stem, e.g. ``"session3_pair07"``.
    fps: frames per second (the env's control rate plays in real time).
    width: frame width.
    height: frame height.
    scene0: Meta-world: :func:`frames`' ``body_pos``/``goal`` of segment
      0's episode, as a dict (``None``: the model's own scene).
    scene1: the same for segment 1.

  Returns:
    The two paths.
  """
  paths = []
  for i, (qpos, scene) in enumerate(((qpos0, scene0), (qpos1, scene1))):
    video = scene_lib.iter_frames(task, qpos, width=width, height=height,
                        **(scene or {}))
    paths.append(write_video(video, os.path.join(out_dir, f"{stem}_{i}.mp4"),
                             fps))
  return paths[0], paths[1]

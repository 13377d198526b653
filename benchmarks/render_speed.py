"""Time to render one query pair (two segments) to MP4 at the default size.

Usage::

  python benchmarks/render_speed.py [--task cheetah_run] [--length 50]
      [--runs 5] [--width 320 --height 240] [--out results.json]

The segments are random joint positions around the model's ``qpos0`` (the
renderer's cost does not depend on the pose). One warm-up pair (building
the model, the GL context and the ffmpeg process) is left out; then the
median of ``--runs`` calls of :func:`mrn_jax.render.segment_pair_videos`
(render and encode both segments), and the median per frame of
:func:`mrn_jax.render.frames` alone. Prints one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time


def main(argv=None) -> dict:
  p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
  p.add_argument("--task", default="cheetah_run")
  p.add_argument("--length", type=int, default=50, help="steps per segment")
  p.add_argument("--runs", type=int, default=5)
  p.add_argument("--width", type=int, default=320)
  p.add_argument("--height", type=int, default=240)
  p.add_argument("--out", default="", help="also write the JSON here")
  args = p.parse_args(argv)

  import numpy as np  # pylint: disable=g-import-not-at-top
  from mrn_jax import envs, render  # pylint: disable=g-import-not-at-top
  sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
  import timing as run  # benchmarks/timing.py, beside this script # pylint: disable=g-import-not-at-top

  qpos0 = envs.make(args.task).mj_model.qpos0
  rng = np.random.default_rng(0)
  pair = [qpos0 + 0.1 * rng.standard_normal((args.length, qpos0.size))
          for _ in range(2)]
  size = dict(width=args.width, height=args.height)
  with tempfile.TemporaryDirectory() as out_dir:
    pair_video = lambda: render.segment_pair_videos(
        args.task, pair[0], pair[1], out_dir, "pair", 40, **size)
    pair_video()  # warm-up
    pair_s = run.median_time(pair_video, args.runs)
  frames_s = run.median_time(
      lambda: render.frames(args.task, pair[0], **size), args.runs)
  results = {
      "task": args.task, "segment_length": args.length,
      "width": args.width, "height": args.height, "runs": args.runs,
      "mujoco_gl": os.environ.get("MUJOCO_GL", ""),
      "pair_to_mp4_s": pair_s,
      "frame_ms": 1000 * frames_s / args.length,
      "encode_share": max(0.0, 1 - 2 * frames_s / pair_s),
  }
  print(json.dumps(results, indent=1, sort_keys=True))
  run.write_json(args.out, results)
  return results


if __name__ == "__main__":
  start = time.perf_counter()
  main()
  print(f"# {time.perf_counter() - start:.1f} s", file=sys.stderr)

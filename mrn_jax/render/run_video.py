"""Videos of a trainer's deterministic policy, for ``mrn-render`` and the
trainer's ``video_frequency``.

:func:`policy_video` runs the evaluation policy of one seed's state in one
unbatched env and writes an MP4 with the true return so far (and success,
for Meta-world) on every frame, episode after episode.
"""

from __future__ import annotations

from typing import Sequence

import jax
import numpy as np

from mrn_jax.render import episodes as episodes_lib
from mrn_jax.render import scene as scene_lib
from mrn_jax.render import video as video_lib


def policy_of(trainer, state):
  """``(policy_fn, params)``: the deterministic policy ``trainer``
  evaluates with (SAC's mean action; PPO's on normalised observations),
  for one seed's ``state``."""
  return trainer.eval_policy, trainer.eval_args(state, None)[0]


def control_fps(env) -> float:
  """Frames per second that play ``env``'s control steps in real time."""
  return 1.0 / (float(env.dt) * env.action_repeat)


def policy_video(task: str, env, policy_fn, params, out: str, *,
                 episodes: int, episode_length: int, header: Sequence[str],
                 key=None, fps: float = 0.0,
                 width: int = scene_lib.DEFAULT_WIDTH,
                 height: int = scene_lib.DEFAULT_HEIGHT, keep_every: int = 0):
  """Writes the MP4 of ``episodes`` episodes of the policy.

  Args:
    task: the task (its camera).
    env: an unbatched env of the task.
    policy_fn, params: from :func:`policy_of`.
    out: the MP4's path.
    episodes, episode_length: how many episodes, of how many steps.
    header: lines written above the return on every frame.
    key: the episodes' PRNG key (default ``PRNGKey(0)``).
    fps: frames per second (0: the env's control rate, real time).
    width, height: frame size.
    keep_every: also return every ``keep_every``-th annotated frame (for a
      TensorBoard preview); 0 keeps none.

  Returns:
    ``(rollout, kept frames (N, H, W, 3) uint8 or None)``.
  """
  key = jax.random.PRNGKey(0) if key is None else key
  run = episodes_lib.rollout(env, policy_fn, params, key, episodes,
                             episode_length)
  fps = fps or control_fps(env)
  kept = []

  def frames():
    n = 0
    for e in range(episodes):
      success = None if run.success is None else run.success[e]
      lines = episodes_lib.episode_lines(
          run.returns[e], success, list(header) + [
              f"episode {e + 1}/{episodes}"])
      for frame, text in zip(scene_lib.iter_frames(
          task, run.qpos[e], width=width, height=height, **run.scenes[e]),
                             lines):
        frame = video_lib.annotate_frame(frame, text)
        if keep_every and n % keep_every == 0:
          kept.append(frame)
        n += 1
        yield frame

  video_lib.write_video(frames(), out, fps)
  return run, (np.stack(kept) if kept else None)

"""Episodes of a policy in one unbatched env, recorded for rendering.

:func:`rollout` runs a jitted ``lax.scan`` per episode and returns the joint
positions, the true return so far and the success flag of every step (the
ground truth in ``State``, as :mod:`mrn_jax.evaluation` reads it).
"""

from __future__ import annotations

import functools
from typing import Callable, NamedTuple, Sequence

import jax
import jax.numpy as jnp
import numpy as np


class Rollout(NamedTuple):
  """Episodes of a policy in one env, for :func:`frames`.

  Attributes:
    qpos: ``(E, T, nq)`` joint positions after each step.
    returns: ``(E, T)`` true return so far (steps after the episode ended
      add nothing).
    success: ``(E, T)`` 1 once the episode has succeeded (any step so far),
      or ``None`` for tasks without ``metrics["success"]``.
    scenes: one dict per episode of :func:`frames`' ``body_pos`` and
      ``goal`` (from the reset's ``info``; empty for tasks without them).
  """

  qpos: np.ndarray
  returns: np.ndarray
  success: np.ndarray | None
  scenes: list


# ``State.info`` fields that place an episode's scene -> :func:`frames`'
# keyword arguments (Meta-world's moving body and goal).
SCENE_FIELDS = {"body_pos": "body_pos", "target_pos": "goal"}


@functools.lru_cache(maxsize=8)
def _episode_fn(env, policy_fn: Callable, episode_length: int):
  """A jitted ``(params, key) -> (scene, qpos, returns, success)``."""

  def episode(params, key):
    state = env.reset(key)
    has_success = "success" in state.metrics

    def step(carry, _):
      state, ret, alive, success = carry
      state = env.step(state, policy_fn(params, state.obs))
      ret = ret + alive * state.reward
      if has_success:
        success = jnp.maximum(success, alive * state.metrics["success"])
      alive = alive * (1.0 - state.done)
      return (state, ret, alive, success), (state.data.qpos, ret, success)

    zero = jnp.zeros(())
    _, trace = jax.lax.scan(step, (state, zero, zero + 1.0, zero), None,
                            length=episode_length)
    qpos, returns, success = trace
    scene = {name: state.info[field] for field, name in SCENE_FIELDS.items()
             if field in state.info}
    return scene, qpos, returns, success if has_success else None

  return jax.jit(episode)


def rollout(env, policy_fn: Callable, params, key, episodes: int,
            episode_length: int) -> Rollout:
  """Runs ``episodes`` episodes of a policy in one unbatched env.

  Args:
    env: an unbatched env, ``envs.make(task, **overrides)``.
    policy_fn: ``policy_fn(params, obs) -> action`` (e.g. SAC's
      ``deterministic_action``).
    params: the policy's parameters.
    key: PRNG key; episode ``i`` resets with ``split(key, episodes)[i]``.
    episodes: number of episodes.
    episode_length: steps per episode (the env's time limit).

  Returns:
    A :class:`Rollout` of host arrays.
  """
  run = _episode_fn(env, policy_fn, int(episode_length))
  out = [jax.device_get(run(params, k))
         for k in jax.random.split(key, episodes)]
  success = None if out[0][3] is None else np.stack([o[3] for o in out])
  return Rollout(qpos=np.stack([o[1] for o in out]),
                 returns=np.stack([o[2] for o in out]), success=success,
                 scenes=[{k: np.asarray(v) for k, v in o[0].items()}
                         for o in out])


def policy_episodes(env, policy_fn: Callable, params, key, episodes: int,
                    episode_length: int):
  """``(qpos (E, T, nq), returns (E, T), success (E, T) or None)`` of
  :func:`rollout` (for Meta-world, :func:`rollout`'s ``scenes`` also place
  the episode's objects and goal)."""
  qpos, returns, success, _ = rollout(env, policy_fn, params, key, episodes,
                                      episode_length)
  return qpos, returns, success


def episode_lines(returns: np.ndarray, success: np.ndarray | None,
                  header: Sequence[str] = ()) -> list[list[str]]:
  """Per-frame text of one episode: ``header``, the return so far and, where
  the task has one, the success flag."""
  lines = []
  for t in range(len(returns)):
    frame = list(header) + [f"return {float(returns[t]):.1f}"]
    if success is not None:
      frame.append("success " + ("yes" if success[t] > 0 else "no"))
    lines.append(frame)
  return lines

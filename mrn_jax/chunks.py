"""What the families' jitted chunks share: episode bookkeeping, a
``lax.switch`` whose branches give different metrics, the means over the
iterations that produced a metric, and the metrics' way to the host.

A chunk's metrics dict holds, under :data:`PRESENT_KEY`, how many of its
iterations produced each metric of :func:`switch_with_metrics`;
:func:`host_metrics` drops those with 0, so a metric the chunk did not
produce is left empty in metrics.csv and absent from TensorBoard instead of
logged as 0.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

NUM_RECENT_RETURNS = 10  # training episodes averaged for the teacher's margin
PRESENT_KEY = "_present"


def record_episodes(episode_return, recent_returns, num_episodes, reward,
                    done):
  """Adds a step's true ``reward`` to the running episode returns and, where
  episodes ended (``done``), pushes their mean onto ``recent_returns``.
  Returns the three updated (the SAC and PPO trainers' bookkeeping)."""
  episode_return = episode_return + reward
  ended = done > 0
  num_ended = ended.sum()
  finished = jnp.where(ended, episode_return, 0.0).sum()
  recent_returns = jax.lax.cond(
      num_ended > 0,
      lambda r: jnp.roll(r, 1).at[0].set(finished / num_ended),
      lambda r: r, recent_returns)
  return (jnp.where(ended, 0.0, episode_return), recent_returns,
          num_episodes + num_ended)


def switch_with_metrics(index, branches, *operands):
  """``lax.switch`` whose branches may return different metric keys.

  Each branch returns ``(state, metrics)``, or ``(state, metrics, present)``
  (a nested ``switch_with_metrics``). Returns ``(state, metrics, present)``:
  missing keys are filled with 0 and ``present[k]`` is 1 where the taken
  branch produced ``k``, so means count only those iterations.
  """
  shapes = [jax.eval_shape(b, *operands)[1] for b in branches]
  keys = sorted(set().union(*[s.keys() for s in shapes]))

  def full(branch, produced):
    def run(*args):
      state, metrics, *given = branch(*args)
      given = given[0] if given else {}
      values = {k: jnp.asarray(metrics.get(k, 0.0), jnp.float32) for k in keys}
      present = {k: jnp.asarray(given.get(k, float(k in produced)),
                                jnp.float32) for k in keys}
      return state, values, present
    return run

  return jax.lax.switch(
      index, [full(b, set(s)) for b, s in zip(branches, shapes)], *operands)


def present_mean(metrics, present):
  """Means of stacked per-iteration metrics over the iterations that
  produced them (0 where none did; see :data:`PRESENT_KEY`)."""
  return {k: (v * present[k]).sum() / jnp.maximum(present[k].sum(), 1.0)
          for k, v in metrics.items()}


def host_metrics(metrics, num_seeds: int = 1) -> list[dict]:
  """Host floats of a metrics dict (leading seed axis if ``num_seeds`` > 1),
  one dict per seed, without the metrics no iteration of the chunk produced
  (:data:`PRESENT_KEY`)."""
  metrics = dict(jax.device_get(metrics))
  counts = metrics.pop(PRESENT_KEY, {})
  flat = lambda v: np.reshape(np.asarray(v, np.float64), (num_seeds,))
  metrics = {k: flat(v) for k, v in metrics.items()}
  counts = {k: flat(v) for k, v in counts.items()}
  return [{k: float(v[i]) for k, v in metrics.items()
           if k not in counts or counts[k][i] > 0} for i in range(num_seeds)]

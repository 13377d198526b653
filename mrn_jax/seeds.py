"""Many seeds in one program: the train state with a leading seed axis.

With ``num_seeds = S`` the trainer runs seeds ``seed, seed + 1, …,
seed + S − 1`` together. Every leaf of the
:class:`~mrn_jax.offpolicy.trainer.TrainState` gets a leading axis of size S except
``env_steps``: the seeds step in lockstep and share it. So every decision
that depends on the step alone (the phase of an iteration, when MRN's
bilevel step is due, when a feedback session is due) stays unbatched under
``jax.vmap``, and its ``lax.switch``/``lax.cond`` stays a branch. A switch
with a batched index would become a select that runs every branch (MRN's
bilevel step in every iteration). Decisions that can differ between seeds,
such as whether a seed has labels left or which of its envs must reset,
become selects.
"""

from __future__ import annotations

from typing import Callable, Sequence

import jax
import jax.numpy as jnp


# The name of the seed axis inside the vmap (collectives over seeds use it:
# the env's auto-reset shares its decision over it).
SEED_AXIS = "seeds"


def axes(ts):
  """``vmap`` axes of a seeded train state: 0 everywhere but ``env_steps``."""
  return jax.tree.map(lambda _: 0, ts).replace(env_steps=None)


def stack(states: Sequence):
  """One seeded state from per-seed states (which share ``env_steps``)."""
  steps = {int(s.env_steps) for s in states}
  if len(steps) != 1:
    raise ValueError(f"per-seed states are at different steps: {steps}")
  stacked = jax.tree.map(lambda *xs: jnp.stack(xs), *states)
  return stacked.replace(env_steps=states[0].env_steps)


def unstack(ts, index: int):
  """Seed ``index``'s state out of a seeded state."""
  steps = ts.env_steps
  return jax.tree.map(lambda x: x[index], ts.replace(env_steps=None)).replace(
      env_steps=steps)


def over_seeds(fn: Callable, rest_axes: tuple = ()):
  """``fn(ts, *rest)`` vmapped over a seeded state and more arguments, one
  ``vmap`` axis (0 or None) per argument in ``rest_axes``; returns
  ``(seeded state, outputs with a leading seed axis)``."""

  def seeded(ts, *rest):
    state_axes = axes(ts)
    return jax.vmap(fn, in_axes=(state_axes, *rest_axes),
                    out_axes=(state_axes, 0), axis_name=SEED_AXIS)(ts, *rest)

  return seeded

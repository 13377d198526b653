"""Checkpoints of the whole train state (orbax), for crash-safe resumption."""

from __future__ import annotations

import os

import jax
import jax.numpy as jnp
import orbax.checkpoint as ocp


def _flat(state) -> dict:
  """Non-empty leaves by index (orbax refuses zero-size arrays)."""
  return {f"leaf_{i:05d}": x for i, x in enumerate(jax.tree.leaves(state))
          if x.size > 0}


class Checkpointer:
  """Saves ``TrainState`` pytrees under ``directory/<step>``, keeps the last 2.

  ``restore_latest(template)`` returns ``None`` when nothing was saved, so a
  relaunch with the same workdir resumes where the last checkpoint left off.
  The template (a freshly initialised state) gives the tree structure and the
  zero-size leaves.
  """

  def __init__(self, directory: str, max_to_keep: int = 2):
    self.directory = os.path.abspath(directory)
    self.manager = ocp.CheckpointManager(
        self.directory,
        options=ocp.CheckpointManagerOptions(max_to_keep=max_to_keep,
                                             create=True))

  def save(self, step: int, state) -> None:
    if self.manager.latest_step() == step:
      return
    self.manager.save(step, args=ocp.args.StandardSave(_flat(state)))
    self.manager.wait_until_finished()

  def restore_latest(self, template):
    step = self.manager.latest_step()
    if step is None:
      return None
    abstract = jax.tree.map(ocp.utils.to_shape_dtype_struct, _flat(template))
    try:
      flat = self.manager.restore(step,
                                  args=ocp.args.StandardRestore(abstract))
    except ValueError as e:
      raise ValueError(
          f"the checkpoint at {self.directory}/{step} does not match this "
          "run's state (a changed config, e.g. replay_capacity or network "
          f"sizes?); use a new workdir. Details: {e}") from None
    leaves, treedef = jax.tree.flatten(template)
    restored = [flat.get(f"leaf_{i:05d}", x) for i, x in enumerate(leaves)]
    return jax.tree.unflatten(treedef, [jnp.asarray(x) for x in restored])

"""Checkpoint round trip of a pytree with zero-size leaves."""

import errno
import os

import jax.numpy as jnp
import numpy as np
import orbax.checkpoint as ocp
import pytest

from mrn_jax import checkpoint


def test_round_trip_and_latest(tmp_path):
  ckpt = checkpoint.Checkpointer(str(tmp_path / "ckpt"))
  template = {"a": jnp.zeros((3,)), "empty": jnp.zeros((0, 2)),
              "n": jnp.zeros((), jnp.int32)}
  assert ckpt.restore_latest(template) is None
  ckpt.save(10, {"a": jnp.arange(3.0), "empty": jnp.zeros((0, 2)),
                 "n": jnp.array(7, jnp.int32)})
  ckpt.save(20, {"a": jnp.arange(3.0) + 1, "empty": jnp.zeros((0, 2)),
                 "n": jnp.array(8, jnp.int32)})
  restored = checkpoint.Checkpointer(str(tmp_path / "ckpt")).restore_latest(
      template)
  np.testing.assert_array_equal(restored["a"], [1, 2, 3])
  assert restored["empty"].shape == (0, 2)
  assert int(restored["n"]) == 8 and restored["n"].dtype == jnp.int32


def test_a_restored_state_lowers_like_a_new_one(tmp_path):
  """A relaunch's programs are the new run's, so they hit the persistent
  compilation cache: the restored arrays carry no sharding of orbax's."""
  import jax
  template = {"a": jnp.zeros((3,)), "n": jnp.zeros((), jnp.int32)}
  ckpt = checkpoint.Checkpointer(str(tmp_path / "ckpt"))
  ckpt.save(10, {"a": jnp.arange(3.0), "n": jnp.array(7, jnp.int32)})
  restored = ckpt.restore_latest(template)
  program = jax.jit(lambda t: t["a"] * t["n"])
  assert program.lower(restored).as_text() == program.lower(template).as_text()
  for got, want in zip(jax.tree.leaves(restored), jax.tree.leaves(template)):
    assert got.sharding == want.sharding and got.dtype == want.dtype


def _two_checkpoints(directory):
  ckpt = checkpoint.Checkpointer(directory)
  for step in (10, 20):
    ckpt.save(step, {"a": jnp.arange(3.0) + step, "empty": jnp.zeros((0, 2)),
                     "n": jnp.array(step, jnp.int32)})
  return {"a": jnp.zeros((3,)), "empty": jnp.zeros((0, 2)),
          "n": jnp.zeros((), jnp.int32)}


@pytest.mark.parametrize("error", [
    OSError(errno.EIO, "Input/output error"), MemoryError("out of memory"),
    ValueError("UNAVAILABLE: the file system is gone")])
def test_an_error_that_is_not_damage_stops_the_restore_and_moves_nothing(
    tmp_path, monkeypatch, error):
  """Only damage (checksum, structure, format) moves a checkpoint aside: an
  I/O error, an out-of-memory or any other failure of the read stops the
  relaunch with its cause, and every checkpoint stays where it was."""
  directory = str(tmp_path / "ckpt")
  template = _two_checkpoints(directory)

  def fail(*args, **kwargs):
    raise error

  monkeypatch.setattr(ocp.CheckpointManager, "restore", fail)
  monkeypatch.setattr(ocp.StandardCheckpointer, "restore", fail)
  warnings = []
  with pytest.raises(checkpoint.CheckpointError,
                     match=f"{type(error).__name__}.*nothing was moved"):
    checkpoint.Checkpointer(directory, warn=warnings.append).restore_latest(
        template)
  assert sorted(os.listdir(directory)) == ["10", "20"] and not warnings


def test_a_missing_leaf_is_damage_not_a_zero(tmp_path, monkeypatch):
  """A checkpoint whose data lack a leaf its metadata lists is damaged: it
  is moved aside and the previous one is used (never a leaf of zeros)."""
  directory = str(tmp_path / "ckpt")
  template = _two_checkpoints(directory)
  full = checkpoint._flat  # pylint: disable=protected-access
  monkeypatch.setattr(checkpoint, "_flat", lambda state: {
      k: v for k, v in full(state).items() if k != "leaf_00000"})
  ckpt = checkpoint.Checkpointer(directory)
  ckpt.save(30, {"a": jnp.ones((3,)), "empty": jnp.zeros((0, 2)),
                 "n": jnp.array(30, jnp.int32)})
  monkeypatch.setattr(checkpoint, "_flat", full)
  warnings = []
  again = checkpoint.Checkpointer(directory, warn=warnings.append)
  restored = again.restore_latest(template)
  assert again.restored_step == 20 and int(restored["n"]) == 20
  assert len(warnings) == 1 and "leaf_00000" in warnings[0], warnings
  assert sorted(os.listdir(directory)) == ["20", "corrupt-30"]

"""Checkpoint round trip of a pytree with zero-size leaves."""

import jax.numpy as jnp
import numpy as np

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

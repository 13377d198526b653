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

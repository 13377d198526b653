"""Preference dataset: masked append, ring wrap, most recent pairs."""

import jax
import jax.numpy as jnp
import numpy as np

from mrn_jax import reward


def batch(ids):
  """Pairs whose every entry encodes the pair id (segment 1 = id + 0.5)."""
  ids = jnp.asarray(ids, jnp.float32)
  seg = lambda x, size: jnp.broadcast_to(x[:, None, None], (len(ids), 3, size))
  return (seg(ids, 2), seg(ids, 1), seg(ids + 0.5, 2), seg(ids + 0.5, 1),
          ids / 100.0)


def test_append_recent_and_first_steps():
  data = reward.init_preferences(5, 3, 2, 1)
  append = jax.jit(reward.append_preferences)
  data = append(data, *batch([1, 2, 3]), jnp.array([True, False, True]))
  assert int(data.count) == 2 and int(data.total) == 2
  np.testing.assert_array_equal(data.obs0[:2, 0, 0], [1, 3])  # 2 skipped
  np.testing.assert_array_equal(data.label[2:], 0.0)  # untouched
  index, valid = reward.recent_indices(data, 3)
  np.testing.assert_array_equal(valid, [False, True, True])
  np.testing.assert_array_equal(data.obs0[index[valid], 0, 0], [1, 3])

  data = append(data, *batch([4, 5, 6, 7]), jnp.ones(4, bool))
  assert int(data.count) == 5 and int(data.total) == 6  # wrapped once
  np.testing.assert_array_equal(data.obs0[:, 0, 0], [7, 3, 4, 5, 6])
  index, valid = reward.recent_indices(data, 3)
  assert bool(valid.all())
  first = reward.first_steps(data, index)
  np.testing.assert_array_equal(first.obs0[:, 0], [5, 6, 7])
  np.testing.assert_array_equal(first.obs1[:, 0], [5.5, 6.5, 7.5])
  np.testing.assert_array_equal(first.action0[:, 0], [5, 6, 7])
  np.testing.assert_allclose(first.label, [0.05, 0.06, 0.07])
  assert first.obs0.shape == (3, 2) and first.action1.shape == (3, 1)

  shuffled = reward.recent_first_steps(data, 3, jax.random.PRNGKey(0))
  np.testing.assert_array_equal(np.sort(shuffled.obs0[:, 0]), [5, 6, 7])
  # labels stay with their pairs under the shuffle
  np.testing.assert_allclose(shuffled.label, shuffled.obs0[:, 0] / 100.0)


def test_recent_first_steps_weights_padding_zero():
  data = reward.init_preferences(8, 2, obs_size=2, action_size=1)
  obs = jnp.arange(2.0).reshape(2, 1, 1) * jnp.ones((2, 2, 2))
  act = jnp.zeros((2, 2, 1))
  data = reward.append_preferences(data, obs, act, obs + 0.5, act,
                                   jnp.array([0.0, 1.0]), jnp.ones(2, bool))
  recent = reward.recent_first_steps(data, 5, jax.random.PRNGKey(0))
  assert recent.weight.shape == (5,)
  assert float(recent.weight.sum()) == 2.0  # two stored pairs, three pads
  np.testing.assert_array_equal(np.sort(recent.obs0[recent.weight > 0, 0]),
                                [0.0, 1.0])


def test_first_steps_at_an_offset_read_surf_s_first_labelled_step():
  # SURF stores `window` extra steps before the labelled ones: MRN's outer
  # loss reads the step at that offset (here time t holds id + t).
  data = reward.init_preferences(4, 4, 1, 1)
  t = jnp.arange(4.0)[None, :, None]
  ids = jnp.array([1.0, 2.0])[:, None, None]
  data = reward.append_preferences(data, ids + t, ids + t, ids + 0.5 + t,
                                   ids + t, jnp.array([0.0, 1.0]),
                                   jnp.ones(2, bool))
  index, valid = reward.recent_indices(data, 2)
  plain = reward.first_steps(data, index, valid)
  shifted = reward.first_steps(data, index, valid, offset=2)
  np.testing.assert_array_equal(plain.obs0[:, 0], [1, 2])
  np.testing.assert_array_equal(shifted.obs0[:, 0], [3, 4])
  np.testing.assert_array_equal(shifted.obs1[:, 0], [3.5, 4.5])
  np.testing.assert_array_equal(shifted.action1[:, 0], [3, 4])
  recent = reward.recent_first_steps(data, 2, offset=2)
  np.testing.assert_array_equal(recent.obs0[:, 0], [3, 4])

"""Replay buffer: ring insert, sampling only valid entries, relabel."""

import jax
import jax.numpy as jnp
import numpy as np

from mrn_jax import replay


def _fill(buffer, start, n):
  x = jnp.arange(start, start + n, dtype=jnp.float32)
  return replay.insert(buffer, x[:, None], x[:, None], x[:, None] + 0.5, x,
                       -x, jnp.zeros(n), jnp.zeros(n))


def test_insert_wraps_and_tracks_size():
  buffer = replay.init(5, 1, 1)
  buffer = _fill(buffer, 0, 3)
  assert int(buffer.size) == 3 and int(buffer.position) == 3
  buffer = _fill(buffer, 3, 4)  # 7 transitions into 5 slots
  assert int(buffer.size) == 5 and int(buffer.position) == 2
  np.testing.assert_array_equal(buffer.true_reward, [5, 6, 2, 3, 4])
  np.testing.assert_array_equal(buffer.reward, [-5, -6, -2, -3, -4])


def test_sample_reads_only_valid_entries_and_discounts():
  buffer = replay.init(100, 1, 1)
  buffer = _fill(buffer, 1, 10)
  buffer = buffer.replace(terminal=buffer.terminal.at[0].set(1.0))
  batch = replay.sample(buffer, jax.random.PRNGKey(0), 1000, 0.99)
  assert set(np.unique(batch.obs[:, 0])) == set(range(1, 11))
  np.testing.assert_array_equal(batch.next_obs, batch.obs + 0.5)
  np.testing.assert_array_equal(batch.reward, -batch.obs[:, 0])
  expected = np.where(np.asarray(batch.obs[:, 0]) == 1, 0.0, 0.99)
  np.testing.assert_allclose(batch.discount, expected)
  true = replay.sample(buffer, jax.random.PRNGKey(0), 1000, 0.99,
                       use_true_reward=True)
  np.testing.assert_array_equal(true.reward, true.obs[:, 0])


def test_relabel_overwrites_reward_in_chunks():
  buffer = _fill(replay.init(10, 1, 1), 0, 10)
  relabelled = replay.relabel(buffer, lambda o, a: 2.0 * o[:, 0] + a[:, 0],
                              chunk_size=4)  # 3 chunks, the last moved back to end at 10
  np.testing.assert_allclose(relabelled.reward, 3.0 * np.arange(10))
  np.testing.assert_array_equal(relabelled.true_reward, buffer.true_reward)


def test_relabel_skips_chunks_beyond_size():
  buffer = _fill(replay.init(12, 1, 1), 0, 5)  # 5 stored of 12
  relabelled = replay.relabel(buffer, lambda o, a: o[:, 0] + 100.0,
                              chunk_size=4)
  # Chunks 0 and 1 hold stored entries (the unused tail of chunk 1 has obs 0);
  # chunk 2 lies wholly beyond size.
  np.testing.assert_allclose(relabelled.reward[:8],
                             [100, 101, 102, 103, 104, 100, 100, 100])
  np.testing.assert_array_equal(relabelled.reward[8:], 0.0)  # never computed

"""PEBBLE's k-NN state-entropy reward against brute force numpy."""

import jax
import numpy as np

from mrn_jax import pebble


def test_knn_matches_brute_force():
  rng = np.random.default_rng(0)
  capacity, count, d = 1000, 737, 6
  buffer_obs = rng.normal(size=(capacity, d)).astype(np.float32)
  buffer_obs[count:] = np.nan  # unused rows must never matter
  obs = np.concatenate([buffer_obs[rng.integers(0, count, 40)],
                        rng.normal(size=(24, d)).astype(np.float32)])
  knn = jax.jit(pebble.knn_distance,
                static_argnames=("k", "chunk_size", "group_size"))
  # chunk 300 does not divide 1000 nor 737; group 16 does not divide 300.
  got = knn(obs, buffer_obs, count, k=5, chunk_size=300, group_size=16)
  dist = np.linalg.norm(obs[:, None] - buffer_obs[None, :count], axis=-1)
  expected = np.sort(dist, axis=1)[:, 5]
  np.testing.assert_allclose(got, expected, rtol=1e-4, atol=1e-4)
  # one chunk only, and a count that uses just a few rows
  got = knn(obs, buffer_obs, 20, k=2, chunk_size=4096, group_size=16)
  np.testing.assert_allclose(got, np.sort(dist[:, :20], axis=1)[:, 2],
                             rtol=1e-4, atol=1e-4)
  assert np.all(np.asarray(knn(obs, buffer_obs, 3, k=5, chunk_size=300,
                               group_size=16)) == 0.0)  # < k+1 states


def test_running_stats_and_reward():
  rng = np.random.default_rng(1)
  batches = [rng.normal(2.0, 3.0, size=500).astype(np.float32)
             for _ in range(4)]
  stats = pebble.init_running_stats()
  update = jax.jit(pebble.update_running_stats)
  for x in batches:
    stats = update(stats, x)
  everything = np.concatenate(batches)
  np.testing.assert_allclose(stats.mean, everything.mean(), rtol=1e-3)
  np.testing.assert_allclose(stats.std, everything.std(), rtol=1e-2)

  buffer_obs = rng.normal(size=(200, 3)).astype(np.float32)
  obs = buffer_obs[:32]
  rew, new_stats = pebble.state_entropy_reward(obs, buffer_obs, 200, stats,
                                               k=5, chunk_size=64)
  distance = pebble.knn_distance(obs, buffer_obs, 200, k=5, chunk_size=64)
  np.testing.assert_allclose(rew, distance / new_stats.std, rtol=1e-5)
  assert float(new_stats.count) > float(stats.count)

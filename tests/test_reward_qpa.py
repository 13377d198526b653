"""QPA: the policy-aligned query window and the hybrid replay batch, with
hand-computed slots, indices and counts."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from experiments.configs import qpa as qpa_config
from mrn_jax import hybrid_replay, replay, reward, train
from mrn_jax.reward import qpa, selection

# Module-scoped fixtures: keep this file on one xdist worker.
pytestmark = pytest.mark.xdist_group("reward_qpa")

LENGTH, KEEP = 4, 5  # one env: a ring of KEEP + 1 = 6 slots


def _store(num_steps):
  """One env, 4-step episodes; obs = (episode id, t), action = (t,)."""
  store = reward.init_episode_store(1, LENGTH, 2, 1, max_episodes=KEEP)
  for i in range(num_steps):
    episode, t = i // LENGTH, i % LENGTH
    store = reward.add_step(store, jnp.array([[episode, t]], jnp.float32),
                            jnp.array([[t]], jnp.float32),
                            jnp.array([float(episode)]))
  return store


@pytest.fixture(scope="module")
def wrapped_store():
  """Episodes 0–8 done, 2 steps of episode 9: episode k in slot k mod 6,
  episode 9 being written into slot 3."""
  return _store(9 * LENGTH + 2)


@pytest.fixture(scope="module")
def young_store():
  """Episodes 0–1 done, 1 step of episode 2 (slot 2)."""
  return _store(2 * LENGTH + 1)


def test_query_window_wraps_round_a_full_ring(wrapped_store):
  assert int(wrapped_store.write_slot) == 3
  slots, eligible = qpa.query_window(wrapped_store, 4)
  # Episodes 8, 7, 6, 5: slots 2, 1, 0 and, round the ring, 5. Neither the
  # episode being written (slot 3) nor episode 4 (slot 4) is in it.
  np.testing.assert_array_equal(slots, [2, 1, 0, 5])
  np.testing.assert_array_equal(eligible, [True] * 4)


def test_query_window_with_fewer_episodes_than_n(young_store):
  slots, eligible = qpa.query_window(young_store, 4)
  np.testing.assert_array_equal(slots, [1, 0, 5, 4])
  np.testing.assert_array_equal(eligible, [True, True, False, False])


@pytest.mark.parametrize("store_name,n,episodes", [
    ("wrapped_store", 3, {6, 7, 8}), ("wrapped_store", 1, {8}),
    ("young_store", 4, {0, 1})])
def test_query_segments_lie_only_in_the_window(request, store_name, n,
                                               episodes):
  store = request.getfixturevalue(store_name)
  pairs = qpa.sample_policy_aligned_pairs(store, jax.random.PRNGKey(0), 300,
                                          2, num_recent=n)
  for obs in (pairs.obs0, pairs.obs1):
    ids = np.asarray(obs[..., 0])
    assert set(np.unique(ids)) == episodes  # every one drawn, no other
    np.testing.assert_array_equal(ids[:, 0], ids[:, 1])  # one episode each
    np.testing.assert_array_equal(obs[:, 1, 1] - obs[:, 0, 1], 1.0)


def test_selected_candidates_come_from_the_window_too(wrapped_store):
  params = reward.init_ensemble(jax.random.PRNGKey(1), 2, 1, n_members=3,
                                hidden_size=8, depth=1)
  pairs = selection.select_queries(
      wrapped_store, jax.random.PRNGKey(2), params, feed_type=1,
      num_queries=20, segment_length=2, large_batch=5, num_recent=2)
  for obs in (pairs.obs0, pairs.obs1):
    assert set(np.unique(np.asarray(obs[..., 0]))) <= {7, 8}


def _buffer(capacity, num_inserted):
  """A ring whose entry written k-th has obs = action = (k,)."""
  buffer = replay.init(capacity, 1, 1)
  k = jnp.arange(num_inserted, dtype=jnp.float32)[:, None]
  zeros = jnp.zeros((num_inserted,))
  return replay.insert(buffer, k, k, k, zeros, zeros, zeros, zeros)


def test_recent_window_of_a_wrapped_and_of_a_young_buffer():
  # 13 writes into 10 slots: slots 0–2 hold writes 10–12, 3–9 writes 3–9.
  wrapped = _buffer(10, 13)
  idx, stored = hybrid_replay.recent_window(wrapped, 4)
  np.testing.assert_array_equal(idx, [2, 1, 0, 9])
  np.testing.assert_array_equal(wrapped.obs[idx, 0], [12, 11, 10, 9])
  np.testing.assert_array_equal(stored, [True] * 4)
  idx, stored = hybrid_replay.recent_window(_buffer(10, 3), 5)
  np.testing.assert_array_equal(idx, [2, 1, 0, 9, 8])
  np.testing.assert_array_equal(stored, [True] * 3 + [False] * 2)


@pytest.mark.parametrize("batch_size,fraction,recent", [
    (16, 0.25, 4), (1024, 0.5, 512), (10, 0.33, 3), (7, 0.5, 3),
    (8, 0.0, 0), (8, 1.0, 8)])
def test_hybrid_batch_has_int_omega_b_recent_transitions(batch_size, fraction,
                                                         recent):
  assert hybrid_replay.num_recent(batch_size, fraction) == recent
  # 1000 writes into 1000 slots, a window of the last 5 (writes 995–999):
  # the batch is the uniform draws of its key's first half, then the recent
  # part, all inside the window.
  buffer = _buffer(1000, 1000)
  key = jax.random.PRNGKey(3)
  batch = hybrid_replay.sample(buffer, key, batch_size, 0.99, fraction,
                               window=5)
  written = np.asarray(batch.obs[:, 0])
  assert written.shape == (batch_size,)
  uniform = np.asarray(replay.sample_indices(buffer, jax.random.split(key)[0],
                                             batch_size))
  np.testing.assert_array_equal(written[:batch_size - recent],
                                uniform[:batch_size - recent])
  assert np.all(written[batch_size - recent:] >= 995)
  assert np.sum(written >= 995) == recent + np.sum(
      uniform[:batch_size - recent] >= 995)


def test_recent_part_of_a_young_buffer_stays_in_what_is_stored():
  # 3 writes, a window of 500: recent draws only among writes 0–2 (slots).
  buffer = _buffer(1000, 3)
  idx = hybrid_replay.sample_recent_indices(buffer, jax.random.PRNGKey(4),
                                            200, window=500)
  assert set(np.unique(np.asarray(idx))) == {0, 1, 2}


def test_inactive_hybrid_batch_is_the_uniform_batch():
  buffer = _buffer(1000, 1000)
  key = jax.random.PRNGKey(5)
  inactive = hybrid_replay.hybrid_indices(buffer, key, 64, 0.5, 5,
                                          active=jnp.asarray(False))
  uniform = replay.sample_indices(buffer, jax.random.split(key)[0], 64)
  np.testing.assert_array_equal(inactive, uniform)


def test_trainer_mixes_recent_data_only_while_labels_remain():
  """The qpa row's SAC batch: half from the last N × 50 = 500 transitions
  after the unsupervised phase while labels remain, else uniform."""
  config = qpa_config.get_config("probe")
  config.batch_size = 64
  trainer = train.make_trainer(config)
  phases = trainer.reward_phases
  ts = trainer.init_state(jax.random.PRNGKey(0))
  ts = ts.replace(buffer=_buffer(trainer.capacity, 1000))  # writes 0–999
  key = jax.random.PRNGKey(6)

  def recent_count(spent, unsup):
    pbrl = ts.pbrl.replace(total_feedback=jnp.asarray(spent, jnp.int32))
    batch = phases._sample(ts.replace(pbrl=pbrl), key, jnp.asarray(unsup))
    return int(np.sum(np.asarray(batch.obs[32:, 0]) >= 500))

  assert recent_count(5, False) == 32
  expected_uniform = np.sum(np.asarray(replay.sample_indices(
      ts.buffer, jax.random.split(key)[0], 64))[32:] >= 500)
  assert recent_count(20, False) == expected_uniform  # budget spent
  assert recent_count(5, True) == expected_uniform  # unsupervised phase

"""Episode store: ring of whole episodes, windows only from committed ones."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mrn_jax import reward

# Module-scoped fixtures: keep this file on one xdist worker.
pytestmark = pytest.mark.xdist_group("reward_episodes")

ENVS, LENGTH, KEEP = 3, 8, 4


@pytest.fixture(scope="module")
def filled_store():
  """5 rounds of 3 envs (episodes 0..14), then 3 steps of round 6.

  obs = (episode id, t, 1), action = (t,), reward = episode id + t / 100.
  """
  store = reward.init_episode_store(ENVS, LENGTH, 3, 1, max_episodes=KEEP)

  @jax.jit
  def run(store):
    def step(store, i):
      round_, t = i // LENGTH, i % LENGTH
      episode = (round_ * ENVS + jnp.arange(ENVS)).astype(jnp.float32)
      obs = jnp.stack([episode, jnp.full((ENVS,), t, jnp.float32),
                       jnp.ones((ENVS,))], -1)
      action = jnp.full((ENVS, 1), t, jnp.float32)
      return reward.add_step(store, obs, action, episode + t / 100.0), None
    return jax.lax.scan(step, store, jnp.arange(5 * LENGTH + 3))[0]

  return run(store)


def test_counts(filled_store):
  assert int(filled_store.num_committed) == 15
  assert int(filled_store.num_stored) == KEEP
  assert int(filled_store.step) == 3
  assert filled_store.num_slots == KEEP + ENVS


def test_windows_come_from_stored_episodes_only(filled_store):
  pairs = jax.jit(reward.sample_segment_pairs, static_argnums=(2, 3))(
      filled_store, jax.random.PRNGKey(0), 400, 5)
  for obs, action, rew in [(pairs.obs0, pairs.action0, pairs.reward0),
                           (pairs.obs1, pairs.action1, pairs.reward1)]:
    assert obs.shape == (400, 5, 3) and action.shape == (400, 5, 1)
    episode, t = np.asarray(obs[..., 0]), np.asarray(obs[..., 1])
    assert np.all(obs[..., 2] == 1.0)  # never an empty slot
    # the 4 newest committed episodes (11..14); round 6 (15..17) is partial.
    assert set(np.unique(episode)) == {11.0, 12.0, 13.0, 14.0}
    assert np.all(episode == episode[:, :1])  # one episode per window
    np.testing.assert_array_equal(np.diff(t, axis=1), 1.0)  # contiguous
    assert t.min() == 0 and t.max() == LENGTH - 1
    np.testing.assert_array_equal(action[..., 0], t)
    np.testing.assert_allclose(rew, episode + t / 100.0, rtol=1e-6)
  # the two segments of a pair are drawn independently
  assert np.mean(pairs.obs0[:, 0, 0] != pairs.obs1[:, 0, 0]) > 0.5


def test_recent_mean_return(filled_store):
  returns = [e * LENGTH + sum(range(LENGTH)) / 100.0 for e in range(15)]
  got = reward.recent_mean_return(filled_store, n=10)
  # only 4 episodes are stored, so the mean is over those
  np.testing.assert_allclose(got, np.mean(returns[-KEEP:]), rtol=1e-5)
  np.testing.assert_allclose(reward.recent_mean_return(filled_store, n=2),
                             np.mean(returns[-2:]), rtol=1e-5)


def test_segment_longer_than_episode_fails(filled_store):
  with pytest.raises(ValueError, match="segment_length"):
    reward.sample_segment_pairs(filled_store, jax.random.PRNGKey(0), 2,
                                LENGTH + 1)

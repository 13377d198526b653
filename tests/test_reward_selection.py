"""Query selection: disagreement, entropy and k-center pick the right
candidates."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mrn_jax import reward
from mrn_jax.reward import selection

# Module-scoped fixtures: keep this file on one xdist worker.
pytestmark = pytest.mark.xdist_group("reward_selection")

SCALES = np.array([0.5, 1.0, 2.0], np.float32)  # member m: r = tanh(c_m · obs)


def crafted_params():
  """3 linear members (depth 0) reading only obs[0], with slopes SCALES."""
  w = np.zeros((3, 2, 1), np.float32)
  w[:, 0, 0] = SCALES
  return {"dense_0": {"w": jnp.asarray(w), "b": jnp.zeros((3, 1))}}


def numpy_member_probs(obs0, obs1):
  sum0 = np.tanh(SCALES[:, None, None] * obs0[None, ..., 0]).sum(-1)
  sum1 = np.tanh(SCALES[:, None, None] * obs1[None, ..., 0]).sum(-1)
  return 1.0 / (1.0 + np.exp(-(sum1 - sum0)))


@pytest.fixture(scope="module")
def store():
  """One round of 4 envs × 20 steps of random obs, action 1-d."""
  s = reward.init_episode_store(4, 20, 1, 1, max_episodes=4)
  obs = jax.random.normal(jax.random.PRNGKey(0), (20, 4, 1)) * 1.5
  def step(s, o):
    return reward.add_step(s, o, jnp.zeros((4, 1)), jnp.zeros((4,))), None
  return jax.lax.scan(step, s, obs)[0]


def test_feed_type_validation():
  assert reward.validate_feed_type("entropy") == 2
  assert reward.validate_feed_type(1) == 1
  with pytest.raises(ValueError) as error:
    reward.validate_feed_type(6)
  for text in ("0 (uniform)", "1 (disagreement)", "2 (entropy)",
               "3 (kcenter)", "4 (kcenter_disagreement)",
               "5 (kcenter_entropy)"):
    assert text in str(error.value)
  assert reward.validate_feed_type("kcenter_entropy") == 5


@pytest.mark.parametrize("feed_type", [1, 2])
def test_selection_keeps_the_highest_scores(store, feed_type):
  key = jax.random.PRNGKey(1)
  chosen = jax.jit(reward.select_queries, static_argnames=(
      "feed_type", "num_queries", "segment_length", "large_batch"))(
          store, key, crafted_params(), feed_type=feed_type, num_queries=5,
          segment_length=6, large_batch=10)
  # the same key draws the same 50 candidates
  candidates = reward.sample_segment_pairs(store, key, 50, 6)
  probs = numpy_member_probs(np.asarray(candidates.obs0),
                             np.asarray(candidates.obs1))
  if feed_type == 1:
    score = probs.std(0)
  else:
    p = probs.mean(0)
    score = -(p * np.log(p) + (1 - p) * np.log(1 - p))
  best = np.argsort(-score)[:5]
  np.testing.assert_allclose(np.sort(chosen.obs0[:, 0, 0]),
                             np.sort(np.asarray(candidates.obs0)[best, 0, 0]))
  np.testing.assert_allclose(
      selection.disagreement_score(crafted_params(), candidates),
      probs.std(0), rtol=1e-4, atol=1e-6)
  # selected scores beat the median candidate
  assert score[best].min() > np.median(score)


def test_disagreement_on_hand_made_pairs():
  # pair 0: identical segments (all members agree, std 0); pair 1: obs 0 vs 1
  # (members disagree); pair 2: obs 0 vs 10 (all saturate to p ≈ 1, small std).
  obs0 = jnp.zeros((3, 1, 1))
  obs1 = jnp.array([0.0, 1.0, 10.0])[:, None, None]
  act = jnp.zeros((3, 1, 1))
  pairs = reward.SegmentPairs(obs0=obs0, action0=act, reward0=act[..., 0],
                              obs1=obs1, action1=act, reward1=act[..., 0])
  top = selection.select_top(crafted_params(), pairs, 1, 1)
  assert float(top.obs1[0, 0, 0]) == 1.0
  score = selection.disagreement_score(crafted_params(), pairs)
  assert float(score[0]) == 0.0 and float(score[2]) < float(score[1])
  # entropy prefers the pair the mean is least sure about: identical segments
  top = selection.select_top(crafted_params(), pairs, 1, 2)
  assert float(top.obs1[0, 0, 0]) == 0.0


def test_k_center_picks_the_farthest_point_first():
  # Centers {0} (one labelled pair; the second row is unused); candidates
  # 1, 5, 3, 10, 9. Farthest from {0}: 10. Then from {0, 10}: 5 (nearest
  # distance 5, against 1, 3 and 1 for 9). Then from {0, 10, 5}: 3 (2 from
  # 5) beats 1 and 9 (1 each).
  candidates = jnp.array([[1.0], [5.0], [3.0], [10.0], [9.0]])
  centers = jnp.array([[0.0], [100.0]])
  picked = selection.k_center_greedy(candidates, centers,
                                     jnp.array([True, False]), 3)
  np.testing.assert_array_equal(picked, [3, 1, 2])
  # No labelled pairs: every candidate is infinitely far; ties go to the
  # lowest index, then farthest-first from it.
  picked = selection.k_center_greedy(candidates, centers,
                                     jnp.array([False, False]), 2)
  np.testing.assert_array_equal(picked, [0, 3])


@pytest.mark.parametrize("feed_type", [3, 4, 5])
def test_k_center_selection_against_the_labelled_pairs(store, feed_type):
  key = jax.random.PRNGKey(2)
  labelled = reward.init_preferences(4, 6, 1, 1)
  pairs = reward.sample_segment_pairs(store, jax.random.PRNGKey(3), 2, 6)
  labelled = reward.append_preferences(
      labelled, pairs.obs0, pairs.action0, pairs.obs1, pairs.action1,
      jnp.zeros(2), jnp.ones(2, bool))
  chosen = reward.select_queries(store, key, crafted_params(),
                                 feed_type=feed_type, num_queries=4,
                                 segment_length=6, large_batch=5,
                                 labelled=labelled)
  candidates = reward.sample_segment_pairs(store, key, 20, 6)
  pool = np.arange(20)
  if feed_type > 3:  # k-center over the half with the highest score
    probs = numpy_member_probs(np.asarray(candidates.obs0),
                               np.asarray(candidates.obs1))
    p = probs.mean(0)
    score = probs.std(0) if feed_type == 4 else -(
        p * np.log(p) + (1 - p) * np.log(1 - p))
    pool = np.argsort(-score, kind="stable")[:10]
  feats = lambda o0, o1: np.concatenate(
      [np.reshape(o0, (len(o0), -1)), np.reshape(o1, (len(o1), -1))], 1)
  cand = feats(np.asarray(candidates.obs0)[pool],
               np.asarray(candidates.obs1)[pool])
  centers = list(feats(np.asarray(pairs.obs0), np.asarray(pairs.obs1)))
  expected = []
  for _ in range(4):  # numpy farthest-first
    nearest = np.array([min(np.sum((c - z) ** 2) for z in centers)
                        for c in cand])
    nearest[[list(pool).index(e) for e in expected]] = -np.inf
    best = int(np.argmax(nearest))
    expected.append(pool[best])
    centers.append(cand[best])
  np.testing.assert_allclose(chosen.obs0, np.asarray(candidates.obs0)[expected],
                             rtol=1e-6)
  with pytest.raises(ValueError, match="needs the labelled pairs"):
    reward.select_queries(store, key, crafted_params(), feed_type=feed_type,
                          num_queries=4, segment_length=6, large_batch=5)

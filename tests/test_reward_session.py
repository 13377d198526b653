"""A whole feedback session: select, label, store, train."""

import jax
import numpy as np

from mrn_jax import reward

ENVS, LENGTH, QUERIES, H = 2, 30, 8, 5


def test_feedback_session_end_to_end():
  key = jax.random.PRNGKey(0)

  @jax.jit
  def setup(key):
    store = reward.init_episode_store(ENVS, LENGTH, 2, 1, max_episodes=4)
    obs = jax.random.normal(key, (2 * LENGTH, ENVS, 2))
    def step(s, o):  # true reward = obs[0]
      return reward.add_step(s, o, o[:, :1] * 0.5, o[:, 0]), None
    store = jax.lax.scan(step, store, obs)[0]
    state = reward.init_reward_learner(key, 2, 1, optimizer, hidden_size=16,
                                       depth=1)
    return store, state, reward.init_preferences(64, H, 2, 1)

  optimizer = reward.make_reward_optimizer()
  store, state, prefs = setup(key)
  session = jax.jit(reward.make_feedback_session(
      reward.make_teacher("skip"),
      reward.make_reward_trainer(optimizer, max_epochs=3),
      feed_type=1, num_queries=QUERIES, segment_length=H))
  first = session(state, prefs, store, key, True)
  later = session(state, prefs, store, key, False)

  margin = float(reward.recent_mean_return(store)) * H / LENGTH
  for new_state, new_prefs, metrics in (first, later):
    n = int(metrics["reward/labelled"])
    assert int(new_prefs.count) == n
    np.testing.assert_allclose(metrics["reward/margin"], margin, rtol=1e-5)
    # stored pairs carry the teacher's labels of their own segments
    r0 = new_prefs.obs0[:n, :, 0].sum(-1)
    r1 = new_prefs.obs1[:n, :, 0].sum(-1)
    np.testing.assert_array_equal(new_prefs.label[:n], r1 > r0)
    assert np.all(np.maximum(r0, r1) >= 0.1 * margin - 1e-5)  # skip rule
    assert 1 <= int(metrics["reward/epochs"]) <= 3
    assert not np.allclose(jax.tree.leaves(new_state.params)[0],
                           jax.tree.leaves(state.params)[0])
  # The first session labels uniform pairs; the later one (disagreement)
  # the QUERIES pairs of highest ensemble disagreement among the
  # QUERIES × large_batch candidates its key draws.
  select_key = jax.random.split(key, 3)[0]
  uniform = reward.sample_segment_pairs(store, select_key, QUERIES, H)
  candidates = reward.sample_segment_pairs(store, select_key, 10 * QUERIES, H)
  score = np.asarray(reward.selection.disagreement_score(state.params,
                                                         candidates))
  top = np.argsort(-score)[:QUERIES]
  assert score[top].min() > np.median(score)
  for (_, new_prefs, metrics), drawn, chosen in (
      (first, uniform, np.arange(QUERIES)), (later, candidates, top)):
    n = int(metrics["reward/labelled"])
    assert n > 0
    flat = lambda a, b: np.concatenate(
        [np.asarray(a).reshape(len(a), -1), np.asarray(b).reshape(len(b), -1)],
        -1)
    stored = flat(new_prefs.obs0[:n], new_prefs.obs1[:n])
    drawn = flat(drawn.obs0, drawn.obs1)
    # each stored pair is one of the chosen candidates (skipped ones left
    # out; a pair drawn twice matches twice)
    for row in stored:
      match = set(np.flatnonzero((drawn == row).all(-1)).tolist())
      assert match & set(chosen.tolist()), (sorted(match), chosen)
  assert not np.allclose(first[1].obs0[:2], later[1].obs0[:2])


def test_surf_session_labels_the_central_steps():
  key = jax.random.PRNGKey(1)
  optimizer = reward.make_reward_optimizer()
  window, ratio = 2, 3
  stored = H + 2 * window

  @jax.jit
  def run(key):
    store = reward.init_episode_store(ENVS, LENGTH, 2, 1, max_episodes=4)
    obs = jax.random.normal(key, (LENGTH, ENVS, 2))
    store = jax.lax.scan(
        lambda s, o: (reward.add_step(s, o, o[:, :1], o[:, 0]), None),
        store, obs)[0]
    state = reward.init_reward_learner(key, 2, 1, optimizer, hidden_size=16,
                                       depth=1)
    session = reward.make_surf_feedback_session(
        reward.make_teacher("oracle"),
        reward.make_surf_trainer(optimizer, batch_size=4, mu=2, window=window,
                                 crop_range=2),
        feed_type=0, num_queries=QUERIES, inv_label_ratio=ratio,
        reward_update=2, segment_length=H, window=window, batch_size=4)
    return session(state, reward.init_preferences(32, stored, 2, 1),
                   reward.init_preferences(64, stored, 2, 1), store, key)

  _, labelled, unlabelled, metrics = run(key)
  assert int(labelled.count) == QUERIES
  assert int(unlabelled.count) == QUERIES * ratio
  assert labelled.obs0.shape[1] == stored
  central = lambda x: x[:QUERIES, window:window + H, 0].sum(-1)
  np.testing.assert_array_equal(labelled.label[:QUERIES],
                                central(labelled.obs1) > central(labelled.obs0))
  assert int(metrics["reward/iterations"]) == 2 * QUERIES // 4

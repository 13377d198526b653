"""Tiny end-to-end runs of every algorithm on the fast probe task."""

import csv
import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from experiments.configs import mrn, pebble, qpa, rime, rune, sac, surf
from mrn_jax import checkpoint, reward, train
from mrn_jax.envs import probe
from mrn_jax.rl.sac import Transition


def _probe(module, **changes):
  c = module.get_config("probe")
  c.update_from_flattened_dict(changes)
  return c


def _rows(workdir):
  with open(os.path.join(workdir, "metrics.csv")) as f:
    return list(csv.DictReader(f))


def test_sac_learns_the_probe(tmp_path):
  config = _probe(sac, num_train_steps=3000, eval_frequency=3000,
                  num_seed_steps=200)
  final = train.train(config, str(tmp_path))
  rows = _rows(str(tmp_path))
  first = float(rows[0]["eval/episode_return"])
  # The updates saw the probe's true reward, minus the distance to the goal.
  updated = [r for r in rows if _value(r, "training/critic_loss") is not None]
  seen = [_value(r, "training/batch_reward") for r in updated]
  assert len(updated) > 20 and all(-3 < r < 0 for r in seen), seen
  assert all(_value(r, "training/batch_reward_std") > 0 for r in updated)
  assert all(_value(r, "training/batch_reward") is None for r in rows
             if r not in updated)  # none in the seed steps' rows
  # A random-init policy loses ≈ 0.5–1 per step; the learnt one homes in.
  assert final["eval/episode_return"] > first + 10, (first, final)
  assert final["eval/episode_return"] > -15


def _final_state(config, workdir):
  """The run's last checkpoint, restored into a fresh state's structure."""
  trainer = train.make_trainer(config)
  ckpt = checkpoint.Checkpointer(os.path.join(workdir, "checkpoints"))
  return ckpt.restore_latest(trainer.init_state(jax.random.PRNGKey(0)))


def _held_out_ranking_accuracy(reward_params, num_pairs=500, length=10):
  """How often the learned reward orders random probe segment pairs like the
  true reward (segments rolled out in numpy, never seen in training)."""
  rng = np.random.default_rng(0)
  start = rng.uniform(-1, 1, (2, num_pairs, 2))
  actions = rng.uniform(-1, 1, (2, num_pairs, length, 2))
  steps = probe.STEP_SIZE * actions
  positions = start[:, :, None] + np.cumsum(steps, axis=2)  # after each step
  obs = np.concatenate([start[:, :, None], positions[:, :, :-1]], axis=2)
  true_return = -np.linalg.norm(positions, axis=-1).sum(-1)
  learned = np.asarray(reward.mean_reward(
      reward_params, jnp.asarray(obs, jnp.float32),
      jnp.asarray(actions, jnp.float32))).sum(-1)
  return np.mean((true_return[1] > true_return[0]) ==
                 (learned[1] > learned[0]))


def _value(row, key):
  """A metrics.csv cell as a float, None where the chunk did not produce it."""
  cell = row.get(key, "")
  return None if cell in ("", None) else float(cell)


@pytest.mark.parametrize("module", [pebble, mrn], ids=["pebble", "mrn"])
def test_pbrl_run_learns_and_spends_exactly_its_label_budget(tmp_path, module):
  # 3000 steps, 40 labels in 8 sessions of 5 (at 200, 300, ..., 900), reward
  # training long enough to fit them.
  config = _probe(module, num_train_steps=3000, eval_frequency=1000,
                  **{"reward.max_feedback": 40, "reward.reward_update": 100})
  final = train.train(config, str(tmp_path))
  state = _final_state(config, str(tmp_path))
  rows = _rows(str(tmp_path))
  # The learned reward ranks unseen segments like the true one (chance 0.5;
  # its std over 500 pairs is 0.022), and the policy trained on it improves
  # on the initial one (random policy ≈ -55 over the 50 steps).
  accuracy = _held_out_ranking_accuracy(state.pbrl.reward.params)
  assert accuracy > 0.65, accuracy
  first_return = float(rows[0]["eval/episode_return"])
  assert final["eval/episode_return"] > first_return + 15, (first_return, final)
  assert final["pbrl/total_feedback"] == 40
  assert final["pbrl/labelled_pairs"] == 40
  assert final["pbrl/num_sessions"] == 8
  spent = [_value(r, "pbrl/total_feedback") for r in rows[1:]]
  # Sessions before the chunks starting at 200..900, logged at 300..1000.
  assert spent == [0, 0] + [5.0 * i for i in range(1, 9)] + [40] * 20
  assert all(_value(r, "pbrl/accuracy") is not None for r in rows[3:11])
  assert _value(rows[11], "pbrl/accuracy") is None  # budget spent: no session
  intrinsic = [_value(r, "training/intrinsic_reward") for r in rows[1:3]]
  assert not intrinsic[0] and intrinsic[1] > 0  # seed, then the unsup phase
  # The reward the SAC updates saw: the intrinsic one in the unsupervised
  # phase, then r̂ (a tanh, in [-1, 1]) from the first session on.
  seen = [_value(r, "training/batch_reward") for r in rows[1:]]
  assert seen[0] is None and seen[1] == pytest.approx(intrinsic[1], rel=1e-5)
  assert all(-1 <= r <= 1 for r in seen[2:]), seen
  assert all(_value(r, "training/batch_reward_std") > 0 for r in rows[3:])
  if module is mrn:
    meta_steps = [_value(r, "meta/steps") or 0 for r in rows[1:]]
    # N = 50: a bilevel step at every multiple of 50 after the first session
    # (200) while labels remain (250 to 850: one in the chunk from 200, two
    # in each to 800), none once the session at 900 spent the budget.
    assert meta_steps[2:9] == [1] + [2] * 6 and meta_steps[9:] == [0] * 21
    # What the bilevel steps do to ψ (one Adam step each, the only updates
    # of ψ between sessions): test_train_invariants.py.
  else:
    assert _value(rows[-1], "meta/steps") is None


def test_skip_teacher_never_exceeds_the_budget(tmp_path, monkeypatch):
  """B-Pref's skip rule (no label when both segments' returns are below
  ε_skip × margin) skips every pair on the probe with ε_skip = 0.1, whose
  returns are negative: the threshold, a tenth of a segment's mean return,
  is above them all. With ε_skip = 1 the threshold is the mean return
  itself: some pairs are skipped, most labelled, and the budget of 12 (five
  queries a session) is met exactly."""
  monkeypatch.setitem(reward.teachers.TEACHERS, "skip",
                      reward.teachers.TeacherSpec(eps_skip=1.0))
  config = _probe(pebble, **{"reward.teacher": "skip",
                             "reward.max_feedback": 12,
                             "num_train_steps": 800})
  final = train.train(config, str(tmp_path))
  assert final["pbrl/total_feedback"] == 12
  assert final["pbrl/labelled_pairs"] == 12
  rows = _rows(str(tmp_path))
  labelled = [_value(r, "pbrl/labelled") for r in rows]
  per_session = [n for n in labelled if n is not None]
  assert sum(per_session) == 12 and len(per_session) >= 3, per_session
  assert all(0 <= n <= 5 for n in per_session), per_session
  assert any(n < 5 for n in per_session[:2]), per_session  # skipped pairs


def _distinct_pairs(prefs, count):
  pairs = np.concatenate([np.asarray(prefs.obs0[:count]).reshape(count, -1),
                          np.asarray(prefs.obs1[:count]).reshape(count, -1)],
                         axis=1)
  return len({p.tobytes() for p in pairs})


def test_k_center_selection_in_the_trainer(tmp_path):
  """Feed types 3, 4 and 5 (k-center on all candidates, on the most
  disagreeing half, on the highest-entropy half). Two sessions of 5 labels,
  the first uniform (the trainer's rule) and the second k-center against the
  first's pairs. Type 3 in a 400-step PEBBLE probe run: both sessions, its
  budget of 10 spent exactly, 10 different pairs (k-center picks the
  candidate farthest from the labelled and picked ones, never one twice).
  Types 4 and 5 run their second session in their own trainer from that
  run's checkpoint of step 300 (after the first session, before the
  second), with the same checks."""
  def config(feed_type):
    return _probe(pebble, num_train_steps=400, checkpoint_frequency=100,
                  **{"reward.feed_type": feed_type,
                     "reward.max_feedback": 10})
  workdir = str(tmp_path / "3")
  final = train.train(config(3), workdir)
  assert final["pbrl/num_sessions"] == 2, final
  assert final["pbrl/total_feedback"] == 10, final
  assert final["pbrl/labelled_pairs"] == 10, final
  prefs = _final_state(config(3), workdir).pbrl.prefs
  assert int(prefs.count) == 10
  assert _distinct_pairs(prefs, 10) == 10
  ckpt = checkpoint.Checkpointer(os.path.join(workdir, "checkpoints"))
  assert ckpt.steps() == [300, 400]
  for feed_type in (4, 5):
    trainer = train.make_trainer(config(feed_type))
    ts = ckpt.restore(300, jax.eval_shape(trainer.init_state,
                                          jax.random.PRNGKey(0)))
    assert int(ts.pbrl.total_feedback) == 5 and int(ts.pbrl.prefs.count) == 5
    ts, (metrics,) = trainer.reward_phases.before_chunk(ts, 300)
    assert metrics["pbrl/labelled"] == 5, (feed_type, metrics)
    assert int(ts.pbrl.total_feedback) == 10, feed_type
    assert int(ts.pbrl.prefs.count) == 10, feed_type
    assert _distinct_pairs(ts.pbrl.prefs, 10) == 10, feed_type


def _episodes_holding(store, segments):
  """For each segment (H, obs_size), the store slots whose episode holds it
  as a window of consecutive steps."""
  obs = np.asarray(store.obs)
  length = segments.shape[1]
  found = []
  for segment in np.asarray(segments):
    found.append({slot for slot in range(obs.shape[0])
                  for t in range(obs.shape[1] - length + 1)
                  if np.array_equal(obs[slot, t:t + length], segment)})
  return found


@pytest.mark.parametrize("module", [surf, rune, rime, qpa],
                         ids=["surf", "rune", "rime", "qpa"])
def test_surf_rune_rime_and_qpa_runs_spend_exactly_their_label_budget(
    tmp_path, module):
  # The probe config, 600 steps: 20 labels in 4 sessions of 5 (200..500).
  # QPA's window: the latest 2 of the probe's 50-step episodes.
  config = _probe(module, num_train_steps=600,
                  **({"qpa.num_recent_episodes": 2}
                     if module is qpa else {}))
  final = train.train(config, str(tmp_path))
  state = _final_state(config, str(tmp_path))
  rows = _rows(str(tmp_path))
  assert final["pbrl/total_feedback"] == 20
  assert final["pbrl/labelled_pairs"] == 20
  assert final["pbrl/num_sessions"] == 4
  pbrl, buffer = state.pbrl, state.buffer
  if config.algo == "rime":
    # The warm start ran in the unsupervised chunk (100–200) only; every
    # session's epochs were counted (at most reward_update = 5 each), and
    # the KL statistics took trusted pairs.
    warm = [_value(r, "rime/warm_start_loss") for r in rows[1:4]]
    assert warm[0] is None and warm[1] > 0 and warm[2] is None, warm
    sessions = [_value(r, "pbrl/epochs") for r in rows]
    assert int(pbrl.reward.rime.epochs) == sum(n for n in sessions if n)
    assert 4 <= int(pbrl.reward.rime.epochs) <= 20
    assert float(pbrl.reward.rime.kl.count) > 0
    low, high = pbrl.reward.rime.entropy_min, pbrl.reward.rime.entropy_max
    assert 0 <= float(low) < float(high) < np.inf
    assert any(_value(r, "pbrl/trusted") for r in rows)
    return
  if config.algo == "qpa":
    # One env, 50-step episodes: episode k sits in slot k. The last session
    # (step 500, episodes 0–9 done) drew its 5 pairs from episodes 8 and 9.
    assert reward.ensemble_size(pbrl.reward.params) == 1
    last = slice(15, 20)
    for segments in (pbrl.prefs.obs0[last], pbrl.prefs.obs1[last]):
      for slots in _episodes_holding(pbrl.episodes, segments):
        assert slots and slots <= {8, 9}, slots
    return
  if config.algo == "rune":
    assert pbrl.unlabelled is None
    # The buffer holds the plain learned reward: RUNE's bonus is added at
    # sampling time only.
    n = int(buffer.size)
    plain = reward.mean_reward(pbrl.reward.params, buffer.obs[:n],
                               buffer.action[:n])
    np.testing.assert_allclose(buffer.reward[:n], plain, rtol=1e-4,
                               atol=1e-5)
    assert float(reward.reward_std(pbrl.reward.params, buffer.obs[:n],
                                   buffer.action[:n]).mean()) > 1e-4
    return
  # SURF: 10 + 10 stored steps (window 5 each side of the 10 labelled), and
  # inv_label_ratio (10) unlabelled pairs per query of each session.
  assert pbrl.prefs.obs0.shape[1] == config.reward.segment_length + 10
  assert int(pbrl.unlabelled.count) == 4 * 5 * config.surf.inv_label_ratio
  fractions = [_value(r, "pbrl/pseudo_label_fraction") for r in rows]
  assert any(f is not None for f in fractions)


def test_rune_update_sees_the_decaying_bonus():
  trainer = train.make_trainer(_probe(rune))
  ts = trainer.init_state(jax.random.PRNGKey(0))
  obs = jax.random.normal(jax.random.PRNGKey(2), (8, trainer.obs_size))
  action = jax.random.uniform(jax.random.PRNGKey(3), (8, trainer.action_size),
                              minval=-1, maxval=1)
  batch = Transition(obs=obs, action=action, next_obs=obs,
                     reward=jnp.arange(8.0), discount=jnp.ones(8))
  std = reward.reward_std(ts.pbrl.reward.params, batch.obs, batch.action)
  assert float(std.min()) > 0
  for step in (0, 200_000):
    seen = trainer.reward_phases.update_reward(
        ts.replace(env_steps=jnp.asarray(step, jnp.int32)), batch)
    beta = 0.05 * (1 - 1e-5) ** step
    np.testing.assert_allclose(seen, batch.reward + beta * std, rtol=1e-5,
                               atol=1e-7)
  plain = train.make_trainer(_probe(pebble)).reward_phases.update_reward(ts, batch)
  np.testing.assert_array_equal(plain, batch.reward)

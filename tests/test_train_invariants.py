"""Trainer invariants on the probe task, where every quantity is known.

One MRN run (module-scoped, one compile) is driven chunk by chunk the way
``train.train`` drives it, and recorded: 2 envs, 5-step episodes, 3 updates
per env step, a 12-label budget asked 5 at a time (so the last session would
overshoot), and a bilevel step every 50 steps.
"""

import re

import jax
import jax.extend
import jax.numpy as jnp
import numpy as np
import pytest

from experiments.configs import mrn
from mrn_jax import envs, evaluation, reward, train
from mrn_jax.reward import episodes as episode_store
from mrn_jax.envs import probe

pytestmark = pytest.mark.xdist_group("train_invariants")

NUM_ENVS, LENGTH, UPDATES, RESET_UPDATES = 2, 5, 3, 7
CHUNK = 100  # env steps per chunk: 50 iterations
ITERATIONS = CHUNK // NUM_ENVS


def _config():
  c = mrn.get_config("tiny")
  c.task = "point_probe"
  c.env_overrides.episode_length = LENGTH
  c.num_envs = NUM_ENVS
  c.num_train_steps = 6 * CHUNK
  c.num_seed_steps = CHUNK
  c.unsup.num_unsup_steps = CHUNK
  c.unsup.reset_update = RESET_UPDATES
  c.update_to_data = UPDATES / NUM_ENVS  # UPDATES per vectorised step
  c.batch_size = 16
  c.log_frequency = CHUNK
  c.eval_frequency = 6 * CHUNK
  c.num_eval_episodes = 2
  c.reward.segment_length = LENGTH
  c.reward.reward_batch = 5
  c.reward.max_feedback = 12
  c.reward.num_interact = CHUNK
  c.reward.num_episodes = 10
  c.meta.num_meta_steps = 50
  c.progress_bar = False
  return c


def _host(tree):
  return jax.tree.map(np.asarray, jax.device_get(tree))


@pytest.fixture(scope="module")
def run():
  trainer = train.make_trainer(_config())
  firsts = []
  feedback = trainer.reward_phases.feedback

  def recording_feedback(ts, key, first):
    firsts.append(bool(first))
    return feedback(ts, key, first)

  trainer.reward_phases.feedback = recording_feedback
  ts = trainer.init_state(jax.random.PRNGKey(0))
  chunks = []
  for step in range(0, trainer.config.num_train_steps, CHUNK):
    before = _host(ts)
    ts, (extra,) = trainer.reward_phases.before_chunk(ts, step)
    after_session = _host(ts)
    ts, metrics = trainer.train_chunk(ts)
    chunks.append(dict(step=step, before=before, session=after_session,
                       extra=extra, metrics=_host(metrics), after=_host(ts)))
  return trainer, chunks, firsts


def test_every_phase_does_updates_per_step_updates(run):
  _, chunks, _ = run
  counts = [int(c["after"].sac.num_updates) for c in chunks]
  per_chunk = ITERATIONS * UPDATES
  # An iteration at t updates on the t transitions stored, then steps the
  # envs (the official order). seed: none, nor at t = 100 (updates need more
  # than num_seed_steps stored); unsup: 3 per iteration; the first session's
  # step (t = 200) has none (its slot is the critic reset's catch-up); then 3
  # per iteration, the bilevel step taking one of them.
  unsup = per_chunk - UPDATES
  first = unsup + unsup + RESET_UPDATES
  assert counts == [0, unsup, first, first + per_chunk,
                    first + 2 * per_chunk, first + 3 * per_chunk]
  meta_steps = [float(c["metrics"].get("meta/steps", 0)) for c in chunks]
  # At steps 250, 300 and 350, multiples of N = 50 past the first session
  # (200); the one at 300 after that step's session, on its labels; none
  # once the session at 400 has spent the budget.
  assert meta_steps == [0, 0, 1, 2, 0, 0]


class _At:
  """A train state's step count alone: what the schedule reads."""

  def __init__(self, env_steps):
    self.env_steps = jnp.asarray(env_steps, jnp.int32)


def _official_schedule(config):
  """The official scripts' schedule at one env, from their run loop: at loop
  step s (s transitions stored) an update runs if s > num_seed_steps, except
  at s = num_seed_steps + num_unsup_steps (with an unsupervised phase), whose
  slot is the first session with the critic reset's catch-up; sessions at
  that step, then every num_interact steps; MRN's bilevel step in place of
  the update where s > that step and s % num_meta_steps == 0."""
  seed, unsup = config.num_seed_steps, config.unsup.num_unsup_steps
  first, n = seed + unsup, config.meta.num_meta_steps
  steps = range(config.num_train_steps)
  update = [s > seed and not (unsup and s == first) for s in steps]
  session = [s >= first and (s - first) % config.reward.num_interact == 0
             for s in steps]
  bilevel = [s > first and s % n == 0 for s in steps]
  return update, session, bilevel


def test_one_env_at_ratio_one_keeps_the_official_schedule():
  """With 1 env and ``update_to_data`` 1, seed steps, unsupervised steps,
  sessions and bilevel steps fall at the official code's env steps. Our
  iteration at ``env_steps`` t updates on the t transitions stored and then
  stores transition t + 1, as the official loop's step s = t does; a session
  at s runs before the iteration at t = s, so before that step's update or
  bilevel step, as in the official loop."""
  config = _config()
  config.num_envs, config.update_to_data = 1, 1.0
  config.num_seed_steps, config.unsup.num_unsup_steps = 30, 40
  config.reward.num_interact, config.meta.num_meta_steps = 50, 20
  config.log_frequency, config.eval_frequency = 10, 300
  config.num_train_steps = 300
  trainer = train.make_trainer(config)
  assert trainer.updates_per_step == 1
  pbrl = trainer.reward_phases
  update, session, bilevel = _official_schedule(config)
  ours_update = [bool(pbrl.update_branches(_At(t))[1] == 1)
                 for t in range(config.num_train_steps)]
  ours_bilevel = [bool(pbrl.meta_due(_At(t)))
                  for t in range(config.num_train_steps)]
  ours_session = [pbrl.session_due(s) for s in range(config.num_train_steps)]
  assert ours_update == update
  assert ours_session == session
  assert ours_bilevel == bilevel
  assert sum(update) == 300 - 1 - 30 - 1  # one idle slot: the catch-up's


def test_update_to_data_that_num_envs_cannot_meet_is_refused():
  from mrn_jax import config as config_lib
  config = _config()
  for ratio, per_step in ((0.3, "0.6"), (0.75, "1.5")):
    config.update_to_data = ratio
    with pytest.raises(config_lib.ConfigError) as refused:
      config_lib.validate(config)
    assert str(refused.value) == (
        f"config.update_to_data={ratio} with config.num_envs=2 asks for "
        f"{per_step} SAC updates per vectorised step; update_to_data × "
        "num_envs must be a whole number >= 1")
  config.update_to_data = 0.5  # one update per vectorised step: met
  config_lib.validate(config)


def test_label_budget_cuts_the_last_session(run):
  _, chunks, _ = run
  spent = [int(c["session"].pbrl.total_feedback) for c in chunks]
  assert spent == [0, 0, 5, 10, 12, 12]  # the third session labels 2, not 5
  assert [float(c["extra"].get("pbrl/labelled", -1)) for c in chunks] == [
      -1, -1, 5, 5, 2, -1]
  assert int(chunks[-1]["after"].pbrl.prefs.count) == 12


def test_critic_reset_and_catch_up_only_at_the_first_session(run):
  _, chunks, firsts = run
  assert firsts == [True, False, False]  # sessions at 200, 300, 400
  first, later = chunks[2], chunks[3]
  adam_count = lambda s: int(s.sac.critic_opt_state[0].count)
  assert adam_count(first["session"]) == RESET_UPDATES  # fresh optimizer
  changed = jax.tree.leaves(jax.tree.map(
      lambda a, b: np.abs(a - b).max(), first["before"].sac.critic_params,
      first["session"].sac.critic_params))
  assert max(changed) > 0
  for c in chunks[3:]:
    assert adam_count(c["session"]) == adam_count(c["before"])
    jax.tree.map(np.testing.assert_array_equal, c["before"].sac.critic_params,
                 c["session"].sac.critic_params)
  # The session's step has no update of its own: its slot is the catch-up.
  assert adam_count(later["before"]) == (RESET_UPDATES +
                                         (ITERATIONS - 1) * UPDATES)


def _assert_buffer_relabelled(state):
  buffer, params = state.buffer, state.pbrl.reward.params
  n = int(buffer.size)
  expected = reward.mean_reward(params, buffer.obs[:n], buffer.action[:n])
  np.testing.assert_allclose(buffer.reward[:n], expected, rtol=1e-5,
                             atol=1e-6)


def test_stored_reward_is_the_reward_model_after_sessions_and_meta_steps(run):
  _, chunks, _ = run
  for c in chunks[2:]:
    _assert_buffer_relabelled(c["session"])  # after a feedback session
    _assert_buffer_relabelled(c["after"])  # after bilevel steps and inserts
  before, after = chunks[2]["session"], chunks[2]["after"]
  moved = jax.tree.leaves(jax.tree.map(
      lambda a, b: np.abs(a - b).max(), before.pbrl.reward.params,
      after.pbrl.reward.params))
  assert max(moved) > 0  # the bilevel steps changed ψ inside the chunk


def _adam_count(state) -> int:
  """Steps the reward optimizer (Adam, shared by the sessions' training and
  the bilevel step) has taken."""
  counts = {int(np.max(leaf)) for path, leaf in
            jax.tree_util.tree_flatten_with_path(state.pbrl.reward.opt_state)[0]
            if "count" in jax.tree_util.keystr(path)}
  assert len(counts) == 1, counts
  return counts.pop()


def test_bilevel_steps_are_the_only_updates_of_psi_inside_a_chunk(run):
  """ψ moves inside a chunk exactly when bilevel steps run, by one Adam step
  each: at the multiples of N = 50 past the first session (200) while labels
  are left (250; 300 and 350), none once the budget is spent (the session at
  400 spends it) or before. The same run without the bilevel step (PEBBLE)
  keeps ψ fixed between sessions."""
  _, chunks, _ = run
  expected = {0: 0, 100: 0, 200: 1, 300: 2, 400: 0, 500: 0}
  for c in chunks:
    steps = int(c["metrics"].get("meta/steps", 0))
    assert steps == expected[c["step"]], (c["step"], steps)
    advanced = _adam_count(c["after"]) - _adam_count(c["session"])
    assert advanced == steps, (c["step"], advanced, steps)
    moved = max(jax.tree.leaves(jax.tree.map(
        lambda a, b: float(np.abs(a - b).max()), c["session"].pbrl.reward.params,
        c["after"].pbrl.reward.params)))
    assert (moved > 0) == (steps > 0), (c["step"], moved)


def test_buffer_flags_and_next_obs_at_episode_boundaries(run):
  _, chunks, _ = run
  buffer = chunks[0]["after"].buffer  # seed phase: 50 iterations x 2 envs
  n = ITERATIONS * NUM_ENVS
  assert int(buffer.size) == n
  obs = buffer.obs[:n].reshape(ITERATIONS, NUM_ENVS, 2)
  action = buffer.action[:n].reshape(ITERATIONS, NUM_ENVS, 2)
  next_obs = buffer.next_obs[:n].reshape(ITERATIONS, NUM_ENVS, 2)
  trunc = buffer.truncation[:n].reshape(ITERATIONS, NUM_ENVS)
  ends = (np.arange(1, ITERATIONS + 1) % LENGTH == 0)[:, None]
  np.testing.assert_array_equal(trunc, np.broadcast_to(ends, trunc.shape))
  assert not buffer.terminal[:n].any()
  # next_obs is the true next state, also at a boundary (not the reset obs).
  np.testing.assert_allclose(
      next_obs, obs + probe.STEP_SIZE * np.clip(action, -1, 1), atol=1e-6)
  inside, boundary = ~ends[:-1, 0], ends[:-1, 0]
  np.testing.assert_allclose(obs[1:][inside], next_obs[:-1][inside])
  assert not np.isclose(obs[1:][boundary], next_obs[:-1][boundary]).all(-1).any()


def test_recent_episode_returns_are_whole_episode_returns(run):
  _, chunks, _ = run
  state, metrics = chunks[0]["after"], chunks[0]["metrics"]
  n = ITERATIONS * NUM_ENVS
  rewards = state.buffer.true_reward[:n].reshape(ITERATIONS // LENGTH, LENGTH,
                                                 NUM_ENVS)
  returns = rewards.sum(1).mean(-1)  # per episode round, mean over envs
  recent = state.recent_returns
  np.testing.assert_allclose(recent, returns[::-1][:len(recent)], rtol=1e-5)
  np.testing.assert_allclose(metrics["training/episode_return_recent"],
                             returns[-1], rtol=1e-5)
  assert int(state.num_episodes) == ITERATIONS // LENGTH * NUM_ENVS
  assert returns[-1] < -LENGTH * 0.05  # a whole episode, not one step


def test_episode_store_holds_whole_episodes(run):
  trainer, chunks, _ = run
  state = chunks[0]["after"]
  store = state.pbrl.episodes
  n = ITERATIONS * NUM_ENVS
  obs = state.buffer.obs[:n].reshape(ITERATIONS // LENGTH, LENGTH, NUM_ENVS, 2)
  assert int(store.num_committed) == ITERATIONS // LENGTH * NUM_ENVS
  assert int(store.step) == ITERATIONS % LENGTH == 0
  for age in range(int(store.num_stored)):
    slot = (int(store.write_slot) - 1 - age) % store.num_slots
    round_, env = divmod(int(store.num_committed) - 1 - age, NUM_ENVS)
    np.testing.assert_array_equal(store.obs[slot], obs[round_, :, env])
  # Sampled segments follow the probe's dynamics step to step: none
  # straddles a reset.
  seg_obs, seg_action, _, _ = episode_store.sample_segments(
      store, jax.random.PRNGKey(0), 64, 3)
  np.testing.assert_allclose(
      seg_obs[:, 1:], seg_obs[:, :-1] + probe.STEP_SIZE * np.clip(
          seg_action[:, :-1], -1, 1), atol=1e-6)


def test_evaluator_return_and_success_on_the_probe():
  length, episodes = 20, 4
  env = envs.make("point_probe", num_envs=episodes, auto_reset=False,
                  episode_length=length)
  key = jax.random.PRNGKey(3)
  start = np.asarray(env.reset(key).obs)

  def simulate(policy):
    x, ret, success = start.copy(), np.zeros(episodes), np.zeros(episodes)
    for _ in range(length):
      x = x + probe.STEP_SIZE * np.clip(policy(x), -1, 1)
      distance = np.linalg.norm(x, axis=-1)
      ret -= distance
      success = np.maximum(success, distance < probe.SUCCESS_RADIUS)
    return ret, success

  homing = lambda x: -x / probe.STEP_SIZE
  for policy, succeeds in ((homing, 1.0), (lambda x: 0 * x, 0.0)):
    evaluate = evaluation.make_evaluator(
        env, lambda params, obs, p=policy: jnp.asarray(p(obs)), length)
    metrics = jax.jit(evaluate)(None, key)
    ret, success = simulate(policy)
    np.testing.assert_allclose(metrics["eval/episode_return"], ret.mean(),
                               rtol=1e-5)
    assert float(metrics["eval/success"]) == success.mean() == succeeds


def test_chunk_does_not_copy_the_reward_column_each_iteration(run):
  """No buffer column is copied in the chunk but inside the relabel's own
  loop (whose carry is (chunk index, rewards, ...); it runs only where due).
  A switch branch that relabelled the buffer made XLA copy the (capacity,)
  reward column in every iteration, bilevel step or not (MRN ran at 0.8×
  SAC's steps/s at 256×2); a scan body that read the buffer in the update's
  switch and then wrote it with the env step's insert made XLA copy the
  reward and observation columns in every iteration."""
  trainer = run[0]
  ts = trainer.init_state(jax.random.PRNGKey(1))
  text = trainer.train_chunk.lower(ts).compile().as_text()
  column = f"f32[{trainer.capacity}]"
  relabel_carry = f"(s32[], {column}, s32[], {column})"
  buffer_copy = re.compile(rf"= \w+\[{trainer.capacity}[\],]\S* copy\(")
  computation, copies = "", []
  for line in text.splitlines():
    if line and not line.startswith(" ") and "{" in line:
      computation = line  # the header of an HLO computation
    elif buffer_copy.search(line) and relabel_carry not in computation:
      copies.append(computation.split(" ")[0])
  assert copies == []


def _trip_counts(jaxpr, scope: str, trips: int = 1) -> set[int]:
  """How many times per call the ops under ``jax.named_scope(scope)`` in
  ``jaxpr`` run: the products of the lengths of the scans around them."""
  counts = set()
  for eqn in jaxpr.eqns:
    if scope in str(eqn.source_info.name_stack):
      counts.add(trips)
    inner = trips * eqn.params["length"] if eqn.primitive.name == "scan" else (
        trips)
    for sub in jax.extend.core.jaxprs_in_params(eqn.params):
      counts |= _trip_counts(sub, scope, inner)
  return counts


def test_bilevel_step_and_relabel_run_once_per_block_not_per_iteration(run):
  """MRN's bilevel branch in every iteration's switch, and the relabel
  after it, made XLA copy ψ, its Adam moments and the reward column on
  every iteration: MRN ran at 0.78× SAC's steps/s at 256×2. The chunk now
  scans blocks of ``num_meta_steps / num_envs`` iterations whose switch has
  no bilevel branch, and runs a block's first update, where the bilevel step
  is due, before the block's scan."""
  trainer = run[0]
  ts = trainer.init_state(jax.random.PRNGKey(1))
  jaxpr = jax.make_jaxpr(trainer._chunk)(ts).jaxpr
  block = trainer.config.meta.num_meta_steps // NUM_ENVS
  assert _trip_counts(jaxpr, "bilevel_step") == {ITERATIONS // block}
  assert _trip_counts(jaxpr, "relabel") == {ITERATIONS // block}
  assert trainer.reward_phases.meta_block_iterations() == block

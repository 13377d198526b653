"""PrefPPO: ``train.train`` on the probe spends exactly its label budget,
learns from the state-entropy reward in the unsupervised phase and from the
learned reward after it; the value-head reset at the first session; PPO's
traced epoch count; a relaunch of the finished run.

The probe config (``experiments/configs/prefppo.py:probe``): one 400-step
rollout per chunk, 800 unsupervised steps, sessions of 5 labels at 800,
1200 and 1600 (budget 15), 2400 steps. The module shares one run (``run``)
of two seeds in one program (one compile). A second, resumed run to check
that the same seed gives the same result would compile everything again
(about 20 s here): ``tests/test_train.py`` checks that property of
``train`` for SAC, and the chunk is one pure jitted function of the state.
"""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from experiments.configs import ppo as ppo_configs
from experiments.configs import prefppo as prefppo_configs
from mrn_jax import config as config_lib
from mrn_jax import logger, train
from mrn_jax.ppo import learner as learner_lib
from mrn_jax.ppo.trainer import PPOState, PPOTrainer
from mrn_jax.ppo import prefppo

# Module-scoped fixtures: keep this file on one xdist worker.
pytestmark = pytest.mark.xdist_group("prefppo")

UNSUP_END, BUDGET, SESSIONS = 800, 15, (800, 1200, 1600)
NUM_SEEDS, LAST_STEP = 2, 2400


@pytest.fixture(scope="module")
def run(tmp_path_factory):
  config = prefppo_configs.get_config("probe")
  config.num_seeds = NUM_SEEDS
  workdir = str(tmp_path_factory.mktemp("prefppo") / "run")
  last = train.train(config, workdir, progress_bar=False)
  rows = {(int(r["seed"]), int(r["step"])): r
          for r in logger.read_metrics(workdir)}
  return dict(config=config, workdir=workdir, last=last, rows=rows)


def _value(row, key):
  return float(row[key]) if row.get(key, "") != "" else None


def _steps(run):
  return sorted({step for _, step in run["rows"] if step})


def test_configs_load_and_validate():
  for arg in ["tiny", "probe", *ppo_configs.TASKS,
              *(f"{t}_cpu" for t in ppo_configs.TASKS)]:
    config = prefppo_configs.get_config(arg)
    assert config.algo == "prefppo" and config.num_seed_steps == 0
    config_lib.validate(config)
  walker = prefppo_configs.get_config("walker_walk")
  assert (walker.unsup.num_unsup_steps, walker.ppo.unsup_num_epochs,
          walker.reward.feed_type) == (32_000, 50, 1)
  assert (walker.reward.max_feedback, walker.reward.reward_batch) == (100, 10)
  assert walker.num_envs == 32 and walker.ppo.lr == 5e-5  # ppo.py's B-Pref
  hammer = prefppo_configs.get_config("hammer")
  assert (hammer.reward.max_feedback, hammer.reward.reward_batch) == (
      10_000, 50)
  bad = prefppo_configs.get_config("probe")
  bad.num_seed_steps = 400
  with pytest.raises(config_lib.ConfigError, match="config.num_seed_steps"):
    config_lib.validate(bad)


def test_train_spends_exactly_its_label_budget(run):
  last, rows = run["last"], run["rows"]
  assert last["pbrl/total_feedback"] == BUDGET  # the mean over the seeds
  assert last["pbrl/labelled_pairs"] == BUDGET
  assert last["pbrl/num_sessions"] == len(SESSIONS)
  # A session runs before the chunk that starts at its step, so the row of
  # that chunk's end shows it.
  for seed in range(NUM_SEEDS):
    spent = {step: _value(rows[seed, step], "pbrl/total_feedback")
             for step in _steps(run)}
    assert spent == {400: 0, 800: 0, 1200: 5, 1600: 10, 2000: 15,
                     2400: 15}, seed
    assert _value(rows[seed, LAST_STEP], "pbrl/labelled_pairs") == BUDGET
    assert _value(rows[seed, LAST_STEP], "pbrl/num_sessions") == 3
    assert np.isfinite(_value(rows[seed, LAST_STEP], "eval/episode_return"))
  assert (_value(rows[0, LAST_STEP], "training/reward_mean") !=
          _value(rows[1, LAST_STEP], "training/reward_mean"))  # two runs


def test_intrinsic_reward_before_the_first_session_learned_after(run):
  for (seed, step), row in run["rows"].items():
    if not step:
      continue
    intrinsic = _value(row, "training/intrinsic_reward")
    used = _value(row, "training/reward_mean")
    if step <= UNSUP_END:  # the k-NN distance over its running std, > 0
      assert intrinsic is not None and intrinsic > 0, (seed, step)
      assert used == pytest.approx(intrinsic, rel=1e-5), (seed, step)
    else:  # the tanh ensemble's mean: in (−1, 1)
      assert intrinsic is None, (seed, step)
      assert -1 < used < 1, (seed, step)


def test_relaunch_on_the_finished_workdir_reports_it_complete(run, capsys):
  capsys.readouterr()
  again = train.train(run["config"], run["workdir"], progress_bar=False)
  assert "is complete (2400 steps)" in capsys.readouterr().out
  assert again == run["last"]


@pytest.fixture(scope="module")
def probe():
  """A one-seed probe trainer (building it compiles nothing) and fresh
  learner parameters: one compile of the learner's init for the tests
  below."""
  trainer = PPOTrainer(prefppo_configs.get_config("probe"))
  params, opt_state = trainer._init_learner(jax.random.PRNGKey(4))
  return trainer, params, opt_state


def test_first_session_resets_the_value_head_only(probe):
  trainer, params, _ = probe
  config = trainer.config
  ts = PPOState(params=params, **{  # after_session reads the params alone
      f.name: None for f in dataclasses.fields(PPOState)
      if f.name != "params"})
  keys = list(jax.random.split(jax.random.PRNGKey(5), 2))
  after_session = jax.jit(trainer.reward_phases.after_session)
  first = jax.device_get(after_session(ts, jnp.asarray(True), keys).params)
  later = jax.device_get(after_session(ts, jnp.asarray(False), keys).params)
  before = jax.device_get(ts.params)
  jax.tree.map(np.testing.assert_array_equal, later, before)  # untouched
  layers = lambda p: p["value"]["params"]["MLP_0"]
  head = f"Dense_{config.ppo.hidden_depth}"
  assert not np.allclose(layers(first)[head]["kernel"],
                         layers(before)[head]["kernel"])
  np.testing.assert_array_equal(layers(first)[head]["bias"], 0.0)
  jax.tree.map(np.testing.assert_array_equal, first["policy"],
               before["policy"])
  for name, layer in layers(before).items():
    if name != head:
      jax.tree.map(np.testing.assert_array_equal, layer, layers(first)[name])


def test_update_runs_a_traced_number_of_epochs(probe):
  """PrefPPO's learner runs up to max(num_epochs, unsup_num_epochs) = 8
  epochs; a traced count of all of them is the static update, 0 none."""
  trainer, params, opt_state = probe
  learner = trainer.learner
  assert learner.config.num_epochs == 8
  key = jax.random.PRNGKey(1)
  n = 2 * learner.config.minibatch_size
  batch = learner_lib.Batch(
      obs=jax.random.normal(key, (n, 2)), action=jnp.ones((n, 2)),
      log_prob=jnp.full(n, -2.0), advantage=jnp.arange(n, dtype=jnp.float32),
      target=jnp.ones(n))
  update = jax.jit(learner.update)
  every, _, every_metrics = update(params, opt_state, batch, key, 0.2)
  traced, _, traced_metrics = update(params, opt_state, batch, key, 0.2,
                                     jnp.int32(8))
  none, _, _ = update(params, opt_state, batch, key, 0.2, jnp.int32(0))
  jax.tree.map(lambda a, b: np.testing.assert_allclose(a, b, rtol=1e-6,
                                                      atol=1e-8),
               every, traced)
  np.testing.assert_allclose(every_metrics["training/policy_loss"],
                             traced_metrics["training/policy_loss"],
                             rtol=1e-6)
  jax.tree.map(np.testing.assert_array_equal, none, params)


def test_visited_states_are_a_ring():
  visited = prefppo.add_visited(prefppo.VisitedStates(
      obs=jnp.zeros((3, 1)), count=jnp.int32(2)), jnp.array([[1.0], [2.0]]))
  np.testing.assert_array_equal(visited.obs[:, 0], [2.0, 0.0, 1.0])
  assert int(visited.count) == 4

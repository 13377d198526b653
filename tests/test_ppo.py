"""PPO: hand-computed losses, the jitted chunk, learning the probe task,
config validation, and ``train.train`` driving the PPO trainer.

One probe trainer is compiled for the module (``run``); the ``train.train``
test compiles its own, as ``train`` does ahead of time.
"""

import json
import math
import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from experiments.configs import ppo as ppo_configs
from mrn_jax import config as config_lib
from mrn_jax import chunks, envs, logger, train
from mrn_jax.ppo import losses, networks
from mrn_jax.ppo.config import validate_ppo
from mrn_jax.ppo.trainer import PPOTrainer
from mrn_jax.ppo import prefppo
from mrn_jax.ppo.rollout import learned_reward, true_reward

# Module-scoped fixtures: keep this file on one xdist worker.
pytestmark = pytest.mark.xdist_group("ppo")


def _host(tree):
  return jax.tree.map(np.asarray, jax.device_get(tree))


# -- losses ------------------------------------------------------------------
def test_gae_hand_computed():
  # γ = λ = 0.5, so γλ = 0.25. Two envs (columns), 3 steps, rewards 1, 2, 3,
  # values 10, 20, 30, bootstrap V(s_3) = 40 for both.
  # Env A: step 0 hits the time limit (truncation; V(last obs) = 8), step 2
  # terminates.
  #   t=2: δ = 3 + 0.5·0·… − 30 = −27;                A = −27 (chain cut)
  #   t=1: δ = 2 + 0.5·30 − 20 = −3;                  A = −3 + 0.25·(−27) = −9.75
  #   t=0: δ = 1 + 0.5·8 − 10 = −5 (bootstrap from 8, not from V(s_1) = 20);
  #        the chain is cut by the episode end:      A = −5
  # Env B: no episode end.
  #   t=2: δ = 3 + 0.5·40 − 30 = −7;                  A = −7
  #   t=1: δ = 2 + 0.5·30 − 20 = −3;                  A = −3 + 0.25·(−7) = −4.75
  #   t=0: δ = 1 + 0.5·20 − 10 = 1;                   A = 1 + 0.25·(−4.75) = −0.1875
  # Value targets are A + V.
  rewards = jnp.array([[1.0, 1.0], [2.0, 2.0], [3.0, 3.0]])
  values = jnp.array([[10.0, 10.0], [20.0, 20.0], [30.0, 30.0]])
  bootstrap = jnp.array([40.0, 40.0])
  terminations = jnp.array([[0.0, 0.0], [0.0, 0.0], [1.0, 0.0]])
  truncations = jnp.array([[1.0, 0.0], [0.0, 0.0], [0.0, 0.0]])
  # Read only where truncated: the 99s must not matter.
  truncation_values = jnp.array([[8.0, 99.0], [99.0, 99.0], [99.0, 99.0]])
  advantages, targets = losses.gae(rewards, values, bootstrap, terminations,
                                   truncations, truncation_values, lam=0.5,
                                   gamma=0.5)
  expected = np.array([[-5.0, -0.1875], [-9.75, -4.75], [-27.0, -7.0]])
  np.testing.assert_allclose(advantages, expected, rtol=1e-6)
  np.testing.assert_allclose(targets, expected + np.asarray(values), rtol=1e-6)


def test_gae_lambda_one_is_the_discounted_return():
  rewards = jnp.arange(1.0, 6.0)[:, None]
  values = jnp.zeros((5, 1))
  zeros = jnp.zeros((5, 1))
  _, targets = losses.gae(rewards, values, jnp.array([10.0]), zeros, zeros,
                          zeros, lam=1.0, gamma=0.9)
  returns = [sum(0.9**(k - t) * (k + 1) for k in range(t, 5)) + 0.9**(5 - t) * 10
             for t in range(5)]
  np.testing.assert_allclose(targets[:, 0], returns, rtol=1e-6)


def test_clipped_surrogate_hand_computed():
  # ε = 0.2, old log-prob 0, so ρ = exp(new):
  #   ρ=1.5, A=+1: min(1.5, 1.2) = 1.2   clipped (no gradient)
  #   ρ=0.5, A=+1: min(0.5, 0.8) = 0.5   unclipped
  #   ρ=1.1, A=−2: min(−2.2, −2.2) = −2.2 inside the clip range
  #   ρ=1.5, A=−1: min(−1.5, −1.2) = −1.5 unclipped (pessimistic side)
  #   ρ=0.5, A=−1: min(−0.5, −0.8) = −0.8 clipped (no gradient)
  # L = −mean(1.2, 0.5, −2.2, −1.5, −0.8) = 0.56; ∂L/∂log ρ_i = −ρ_i·A_i/5
  # where unclipped: [0, −0.1, 0.44, 0.3, 0].
  ratio = jnp.array([1.5, 0.5, 1.1, 1.5, 0.5])
  advantages = jnp.array([1.0, 1.0, -2.0, -1.0, -1.0])
  old = jnp.zeros(5)
  loss, grad = jax.value_and_grad(losses.clipped_surrogate_loss)(
      jnp.log(ratio), old, advantages, 0.2)
  np.testing.assert_allclose(loss, 0.56, rtol=1e-6)
  np.testing.assert_allclose(grad, [0.0, -0.1, 0.44, 0.3, 0.0], atol=1e-6)
  np.testing.assert_allclose(
      losses.clip_fraction(jnp.log(ratio), old, 0.2), 0.8)
  assert float(losses.approx_kl(old, old)) == 0.0
  assert float(losses.value_loss(jnp.array([1.0, 3.0]),
                                 jnp.array([0.0, 0.0]))) == 5.0


def test_gaussian_log_prob_and_entropy():
  mean = jnp.array([[0.5, -1.0]])
  log_std = jnp.log(jnp.array([[2.0, 0.5]]))
  action = jnp.array([[1.5, 0.0]])
  expected = jax.scipy.stats.norm.logpdf(action, mean, jnp.exp(log_std)).sum()
  np.testing.assert_allclose(losses.gaussian_log_prob(mean, log_std, action),
                             [expected], rtol=1e-6)
  entropy = sum(0.5 * math.log(2 * math.pi * math.e * s**2) for s in (2.0, 0.5))
  np.testing.assert_allclose(losses.gaussian_entropy(log_std), [entropy],
                             rtol=1e-6)


def test_running_stats_merge_equals_whole_batch():
  data = np.random.default_rng(0).normal(3.0, 2.0, (300, 4)).astype(np.float32)
  stats = networks.init_stats(4)
  for part in np.split(data, [10, 110]):
    stats = networks.update_stats(stats, jnp.asarray(part))
  assert float(stats.count) == 300
  np.testing.assert_allclose(stats.mean, data.mean(0), rtol=1e-5)
  np.testing.assert_allclose(stats.var, data.var(0), rtol=1e-4)
  normed = networks.normalize(stats, jnp.asarray(data), clip=10.0)
  np.testing.assert_allclose(normed.mean(0), 0.0, atol=1e-4)


# -- configs -----------------------------------------------------------------
@pytest.mark.parametrize("arg", ["tiny", "probe", *ppo_configs.TASKS,
                                 *(f"{t}_cpu" for t in ppo_configs.TASKS)])
def test_configs_load_and_validate(arg):
  config = ppo_configs.get_config(arg)
  assert config.algo == "ppo"
  validate_ppo(config, learns_reward=False)
  assert config.task in envs.list_tasks()


def test_bpref_values():
  walker = ppo_configs.get_config("walker_walk")
  p = walker.ppo
  assert (walker.num_envs, p.unroll_length, p.minibatch_size, p.lr) == (
      32, 500, 64, 5e-5)
  assert (p.clip, p.gae_lambda, p.num_epochs, p.entropy_coef) == (
      0.4, 0.92, 20, 0.0)
  assert (p.hidden_dim, p.hidden_depth, walker.num_train_steps) == (
      256, 3, 4_000_000)
  quadruped = ppo_configs.get_config("quadruped_walk")
  assert (quadruped.num_envs, quadruped.ppo.minibatch_size,
          quadruped.ppo.gae_lambda) == (16, 128, 0.9)
  button = ppo_configs.get_config("button-press")
  assert (button.ppo.lr, button.ppo.minibatch_size, button.ppo.unroll_length,
          button.num_train_steps) == (3e-4, 128, 250, 3_000_000)


@pytest.mark.parametrize("field,value,match", [
    ("log_frequency", 1000, "config.log_frequency: 1000 must be a multiple of "
     "num_envs × ppo.unroll_length"),
    ("ppo.minibatch_size", 401, "config.ppo.minibatch_size: 401 is larger "
     "than a rollout"),
    ("ppo.clip", 1.5, r"config.ppo.clip: must be in \(0, 1\)"),
    ("ppo.gae_lambda", -0.1, r"config.ppo.gae_lambda: must be in \[0, 1\]"),
    ("ppo.lr", 0.0, "config.ppo.lr: must be a finite number > 0"),
    ("ppo.unroll_length", 0, "config.ppo.unroll_length: must be a positive"),
    ("ppo.clip_schedule", "cosine", "config.ppo.clip_schedule: unknown"),
    ("ppo.activation", "gelu", "config.ppo.activation: unknown"),
    ("ppo.discount", 0.0, r"config.ppo.discount: must be in \(0, 1\]"),
    ("ppo.max_grad_norm", -1.0, "config.ppo.max_grad_norm: must be"),
])
def test_validate_ppo_names_the_field(field, value, match):
  config = ppo_configs.get_config("probe")
  section = config
  *parents, leaf = field.split(".")
  for p in parents:
    section = section[p]
  section[leaf] = value
  with pytest.raises(config_lib.ConfigError, match=match):
    validate_ppo(config, learns_reward=False)


def test_clip_schedule_and_step_rewards():
  config = ppo_configs.get_config("walker_walk")  # linear from 0.4
  owner = type("Owner", (), {"config": config})()
  clip = lambda step: float(PPOTrainer._clip(owner, jnp.int32(step)))
  assert clip(0) == pytest.approx(0.4)
  assert clip(config.num_train_steps // 4) == pytest.approx(0.3)
  assert clip(config.num_train_steps) == 0.0
  # each family's reward phases choose the reward of every env step
  assert prefppo.PrefPPOPhases.step_reward is learned_reward
  assert prefppo.TrueReward.step_reward is true_reward


# -- the trainer on the probe task -------------------------------------------
@pytest.fixture(scope="module")
def run():
  """The probe trainer: two states from the same seed after one chunk, and
  evaluations before and after the probe config's whole run."""
  config = ppo_configs.get_config("probe")
  trainer = PPOTrainer(config)
  first = trainer.init_run_state()
  twin = trainer.init_run_state()
  eval_before = trainer.run_eval(first, 0)[0]
  first, metrics = trainer.train_chunk(first)
  twin, _ = trainer.train_chunk(twin)
  after_one = (_host(first), _host(twin), _host(metrics))
  ts = first
  while int(ts.env_steps) < config.num_train_steps:
    ts, _ = trainer.train_chunk(ts)
  eval_after = trainer.run_eval(ts, int(ts.env_steps))[0]
  return dict(trainer=trainer, config=config, after_one=after_one,
              eval_before=eval_before, eval_after=eval_after, final=ts)


def test_chunk_compiles_once_runs_and_is_deterministic(run):
  trainer, config = run["trainer"], run["config"]
  first, twin, metrics = run["after_one"]
  assert trainer.train_chunk._cache_size() == 1  # 1 + 1 + 3 calls, 1 trace
  assert int(first.env_steps) == config.log_frequency
  assert int(run["final"].env_steps) == config.num_train_steps
  for key in ("policy_loss", "value_loss", "entropy", "approx_kl",
              "clip_fraction", "episode_return_recent"):
    assert np.isfinite(metrics[f"training/{key}"]), key
  assert metrics[chunks.PRESENT_KEY] == {}
  assert all(np.all(np.isfinite(x)) for x in jax.tree.leaves(first)
             if np.issubdtype(np.asarray(x).dtype, np.floating))
  # 50-step episodes: 40 episodes ended in the chunk, the mean of the last
  # batch is logged.
  assert int(first.num_episodes) == config.log_frequency // 50
  assert metrics["training/episode_return_recent"] < 0
  assert float(first.obs_stats.count) == config.log_frequency
  jax.tree.map(np.testing.assert_array_equal, first, twin)
  host = chunks.host_metrics(metrics)[0]
  assert set(host) >= {"training/policy_loss", "training/approx_kl",
                       "health/policy_param_norm"}


def test_ppo_learns_the_probe(run):
  # At init the deterministic policy (mean ≈ 0) stays put: return ≈ −50 ×
  # the mean start distance ≈ −38; the optimum walks to the goal (≈ −4 for
  # a start within the unit square); a random policy drifts (≈ −40).
  before = run["eval_before"]["eval/episode_return"]
  after = run["eval_after"]["eval/episode_return"]
  assert before < -25, before
  assert after > -12 and after > before + 20, (before, after)


def test_train_drives_the_ppo_trainer(tmp_path):
  """``train.train`` on a PPO config: the algorithm table sends it to
  ``PPOTrainer``; checkpoints and a relaunch of the complete run."""
  config = ppo_configs.get_config("probe")
  config.num_train_steps = 2 * config.log_frequency
  config.eval_frequency = config.log_frequency
  workdir = str(tmp_path / "run")
  last = train.train(config, workdir, progress_bar=False)
  assert np.isfinite(last["eval/episode_return"])
  assert np.isfinite(last["training/policy_loss"])
  rows = logger.read_metrics(workdir)
  assert [int(r["step"]) for r in rows] == [0, 2000, 4000]
  again = train.train(config, workdir, progress_bar=False)  # complete: resume
  assert again["eval/episode_return"] == last["eval/episode_return"]


def test_extending_a_run_whose_clip_schedule_ends_at_its_horizon_is_refused(
    tmp_path):
  """The linear clip schedule decays ε to 0 at ``num_train_steps``: a resume
  with a new horizon would make ε jump (from 0 at the end of a finished run
  to half the initial ε when it is doubled), so it is refused before
  anything is compiled or written; a constant schedule may be extended."""
  config = ppo_configs.get_config("probe")
  config.ppo.clip_schedule = "linear"
  workdir = str(tmp_path)
  with open(os.path.join(workdir, "config.json"), "w") as f:
    f.write(config.to_json_best_effort())
  longer = ppo_configs.get_config("probe")
  longer.ppo.clip_schedule = "linear"
  longer.num_train_steps = 2 * config.num_train_steps
  with pytest.raises(logger.RunDirError,
                     match=r"num_train_steps=8000, and ppo.clip_schedule="
                     r"'linear' \(the clip ε decays to 0 at num_train_steps"
                     r"\): num_train_steps=16000 here would change it"):
    train.train(longer, workdir, progress_bar=False)
  assert os.listdir(workdir) == ["config.json"]
  assert json.load(open(os.path.join(workdir, "config.json")))[
      "num_train_steps"] == 8000
  # The same horizon resumes; a constant schedule may be extended.
  logger.check_workdir(workdir, config, config_lib.horizon_users(config))
  for c in (config, longer):
    c.ppo.clip_schedule = "constant"
  assert config_lib.horizon_users(longer) == []
  with open(os.path.join(workdir, "config.json"), "w") as f:
    f.write(config.to_json_best_effort())
  logger.check_workdir(workdir, longer, config_lib.horizon_users(longer))

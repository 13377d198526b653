"""The adapter, checked as the official scripts use it.

The env is built the way the official ``utils.make_env`` and
``utils.make_metaworld_env`` build it (their lines are repeated here, since
the checkout is not needed by these tests): ``dmc2gym.make(...)`` then
``env.seed``; ``ALL_V2_ENVIRONMENTS[name]()``, the two attributes, then
``TimeLimit(NormalizedBoxEnv(env, seed), env.max_path_length)``, with a
stand-in for the checkout's ``NormalizedBoxEnv`` written from its code (a
``gym.Env`` proxy that rescales [-1, 1] actions to the env's bounds). The
loops are the scripts' loops: ``reset() -> obs``, ``step(a) -> (obs, reward,
done, info)``, ``done_no_max`` from ``env._max_episode_steps``, success as
``max(success, info['success'])``.
"""

import numpy as np
import pytest

import gym
from gym.spaces import Box
from gym.wrappers.time_limit import TimeLimit


class ProxyEnv(gym.Env):
  """The checkout's ``rlkit.envs.proxy_env.ProxyEnv``, as it reads."""

  def __init__(self, wrapped_env):
    self._wrapped_env = wrapped_env
    self.action_space = wrapped_env.action_space
    self.observation_space = wrapped_env.observation_space

  def reset(self, **kwargs):
    return self._wrapped_env.reset(**kwargs)

  def step(self, action):
    return self._wrapped_env.step(action)

  def __getattr__(self, attr):
    if attr == "_wrapped_env":
      raise AttributeError()
    return getattr(self._wrapped_env, attr)


class NormalizedBoxEnv(ProxyEnv):
  """The checkout's ``NormalizedBoxEnv`` (no obs normalisation), as it reads."""

  def __init__(self, env, seed):
    ProxyEnv.__init__(self, env)
    ub = np.ones(self._wrapped_env.action_space.shape)
    self.action_space = Box(-1 * ub, ub)
    self.action_space.seed(seed)
    self.observation_space.seed(seed)

  def step(self, action):
    lb = self._wrapped_env.action_space.low
    ub = self._wrapped_env.action_space.high
    scaled = np.clip(lb + (action + 1.) * 0.5 * (ub - lb), lb, ub)
    return self._wrapped_env.step(scaled)


def make_dmc(name, seed):
  import dmc2gym
  domain, task = name.split("_", 1)
  env = dmc2gym.make(domain_name=domain, task_name=task, seed=seed,
                     visualize_reward=False)
  env.seed(seed)
  assert env.action_space.low.min() >= -1
  assert env.action_space.high.max() <= 1
  return env


def make_metaworld(name, seed):
  import metaworld.envs.mujoco.env_dict as _env_dict
  env_cls = _env_dict.ALL_V2_ENVIRONMENTS[name]
  env = env_cls()
  env._freeze_rand_vec = False
  env._set_task_called = True
  env = TimeLimit(NormalizedBoxEnv(env, seed), env.max_path_length)
  env.seed(seed)
  return env


def run_episode(env, policy, limit=2000):
  """The scripts' loop for one episode: (steps, return, success, infos,
  done_no_max of the last step, observations)."""
  obs = env.reset()
  observations, done, steps, ret, success = [obs], False, 0, 0.0, 0.0
  done_no_max = None
  while not done and steps < limit:
    action = policy(obs)
    obs, reward, done, extra = env.step(action)
    done = float(done)
    done_no_max = 0 if steps + 1 == env._max_episode_steps else done
    steps += 1
    ret += reward
    success = max(success, extra.get("success", 0.0))
    observations.append(obs)
  return steps, ret, success, extra, done_no_max, observations


@pytest.fixture(scope="module")
def walker():
  return make_dmc("walker_walk", seed=1)


@pytest.fixture(scope="module")
def button():
  np.random.seed(1)  # utils.set_seed_everywhere seeds the global RNG first
  return make_metaworld("button-press-v2", seed=1)


def test_dmc_episode_ends_at_1000_steps(walker):
  assert walker._max_episode_steps == 1000
  steps, ret, _, extra, done_no_max, obs = run_episode(
      walker, lambda o: walker.action_space.sample())
  assert steps == 1000
  assert done_no_max == 0  # a time-limit end: the scripts bootstrap there
  assert 0.0 <= ret <= 1000.0
  assert {"internal_state", "discount"} <= set(extra)
  assert all(o.shape == (24,) for o in obs)


def test_dmc_spaces_and_obs(walker):
  assert walker.observation_space.shape == (24,)
  assert walker.action_space.shape == (6,)
  assert np.all(walker.action_space.low == -1)
  assert np.all(walker.action_space.high == 1)
  obs = walker.reset()
  assert obs.shape == (24,) and obs.dtype == np.float64
  for _ in range(50):
    a = walker.action_space.sample()
    assert a.dtype == np.float32 and np.all(np.abs(a) <= 1)
    obs, reward, done, _ = walker.step(a)
    assert isinstance(done, (bool, np.bool_)) and not done
    assert 0.0 <= reward <= 1.0


def test_dmc_rejects_actions_outside_unit_box(walker):
  walker.reset()
  with pytest.raises(AssertionError):
    walker.step(np.full(6, 1.5, dtype=np.float32))


def test_dmc_action_rescaled_to_task_bounds(walker):
  inner = walker.env
  true = inner._true_action_space
  np.testing.assert_allclose(inner._convert_action(np.ones(6)), true.high)
  np.testing.assert_allclose(inner._convert_action(-np.ones(6)), true.low)


def test_dmc_seeded_like_the_scripts():
  a, b = make_dmc("walker_walk", seed=3), make_dmc("walker_walk", seed=3)
  np.testing.assert_array_equal(a.reset(), b.reset())
  np.testing.assert_array_equal(a.action_space.sample(),
                                b.action_space.sample())
  c = make_dmc("walker_walk", seed=4)
  assert not np.array_equal(make_dmc("walker_walk", seed=3).reset(), c.reset())


def test_metaworld_episode_ends_at_500_steps(button):
  assert button._max_episode_steps == 500
  for _ in range(2):  # the second reset must work after the limit
    steps, _, success, extra, done_no_max, obs = run_episode(
        button, lambda o: button.action_space.sample())
    assert steps == 500
    assert done_no_max == 0
    assert extra["TimeLimit.truncated"] is True
    assert "success" in extra and success in (0.0, 1.0)
    assert all(o.shape == (39,) for o in obs)


def test_metaworld_spaces(button):
  assert button.observation_space.shape == (39,)
  assert button.action_space.shape == (4,)
  assert np.all(button.action_space.low == -1)
  assert np.all(button.action_space.high == 1)
  a = button.action_space.sample()
  assert np.all(np.abs(a) <= 1)


def test_metaworld_v2_names_are_v3_classes():
  import metaworld.envs.mujoco.env_dict as _env_dict
  from metaworld.env_dict import ALL_V3_ENVIRONMENTS
  cls = _env_dict.ALL_V2_ENVIRONMENTS["button-press-v2"]
  assert issubclass(cls, ALL_V3_ENVIRONMENTS["button-press-v3"])
  assert len(_env_dict.ALL_V2_ENVIRONMENTS) == len(
      [n for n in ALL_V3_ENVIRONMENTS if n.endswith("-v3")])
  assert _env_dict.ALL_V1_ENVIRONMENTS == {}


def test_metaworld_reward_and_success_through_info():
  """A scripted press: success comes through info['success'] and the
  reward is v3's v2-version reward (the v2 benchmark's), up to 10."""
  import metaworld.envs.mujoco.env_dict as _env_dict
  from metaworld.policies import SawyerButtonPressV3Policy
  np.random.seed(0)
  env = make_metaworld("button-press-v2", seed=0)
  policy = SawyerButtonPressV3Policy()
  steps, ret, success, extra, _, _ = run_episode(
      env, lambda o: np.clip(policy.get_action(o), -1, 1))
  assert steps == 500
  assert success == 1.0
  assert 0.0 < ret <= 10.0 * 500
  inner = env.env._wrapped_env
  assert isinstance(inner, _env_dict.ALL_V2_ENVIRONMENTS["button-press-v2"])
  assert inner.reward_function_version == "v2"


def test_metaworld_resets_drawn_from_global_numpy_rng():
  """Unfrozen, each reset draws a new goal from the global numpy RNG that
  the scripts seed: same seed, same goals; new reset, new goal."""
  def goals(seed):
    np.random.seed(seed)
    env = make_metaworld("button-press-v2", seed=seed)
    out = []
    for _ in range(2):
      env.reset()
      out.append(env.env._wrapped_env._target_pos.copy())
    return out
  a, b = goals(5), goals(5)
  np.testing.assert_array_equal(a[0], b[0])
  np.testing.assert_array_equal(a[1], b[1])
  assert not np.array_equal(a[0], a[1])


def test_time_limit_old_api():
  class Forever(gym.Env):
    action_space = Box(-1.0, 1.0, (1,))
    observation_space = Box(-1.0, 1.0, (1,))

    def reset(self):
      return np.zeros(1)

    def step(self, action):
      return np.zeros(1), 1.0, False, {}

  env = TimeLimit(Forever(), 3)
  with pytest.raises(AssertionError):
    env.step(np.zeros(1))
  assert env.reset().shape == (1,)
  dones = [env.step(np.zeros(1))[2] for _ in range(3)]
  assert dones == [False, False, True]
  assert env._max_episode_steps == 3


def test_gym_env_seed_is_a_no_op_as_in_old_gym():
  """The scripts' Meta-world env.seed reaches gym.Env.seed through
  NormalizedBoxEnv, and old gym's does nothing."""
  assert gym.Env().seed(3) is None

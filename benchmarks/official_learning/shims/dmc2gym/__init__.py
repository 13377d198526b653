"""``dmc2gym.make`` on real DeepMind Control, with the old gym API.

The official scripts call ``dmc2gym.make(domain_name=..., task_name=...,
seed=..., visualize_reward=False)`` and expect what the checkout's own
``custom_dmc2gym`` returns through ``gym.make``: the env wrapped in a
``TimeLimit`` of ``episode_length // frame_skip`` steps (1000 for the suite's
tasks), the observation dict flattened in the suite's key order into one
float64 vector, actions in [-1, 1] rescaled linearly to the task's action
bounds, the suite seeded through ``task_kwargs={'random': seed}`` and the
spaces through ``env.seed(seed)``, and ``info`` holding ``internal_state``
(the physics state before the step) and ``discount``. That behaviour is
rewritten here for dm-control 1.x (the checkout's copy registers through old
gym's registry, which the harness venv does not have); states only, no pixels.
"""

import numpy as np

from dm_control import suite
from dm_env import specs

from gym import core, spaces
from gym.wrappers.time_limit import TimeLimit


def _spec_to_box(spec_list):
  lows, highs = [], []
  for s in spec_list:
    dim = int(np.prod(s.shape))
    if isinstance(s, specs.BoundedArray):
      zeros = np.zeros(dim, dtype=np.float32)
      lows.append(s.minimum + zeros)
      highs.append(s.maximum + zeros)
    else:
      bound = np.inf * np.ones(dim, dtype=np.float32)
      lows.append(-bound)
      highs.append(bound)
  return spaces.Box(np.concatenate(lows).astype(np.float32),
                    np.concatenate(highs).astype(np.float32),
                    dtype=np.float32)


def _flatten_obs(obs):
  return np.concatenate(
      [np.array([v]) if np.isscalar(v) else np.asarray(v).ravel()
       for v in obs.values()], axis=0)


class DMCWrapper(core.Env):
  """A dm_control suite task as an old-API gym env (states only)."""

  def __init__(self, domain_name, task_name, task_kwargs, visualize_reward,
               environment_kwargs=None, frame_skip=1):
    assert "random" in task_kwargs, "a seed is needed (task_kwargs['random'])"
    self._frame_skip = frame_skip
    self._env = suite.load(domain_name=domain_name, task_name=task_name,
                           task_kwargs=task_kwargs,
                           visualize_reward=visualize_reward,
                           environment_kwargs=environment_kwargs)
    self._true_action_space = _spec_to_box([self._env.action_spec()])
    self._norm_action_space = spaces.Box(
        low=-1.0, high=1.0, shape=self._true_action_space.shape,
        dtype=np.float32)
    self._observation_space = _spec_to_box(
        self._env.observation_spec().values())
    self.current_state = None
    self.seed(task_kwargs["random"])

  def __getattr__(self, name):
    if name.startswith("_"):
      raise AttributeError(name)
    return getattr(self._env, name)

  @property
  def observation_space(self):
    return self._observation_space

  @property
  def action_space(self):
    return self._norm_action_space

  def seed(self, seed=None):
    self._true_action_space.seed(seed)
    self._norm_action_space.seed(seed)
    self._observation_space.seed(seed)

  def _convert_action(self, action):
    action = np.asarray(action, dtype=np.float64)
    true, norm = self._true_action_space, self._norm_action_space
    action = (action - norm.low) / (norm.high - norm.low)
    action = action * (true.high - true.low) + true.low
    return action.astype(np.float32)

  def step(self, action):
    action = np.asarray(action)
    norm = self._norm_action_space
    assert action.shape == norm.shape, (action.shape, norm.shape)
    assert np.all(action >= norm.low) and np.all(action <= norm.high), (
        f"action outside [-1, 1]: {action}")
    action = self._convert_action(action)
    reward = 0.0
    extra = {"internal_state": self._env.physics.get_state().copy()}
    for _ in range(self._frame_skip):
      time_step = self._env.step(action)
      reward += time_step.reward or 0.0
      done = time_step.last()
      if done:
        break
    self.current_state = _flatten_obs(time_step.observation)
    extra["discount"] = time_step.discount
    return self.current_state, reward, done, extra

  def reset(self):
    time_step = self._env.reset()
    self.current_state = _flatten_obs(time_step.observation)
    return self.current_state

  def render(self, mode="rgb_array", height=84, width=84, camera_id=0):
    return self._env.physics.render(height=height, width=width,
                                    camera_id=camera_id)


def make(domain_name, task_name, seed=1, visualize_reward=True,
         from_pixels=False, height=84, width=84, camera_id=0, frame_skip=1,
         episode_length=1000, environment_kwargs=None, time_limit=None,
         channels_first=True):
  del height, width, camera_id, channels_first
  if from_pixels:
    raise NotImplementedError("the harness's dmc2gym gives states only")
  task_kwargs = {}
  if seed is not None:
    task_kwargs["random"] = seed
  if time_limit is not None:
    task_kwargs["time_limit"] = time_limit
  env = DMCWrapper(domain_name, task_name, task_kwargs, visualize_reward,
                   environment_kwargs, frame_skip)
  return TimeLimit(env, (episode_length + frame_skip - 1) // frame_skip)

"""Old gym's ``TimeLimit``: ``done`` becomes True at ``max_episode_steps``.

As in old gym, the scripts read ``env._max_episode_steps`` (to tell a
time-limit end from a terminal one, ``done_no_max``), and a time-limit end
that the env did not end itself is marked ``info['TimeLimit.truncated']``.
"""

from gym.core import Wrapper


class TimeLimit(Wrapper):

  def __init__(self, env, max_episode_steps=None):
    super().__init__(env)
    if max_episode_steps is None:
      max_episode_steps = env.spec.max_episode_steps
    self._max_episode_steps = int(max_episode_steps)
    self._elapsed_steps = None

  def step(self, action):
    assert self._elapsed_steps is not None, (
        "Cannot call env.step() before calling reset()")
    observation, reward, done, info = self.env.step(action)
    self._elapsed_steps += 1
    if self._elapsed_steps >= self._max_episode_steps:
      info["TimeLimit.truncated"] = not done
      done = True
    return observation, reward, done, info

  def reset(self, **kwargs):
    self._elapsed_steps = 0
    return self.env.reset(**kwargs)

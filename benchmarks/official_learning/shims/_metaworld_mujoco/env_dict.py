"""Served as ``metaworld.envs.mujoco.env_dict``: the official scripts' v2
names backed by metaworld 3.1.1's v3 classes, with the old gym API.

The official ``utils.make_metaworld_env`` does::

    env_cls = _env_dict.ALL_V2_ENVIRONMENTS[name]   # e.g. 'button-press-v2'
    env = env_cls()
    env._freeze_rand_vec = False
    env._set_task_called = True
    env = TimeLimit(NormalizedBoxEnv(env, seed), env.max_path_length)

``ALL_V2_ENVIRONMENTS['<task>-v2']`` is a subclass of metaworld 3.1.1's
``ALL_V3_ENVIRONMENTS['<task>-v3']`` whose ``reset`` returns the observation
alone and whose ``step`` returns ``(obs, reward, done, info)`` with
``done = terminated`` (always False in Meta-world: the 500-step
``max_path_length`` is ended by the script's ``TimeLimit``). Being a subclass,
the two attributes the script sets reach the real env: unfrozen, the task's
object and goal positions are drawn anew at each reset from the global numpy
RNG (v3's ``seeded_rand_vec`` is False), which the script seeds. ``info`` is
v3's, ``success`` included. v3's reward for these classes is its
``reward_function_version='v2'`` reward, the v2 benchmark's. ``ALL_V1_ENVIRONMENTS``
is empty (the scripts look there only for names missing from v2).
"""

from metaworld.env_dict import ALL_V3_ENVIRONMENTS


def _old_api(v3_cls, v2_name):
  """A subclass of ``v3_cls`` with old gym's reset/step."""

  def reset(self, **kwargs):
    obs, _ = v3_cls.reset(self, **kwargs)
    return obs

  def step(self, action):
    obs, reward, terminated, truncated, info = v3_cls.step(self, action)
    del truncated  # the script's TimeLimit ends the episode at 500 steps
    return obs, float(reward), bool(terminated), info

  name = v3_cls.__name__.replace("V3", "V2") + "FromV3"
  return type(name, (v3_cls,), {
      "reset": reset, "step": step, "__module__": __name__,
      "__doc__": f"{v2_name}: {v3_cls.__name__} with old gym's API."})


ALL_V2_ENVIRONMENTS = {
    name[:-len("-v3")] + "-v2": _old_api(cls, name[:-len("-v3")] + "-v2")
    for name, cls in ALL_V3_ENVIRONMENTS.items() if name.endswith("-v3")
}
ALL_V1_ENVIRONMENTS = {}

"""Old gym's ``Env`` and ``Wrapper`` (the 0.17-era semantics)."""


class Env:
  """Old gym's base environment.

  As in old gym, ``seed`` is a no-op here: a subclass that does not define
  its own (the checkout's ``ProxyEnv``/``NormalizedBoxEnv``) seeds nothing
  through it. The official ``make_metaworld_env`` relies on that: its
  ``env.seed(cfg.seed)`` reaches ``NormalizedBoxEnv``, which seeds only its
  own action/observation spaces (in its ``__init__``), and Meta-world's reset
  randomisation draws from the global numpy RNG that
  ``utils.set_seed_everywhere`` seeds.
  """

  metadata = {"render.modes": []}
  reward_range = (-float("inf"), float("inf"))
  spec = None
  action_space = None
  observation_space = None

  def step(self, action):
    raise NotImplementedError

  def reset(self):
    raise NotImplementedError

  def render(self, mode="human"):
    raise NotImplementedError

  def close(self):
    pass

  def seed(self, seed=None):
    return None

  @property
  def unwrapped(self):
    return self


class Wrapper(Env):
  """Old gym's ``Wrapper``: forwards spaces, step, reset, seed, attributes."""

  def __init__(self, env):
    self.env = env
    self.action_space = env.action_space
    self.observation_space = env.observation_space
    self.reward_range = getattr(env, "reward_range", Env.reward_range)
    self.metadata = getattr(env, "metadata", Env.metadata)

  def __getattr__(self, name):
    if name.startswith("_"):
      raise AttributeError(f"attempted to get missing private attribute "
                           f"'{name}'")
    return getattr(self.env, name)

  @property
  def spec(self):
    return getattr(self.env, "spec", None)

  def step(self, action):
    return self.env.step(action)

  def reset(self, **kwargs):
    return self.env.reset(**kwargs)

  def render(self, mode="human", **kwargs):
    return self.env.render(mode, **kwargs)

  def close(self):
    return self.env.close()

  def seed(self, seed=None):
    return self.env.seed(seed)

  @property
  def unwrapped(self):
    return self.env.unwrapped

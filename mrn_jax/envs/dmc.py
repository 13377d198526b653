"""DM Control walker_walk and cheetah_run, from MuJoCo Playground's MJX ports.

Action repeat 1 and 1000-step episodes, as in the paper. Playground's default
MJX implementation (Warp) is replaced by the registry's per-backend choice.
"""

from mujoco_playground._src.dm_control_suite import cheetah, walker

from mrn_jax.envs import registry


def _config(module):
  def default_config():
    config = module.default_config()
    with config.unlocked():
      config.episode_length = 1000
      config.action_repeat = 1
      config.impl = registry.default_impl()
    return config
  return default_config


def _walker_walk(config):
  return walker.PlanarWalker(move_speed=walker.WALK_SPEED, config=config)


def _cheetah_run(config):
  return cheetah.Run(config=config)


registry.register("walker_walk", _walker_walk, _config(walker), family="dmc")
registry.register("cheetah_run", _cheetah_run, _config(cheetah), family="dmc")

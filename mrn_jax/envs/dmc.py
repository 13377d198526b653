"""Every DM Control suite task MuJoCo Playground ports to MJX.

Registered under the names the official code passes to dm_control
(``<domain>_<task>``, e.g. ``walker_run``, ``hopper_hop``), each built by
Playground's ``dm_control_suite.load``. Action repeat 1 and 1000-step
episodes, as in the paper; Playground's control time steps are
dm_control's. Playground's default MJX implementation (Warp) is replaced by
the registry's per-backend choice.

The walker tasks observe what dm_control's walker observes: Playground's
walker puts the torso's zz orientation where dm_control puts the torso's
height (its z position), so its agent never sees the height the reward is
made of (:class:`DmControlWalker`).
"""

import jax
import jax.numpy as jp
from mujoco_playground._src import dm_control_suite
from mujoco_playground._src.dm_control_suite import walker

from mrn_jax.envs import registry


class DmControlWalker(walker.PlanarWalker):
  """Playground's planar walker with dm_control's observation (24 values):
  each body's xx and xz orientation (14), the torso's height, i.e. its z
  position (dm_control's ``torso_height``), and the joint velocities (9).
  Playground observes the torso's zz orientation there instead, which on a
  planar walker equals the torso's xx entry."""

  def _get_obs(self, data, info) -> jax.Array:
    del info  # Unused.
    return jp.concatenate([data.xmat[1:, [0, 0], [0, 2]].ravel(),
                           data.xpos[self._torso_id, 2:3], data.qvel])


# Our name (the official code's dm_control domain and task): Playground's.
PLAYGROUND_NAMES = {
    "acrobot_swingup": "AcrobotSwingup",
    "acrobot_swingup_sparse": "AcrobotSwingupSparse",
    "ball_in_cup_catch": "BallInCup",
    "cartpole_balance": "CartpoleBalance",
    "cartpole_balance_sparse": "CartpoleBalanceSparse",
    "cartpole_swingup": "CartpoleSwingup",
    "cartpole_swingup_sparse": "CartpoleSwingupSparse",
    "cheetah_run": "CheetahRun",
    "finger_spin": "FingerSpin",
    "finger_turn_easy": "FingerTurnEasy",
    "finger_turn_hard": "FingerTurnHard",
    "fish_swim": "FishSwim",
    "hopper_hop": "HopperHop",
    "hopper_stand": "HopperStand",
    "humanoid_run": "HumanoidRun",
    "humanoid_stand": "HumanoidStand",
    "humanoid_walk": "HumanoidWalk",
    "pendulum_swingup": "PendulumSwingup",
    "point_mass_easy": "PointMass",
    "reacher_easy": "ReacherEasy",
    "reacher_hard": "ReacherHard",
    "swimmer_swimmer6": "SwimmerSwimmer6",
    "walker_run": "WalkerRun",
    "walker_stand": "WalkerStand",
    "walker_walk": "WalkerWalk",
}


def _default_config(playground_name):
  def default_config():
    config = dm_control_suite.get_default_config(playground_name)
    with config.unlocked():
      config.episode_length = 1000
      config.action_repeat = 1
      config.impl = registry.default_impl()
    return config
  return default_config


def _env_class(playground_name):
  def env_class(config):
    env = dm_control_suite.load(playground_name, config=config)
    if type(env) is walker.PlanarWalker:
      # Playground builds it with its task's move speed; only the
      # observation changes, so the subclass adds no state of its own.
      env.__class__ = DmControlWalker
    return env
  return env_class


for _name, _playground in PLAYGROUND_NAMES.items():
  registry.register(_name, _env_class(_playground),
                    _default_config(_playground), family="dmc")

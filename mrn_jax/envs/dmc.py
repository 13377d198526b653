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

Physics options (``config.physics_options``): Playground's copies of the
models run MuJoCo's solver for a few iterations and turn implicit joint
damping in the Euler step off. dm_control's walker and cheetah keep MuJoCo's
defaults; with Playground's options our walker's step is 1.6e-3 away from
dm_control's after one control step and the cheetah 0.11 after 200, with
dm_control's 2e-7 and 7e-7 (benchmarks/dmc_reference, docs/results.md), so
those tasks take dm_control's options: :data:`DM_CONTROL_PHYSICS`.
"""

import jax
import jax.numpy as jp
import mujoco
from mujoco import mjx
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


# What dm_control's models keep (MuJoCo's defaults): the solver's iterations
# and line-search iterations (fields of ``MjOption``); implicit joint damping
# in the Euler step stays on as well (:func:`set_dm_control_physics`).
DM_CONTROL_PHYSICS = {"iterations": 100, "ls_iterations": 50}
# Tasks that step with DM_CONTROL_PHYSICS by default; the others keep the
# options of Playground's model, whose effect was not measured against
# dm_control.
DM_CONTROL_PHYSICS_TASKS = ("walker_walk", "walker_run", "walker_stand",
                            "cheetah_run")
PHYSICS_OPTIONS = ("dm_control", "playground")


def _default_config(name, playground_name):
  def default_config():
    config = dm_control_suite.get_default_config(playground_name)
    with config.unlocked():
      config.episode_length = 1000
      config.action_repeat = 1
      config.impl = registry.default_impl()
      # 'dm_control': DM_CONTROL_PHYSICS; 'playground': the options of
      # Playground's model (few solver iterations, no Euler damping).
      config.physics_options = ("dm_control" if name in
                                DM_CONTROL_PHYSICS_TASKS else "playground")
    return config
  return default_config


def check_physics_options(value) -> None:
  """Raises ``ValueError`` unless ``value`` is one of :data:`PHYSICS_OPTIONS`."""
  if value not in PHYSICS_OPTIONS:
    raise ValueError(f"physics_options must be one of "
                     f"{', '.join(PHYSICS_OPTIONS)}, got {value!r}")


def set_dm_control_physics(env, impl: str) -> None:
  """Gives a Playground env's model :data:`DM_CONTROL_PHYSICS` and Euler
  damping, in place."""
  opt = env.mj_model.opt
  for field, value in DM_CONTROL_PHYSICS.items():
    setattr(opt, field, value)
  opt.disableflags &= ~int(mujoco.mjtDisableBit.mjDSBL_EULERDAMP)
  env._mjx_model = mjx.put_model(env.mj_model, impl=impl)  # pylint: disable=protected-access


def _env_class(playground_name):
  def env_class(config):
    check_physics_options(config.physics_options)
    env = dm_control_suite.load(playground_name, config=config)
    if type(env) is walker.PlanarWalker:
      # Playground builds it with its task's move speed; only the
      # observation changes, so the subclass adds no state of its own.
      env.__class__ = DmControlWalker
    if config.physics_options == "dm_control":
      set_dm_control_physics(env, config.impl)
    return env
  return env_class


for _name, _playground in PLAYGROUND_NAMES.items():
  registry.register(_name, _env_class(_playground),
                    _default_config(_name, _playground), family="dmc")

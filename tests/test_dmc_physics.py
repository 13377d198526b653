"""The paper's Playground DM Control tasks step as dm_control's models do.

dm_control's walker.xml and cheetah.xml set only the time step, so their
other physics options are MuJoCo's defaults (a fresh ``mujoco.MjOption``).
Playground's copies run 2 and 4 solver iterations with implicit joint damping
off, which moves a step away from dm_control's (docs/results.md). Here our
MJX step of each task is checked against MuJoCo's own step of the same
bodies with the default options.
"""

import jax
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from mrn_jax import envs


def _reference_model(env):
  """The task's bodies with MuJoCo's default options and the task's step."""
  model = env.mj_model.__copy__()
  defaults = mujoco.MjOption()
  for field in ("iterations", "ls_iterations", "disableflags", "solver",
                "integrator", "tolerance", "ls_tolerance", "cone"):
    setattr(model.opt, field, getattr(defaults, field))
  return model


@pytest.mark.parametrize("name", ["walker_walk", "cheetah_run"])
def test_mjx_step_matches_mujoco_with_dm_controls_options(name):
  env = envs.make(name).unwrapped
  reference = _reference_model(env)
  assert reference.opt.timestep == env.mj_model.opt.timestep
  rng = np.random.default_rng(0)
  # A reset-like start: every joint in its range, the root's pitch anywhere.
  qpos = np.zeros(reference.nq)
  low, high = reference.jnt_range[3:, 0], reference.jnt_range[3:, 1]
  qpos[2] = rng.uniform(-np.pi, np.pi) if name == "walker_walk" else 0.0
  qpos[3:] = rng.uniform(low, high)
  ctrl = rng.uniform(-1.0, 1.0, reference.nu)
  steps = 10  # one control step of the walker (0.025 s of 0.0025 s steps)

  data = mujoco.MjData(reference)
  data.qpos[:], data.ctrl[:] = qpos, ctrl
  for _ in range(steps):
    mujoco.mj_step(reference, data)

  step = jax.jit(mjx.step)
  ours = mjx.make_data(env.mj_model).replace(qpos=qpos.astype(np.float32),
                                             ctrl=ctrl.astype(np.float32))
  for _ in range(steps):
    ours = step(env.mjx_model, ours)
  gap = np.abs(np.asarray(ours.qpos) - data.qpos).max()
  # float32 against float64 over 10 steps with contacts: about 1e-6. With
  # Playground's options the gap is about 1e-3 on the walker.
  assert gap < 1e-4, f"{name}: qpos differs from MuJoCo's by {gap:.2e}"


@pytest.mark.parametrize("name", ["walker_walk", "cheetah_run"])
def test_playground_physics_options_stay_available(name):
  env = envs.make(name, physics_options="playground").unwrapped
  assert env.mjx_model.opt.iterations < 10
  assert env.mjx_model.opt.disableflags & mjx.DisableBit.EULERDAMP


def test_an_unknown_physics_option_fails_naming_the_field():
  from experiments.configs import sac
  from mrn_jax import config as config_lib
  with pytest.raises(ValueError, match="physics_options must be one of"):
    envs.make("walker_walk", physics_options="mjx")
  config = sac.get_config("cheetah_run_cpu")
  config.env_overrides = {"physics_options": "mjx"}
  with pytest.raises(config_lib.ConfigError,
                     match=r"config\.env_overrides\.physics_options: "
                     r"physics_options must be one of dm_control, playground"):
    config_lib.validate(config)

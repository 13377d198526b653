"""``benchmarks/dmc_reference/native.py``, the dm_control side of our MJX
DM Control comparison: it needs dm_control, so it is tested in this venv."""

import os
import sys

import mujoco
import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(
    os.path.dirname(os.path.abspath(__file__)))), "dmc_reference"))
import native  # noqa: E402  pylint: disable=wrong-import-position


def test_set_state_gives_the_suite_observation_of_that_state():
  env = native.load("walker_walk", "dm_control")
  step = env.reset()
  for _ in range(5):
    step = env.step(np.full(6, 0.3))
  qpos, qvel = env.physics.data.qpos.copy(), env.physics.data.qvel.copy()
  obs = native.set_state(env, qpos, qvel)
  np.testing.assert_allclose(obs, native.flat(step.observation), atol=1e-12)
  # The walker's observation: 14 orientations, the torso height, 9 velocities.
  assert obs.shape == (24,)
  np.testing.assert_allclose(obs[14], env.physics.named.data.xpos["torso", "z"])


def test_replay_repeats_itself_and_starts_at_the_given_state():
  env = native.load("walker_walk", "dm_control")
  rng = np.random.default_rng(0)
  states = {"qpos": rng.uniform(-0.3, 0.3, (2, 9)), "qvel": np.zeros((2, 9)),
            "actions": rng.uniform(-1, 1, (2, 7, 6))}
  first, second = native.replay(env, states), native.replay(env, states)
  assert first["qpos"].shape == (2, 8, 9) and first["rewards"].shape == (2, 7)
  np.testing.assert_array_equal(first["qpos"], second["qpos"])
  np.testing.assert_allclose(first["qpos"][:, 0], states["qpos"])
  assert np.abs(first["qpos"][:, -1] - states["qpos"]).max() > 1e-3


def test_playground_solver_options_change_the_physics():
  default = native.load("walker_walk", "dm_control").physics.model.opt
  playground = native.load("walker_walk", "playground").physics.model.opt
  assert (default.iterations, default.ls_iterations) == (100, 50)
  assert (playground.iterations, playground.ls_iterations) == (2, 5)
  bit = int(mujoco.mjtDisableBit.mjDSBL_EULERDAMP)
  assert not default.disableflags & bit and playground.disableflags & bit


def test_transfer_runs_the_exported_actor(tmp_path):
  rng = np.random.default_rng(1)
  weights = tmp_path / "policy.npz"
  np.savez(weights, action_size=np.asarray(6), w0=rng.normal(size=(24, 8)),
           b0=np.zeros(8), w1=rng.normal(size=(8, 12)), b1=np.zeros(12))
  env = native.load("walker_walk", "dm_control")
  states = {"qpos": np.zeros((2, 9)), "qvel": np.zeros((2, 9))}
  out = native.transfer(env, str(weights), states, steps=20)
  assert out["rewards"].shape == (2, 20)
  # Same start, same deterministic actor: the same return.
  assert out["returns"][0] == out["returns"][1]
  np.testing.assert_allclose(out["returns"], out["rewards"].sum(axis=1))

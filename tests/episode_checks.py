"""Shared episode-boundary checks for batched, auto-resetting envs.

:func:`make_boundary_rollout` compiles one program per env: ``num_steps``
random-action steps of ``envs.make(name, num_envs=N, episode_length=L)``,
recording what the invariants need, including the observation a fresh reset
would give with the auto-reset's own key (so the check is exact).
:func:`assert_episode_boundaries` checks the invariants every registered
task must satisfy: no task terminates, so episodes end exactly at the time
limit, as truncation, and restart from a fresh reset with the step counter
at 0.
"""

import jax
import numpy as np


def make_boundary_rollout(env, num_envs: int, num_steps: int,
                          episode_length: int):
  """``rollout(key) -> (first_obs, record)`` as numpy, jitted once.

  ``record["fresh_obs"]`` is the fresh reset's observation at the steps
  where an episode of ``episode_length`` steps ends (zeros elsewhere: a
  reset at every step would multiply the run time, cheetah_run's reset
  being 200 physics steps).
  """

  @jax.jit
  def rollout(key):
    state = env.reset(key)

    def step(state, inputs):
      k, t = inputs
      action = jax.random.uniform(k, (num_envs, env.action_size), minval=-1,
                                  maxval=1)
      # The key AutoResetWrapper will use if an episode ends in this step.
      _, reset_key = jax.random.split(state.info["reset_rng"])
      fresh_obs = jax.lax.cond(
          (t + 1) % episode_length == 0,
          lambda k: env.env.reset(k).obs,
          lambda k: jax.numpy.zeros_like(state.obs), reset_key)
      state = env.step(state, action)
      return state, dict(obs=state.obs, reward=state.reward, done=state.done,
                         truncation=state.info["truncation"],
                         steps=state.info["steps"],
                         terminal_obs=state.info["terminal_obs"],
                         fresh_obs=fresh_obs)

    keys = jax.random.split(jax.random.PRNGKey(1), num_steps)
    _, record = jax.lax.scan(step, state, (keys, jax.numpy.arange(num_steps)))
    return state.obs, record

  def run(key):
    first, record = rollout(key)
    return np.asarray(first), jax.tree.map(np.asarray, record)

  return run


def assert_episode_boundaries(record, episode_length: int):
  """Done/truncation exactly at the time limit, never terminal, and a fresh
  reset (observation and step counter) after each boundary."""
  done, trunc = record["done"], record["truncation"]
  num_steps, num_envs = done.shape
  t = np.arange(1, num_steps + 1)
  ends = np.broadcast_to((t % episode_length == 0)[:, None], done.shape)
  assert ends.any(axis=0).all(), "the rollout must cross an episode boundary"
  np.testing.assert_array_equal(done > 0, ends, err_msg="done")
  np.testing.assert_array_equal(trunc > 0, ends, err_msg="truncation")
  terminal = done * (1.0 - trunc)
  assert not terminal.any(), "a task that cannot terminate stored a terminal"
  np.testing.assert_array_equal(
      record["steps"], np.broadcast_to((t % episode_length)[:, None],
                                       done.shape), err_msg="step counter")
  obs, fresh, last = record["obs"], record["fresh_obs"], record["terminal_obs"]
  assert np.isfinite(obs).all() and np.isfinite(record["reward"]).all()
  # After a boundary: the observation is the fresh reset's (up to rounding:
  # XLA fuses the reset inside the auto-reset differently, and cheetah's
  # reset runs physics), and the episode's last observation is kept for the
  # buffer; elsewhere they coincide.
  np.testing.assert_allclose(obs[ends], fresh[ends], rtol=1e-3, atol=1e-4)
  np.testing.assert_array_equal(last[~ends], obs[~ends])
  assert not np.allclose(last[ends], obs[ends])

"""Every registered task: jit reset/step, shapes, no NaN, episode boundaries.

Tasks whose family module has its own batched reset/step/no-NaN test are
not compiled again here (the suite's time is nearly all MJX compiles):
``FAMILY_TESTED`` maps each to that test, and a test below checks that every
registered task is covered by one or the other.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mrn_jax import envs

import episode_checks

NUM_ENVS = 2
NUM_STEPS = 100

_METAWORLD_1 = "test_metaworld_part1.py::test_scripted_policy_solves_task"
_METAWORLD_2 = "test_metaworld_part2.py::test_reset_and_steps_are_finite"
FAMILY_TESTED = {
    "button-press": _METAWORLD_1, "drawer-open": _METAWORLD_1,
    "window-open": _METAWORLD_1, "door-open": _METAWORLD_2,
    "sweep-into": _METAWORLD_2, "hammer": _METAWORLD_2,
    "quadruped_walk": "test_quadruped.py::test_reset_and_step_shapes_finite",
}
# Playground DM Control tasks whose env class another task of this test
# compiles: they differ from it only in constructor arguments (a target speed
# or size, a sparse reward, a swing-up start), checked below without a
# compile of their own.
SHARED_CLASS = {
    "walker_run": "walker_walk", "walker_stand": "walker_walk",
    "cartpole_balance": "cartpole_swingup",
    "cartpole_balance_sparse": "cartpole_swingup",
    "cartpole_swingup_sparse": "cartpole_swingup",
    "acrobot_swingup_sparse": "acrobot_swingup",
}
# Playground DM Control tasks left to ``benchmarks/dmc_speed.py``, which
# runs the same boundary check on every DM Control task and times each at
# 64 envs: their boundary rollouts compiled in 9-98 s on one core with the
# other training (humanoid's 76-98 s; docs/configs.md lists them), and
# together they would add about 10 minutes to the suite.
COMPILED_BY_BENCHMARK = (
    "ball_in_cup_catch", "finger_spin", "finger_turn_easy",
    "finger_turn_hard", "fish_swim", "hopper_hop", "hopper_stand",
    "humanoid_run", "humanoid_stand", "humanoid_walk", "point_mass_easy",
    "reacher_easy", "reacher_hard", "swimmer_swimmer6")
GENERIC = [name for name in envs.list_tasks() if name not in FAMILY_TESTED
           and name not in SHARED_CLASS and name not in COMPILED_BY_BENCHMARK]


def test_every_task_is_covered_by_a_reset_step_test():
  # (GENERIC tasks also cross episode boundaries there; the family-tested
  # families cross them below.)
  assert (set(GENERIC) | set(FAMILY_TESTED) | set(SHARED_CLASS)
          | set(COMPILED_BY_BENCHMARK)) == set(envs.list_tasks())
  assert not set(FAMILY_TESTED) - set(envs.list_tasks())
  assert set(SHARED_CLASS.values()) <= set(GENERIC)
  assert {"cheetah_run", "walker_walk", "point_probe"} <= set(GENERIC)


def test_every_dm_control_task_of_playground_is_registered():
  from mujoco_playground import registry as playground
  from mrn_jax.envs import dmc
  assert sorted(dmc.PLAYGROUND_NAMES.values()) == sorted(
      playground.dm_control_suite.ALL_ENVS)
  assert set(dmc.PLAYGROUND_NAMES) <= set(envs.list_tasks())
  assert {"walker_run", "hopper_hop", "humanoid_stand", "cartpole_swingup",
          "ball_in_cup_catch", "point_mass_easy"} <= set(dmc.PLAYGROUND_NAMES)


@pytest.mark.parametrize("name", sorted(SHARED_CLASS))
def test_a_task_sharing_an_env_class_differs_only_in_its_arguments(name):
  env = envs.make(name)
  compiled = envs.make(SHARED_CLASS[name])
  assert type(env.unwrapped) is type(compiled.unwrapped)
  assert env.observation_size == compiled.observation_size
  assert env.action_size == compiled.action_size
  arguments, compiled_arguments = (_arguments(e.unwrapped)
                                   for e in (env, compiled))
  assert arguments.keys() == compiled_arguments.keys()
  assert arguments != compiled_arguments, (
      f"{name} builds the same env as {SHARED_CLASS[name]}")


def _arguments(env):
  """What a Playground env's constructor arguments set: its scalar
  attributes and the methods it picked (a reset, a reward)."""
  return {k: getattr(v, "__func__", v) for k, v in vars(env).items()
          if isinstance(v, (bool, int, float)) or hasattr(v, "__func__")}


@pytest.mark.parametrize("name", [n for n in envs.list_tasks()
                                  if envs.get_spec(n).family == "dmc"])
def test_dm_control_tasks_have_the_papers_episodes(name):
  config = envs.task_config(name)
  assert config.episode_length == 1000 and config.action_repeat == 1
  assert config.impl == "jax"


@pytest.mark.parametrize("name", GENERIC)
def test_task_resets_and_steps_without_nan(name):
  # 100 random steps in 30-step episodes: three boundaries, each checked.
  length = 30
  env = envs.make(name, num_envs=NUM_ENVS, episode_length=length)
  first, record = episode_checks.make_boundary_rollout(
      env, NUM_ENVS, NUM_STEPS, length)(jax.random.PRNGKey(0))
  obs = record["obs"]
  obs_size = env.observation_size
  assert first.shape == (NUM_ENVS, obs_size)
  assert obs.shape == (NUM_STEPS, NUM_ENVS, obs_size)
  assert record["reward"].shape == record["done"].shape == (NUM_STEPS,
                                                            NUM_ENVS)
  episode_checks.assert_episode_boundaries(record, length)
  assert float(np.abs(obs[length - 2] - first).max()) > 0  # the physics moves
  if name == "walker_walk":
    # dm_control's walker observes the torso's height (its z position)
    # after the 14 orientations: 1.3 m at every reset, where the root's
    # slide starts at 0. Playground's walker puts the torso's zz orientation
    # (a cosine) there.
    np.testing.assert_allclose(first[:, 14], 1.3, rtol=1e-6)
    height = obs[..., 14]
    assert float(height.max()) > 1.0 and float(height.min()) > 0.0


# The family-tested tasks' own rollouts start from a reset and stay inside one
# episode; here one task of each such family crosses three boundaries in
# 4-step episodes (one compile each). The six Meta-world tasks share the
# boundary's code (the wrappers, ``SawyerEnv.reset`` drawing a task vector and
# ``SawyerEnv.step``), and their own resets and steps are compiled in
# test_metaworld_part1/part2, so one of them stands for the family here.
# quadruped_walk is quadruped_run's env class with another target speed:
# quadruped_run crosses its boundaries in the generic test above.
BOUNDARY_LENGTH, BOUNDARY_STEPS = 4, 13
FAMILY_BOUNDARY = {"metaworld": "drawer-open", "quadruped": "quadruped_run"}


def test_every_family_crosses_episode_boundaries_in_a_test():
  assert FAMILY_BOUNDARY["quadruped"] in GENERIC
  metaworld = {name for name in envs.list_tasks()
               if envs.get_spec(name).family == "metaworld"}
  assert FAMILY_BOUNDARY["metaworld"] in metaworld
  assert set(FAMILY_TESTED) == metaworld | {"quadruped_walk"}
  from mrn_jax.envs import quadruped
  for name in ("quadruped_walk", "quadruped_run"):
    assert type(envs.make(name).unwrapped) is quadruped.Move


def test_a_metaworld_task_crosses_episode_boundaries():
  env = envs.make(FAMILY_BOUNDARY["metaworld"], num_envs=NUM_ENVS,
                  episode_length=BOUNDARY_LENGTH)
  _, record = episode_checks.make_boundary_rollout(
      env, NUM_ENVS, BOUNDARY_STEPS, BOUNDARY_LENGTH)(jax.random.PRNGKey(0))
  episode_checks.assert_episode_boundaries(record, BOUNDARY_LENGTH)


def test_unknown_task_and_override_fail_with_valid_names():
  with pytest.raises(ValueError, match="registered tasks: .*cheetah_run"):
    envs.make("cheetah_walk")
  with pytest.raises(ValueError, match="valid keys: .*episode_length"):
    envs.make("cheetah_run", num_envs=2, bogus=1)


def test_batched_reset_and_step_are_traced_once_per_shape():
  """A program holds the batched reset at several call sites (the first
  reset, the auto-reset inside each step): one trace per shape, not one per
  call site (MJX's reset and step are most of a task's trace and compile
  time)."""
  env = envs.make("point_probe", num_envs=2, episode_length=3)
  episode = env.env.env  # AutoReset(Vmap(Episode(task)))
  traced = {"reset": 0, "step": 0}
  for name in traced:
    def counted(*args, _name=name, _real=getattr(episode, name)):
      traced[_name] += 1
      return _real(*args)
    setattr(episode, name, counted)  # read when VmapWrapper traces

  def program(key):
    state = env.reset(key)
    action = jnp.zeros((2, env.action_size))
    state = env.step(env.step(state, action), action)
    return env.reset(key).obs + state.obs

  jax.jit(program).lower(jax.random.PRNGKey(0))
  # 2 resets and 2 steps, each step auto-resetting: 4 + 2 call sites.
  assert traced == {"reset": 1, "step": 1}


def test_truncation_and_auto_reset():
  # The wrappers are the same for every task; the pure-JAX probe compiles in
  # seconds (the generic test above checks the time limit on the MJX tasks).
  env = envs.make("point_probe", num_envs=2, episode_length=3)
  step = jax.jit(env.step)
  state = jax.jit(env.reset)(jax.random.PRNGKey(0))
  action = jnp.full((2, env.action_size), 0.5)  # the point moves
  for _ in range(2):
    state = step(state, action)
    assert not np.any(state.done)
  before = state.obs
  state = step(state, action)
  np.testing.assert_array_equal(state.done, 1.0)
  np.testing.assert_array_equal(state.info["truncation"], 1.0)
  np.testing.assert_array_equal(state.info["steps"], 0)  # reset happened
  assert not np.allclose(state.info["terminal_obs"], state.obs)
  assert not np.allclose(state.info["terminal_obs"], before)

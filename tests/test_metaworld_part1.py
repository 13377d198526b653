"""button-press, drawer-open, window-open: registry, rewards, solvability.

Per task, one compiled rollout (``tests/metaworld_rollouts.py``, shared with
the other Meta-world test files) serves the scripted and the random policy;
hand-built states are scored with ``SawyerEnv.evaluate`` after
``mjx.kinematics``.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import mujoco
from mujoco import mjx

import mrn_jax.envs as envs
from mrn_jax.envs import metaworld
from mrn_jax.envs.metaworld import scene

import metaworld_rollouts

# The shared rollout programs: keep the Meta-world files on one xdist worker.
pytestmark = pytest.mark.xdist_group(metaworld_rollouts.XDIST_GROUP)

SCRIPTED_STEPS = 150  # the scripted policy succeeds within these steps
TASKS = ("button-press", "drawer-open", "window-open")


def test_registered_with_aliases():
  names = envs.list_tasks()
  for task in TASKS:
    assert task in names
    for alias in (f"{task}-v2", f"{task}-v3"):
      assert envs.get_spec(alias).name == task
      assert envs.get_spec(alias).family == "metaworld"
  config = envs.task_config("drawer-open-v3")
  assert config.episode_length == 500 and config.goal_observable is False


def _joint_and_hand(task, task_vector):
  """(object joint, qpos at the goal, hand position at the object) per task."""
  x, y, z = task_vector
  if task == "button-press":
    # Button front at the hole (box y - 0.1) after 0.093 m; tcp on it.
    obj = np.array([x, y - 0.1, z])
    return "btnbox_joint", -0.093, obj + np.array([0, 0, 0.045])
  if task == "drawer-open":
    # Handle (x, 0.73 - 0.19, 0.09) = target; hand body on the handle.
    return "goal_slidey", -0.19, np.array([x, y - 0.36, z + 0.09])
  # Sash open by 0.2: handle 0.04 short of the target; tcp on the handle.
  handle = np.array([x - 0.04 + 0.2, y - 0.095, z])
  return "window_slide", 0.2, handle + np.array([0, 0, 0.045])


@pytest.mark.parametrize("task", TASKS)
def test_reward_at_hand_built_states(task):
  config = metaworld.base.default_config()
  config.hand = "free"  # the hand placed by its slides (qpos[:3])
  env = metaworld.TASKS[task](config)
  task_vector = np.array(env.TASK_LOW) * 0.3 + np.array(env.TASK_HIGH) * 0.7
  joint, q_goal, hand_goal = _joint_and_hand(task, task_vector)
  qadr = env.qpos_adr(joint)

  def score(object_q, hand_pos, use_built):
    state = env.reset_to_task(jax.random.PRNGKey(0), jnp.asarray(task_vector))
    qpos = state.data.qpos.at[qadr].set(object_q)
    hand = hand_pos - jnp.asarray(scene.HAND_ORIGIN)
    qpos = jnp.where(use_built, qpos.at[:3].set(hand), state.data.qpos)
    data = mjx.kinematics(env.model_for(state.info),
                          state.data.replace(qpos=qpos))
    _, reward, success, _ = env.evaluate(data, state.info, state.obs[:18],
                                         jnp.zeros(4))
    return reward, success

  rewards, successes = jax.jit(jax.vmap(score))(
      jnp.array([q_goal, 0.0]), jnp.asarray(np.stack([hand_goal] * 2)),
      jnp.array([True, False]))
  assert float(successes[0]) == 1.0
  assert float(rewards[0]) == pytest.approx(10.0, abs=1e-3)  # the maximum
  assert float(successes[1]) == 0.0  # the reset state: untouched
  assert float(rewards[1]) < 2.0


# (task, task vector, hand start, where the original's hand stops): the
# hand's front (its y + 0.053) after the same walk natively, on the arm
# (``benchmarks/metaworld_reference/native.py walls``): against the fixed
# pane's glass and the sash's, and the button box's front wall.
_WALLS = (
    ("window-open", (0.0, 0.8, 0.16), (0.1, 0.6, 0.16), 0.8212),
    ("window-open", (0.0, 0.8, 0.16), (-0.1, 0.6, 0.16), 0.8024),
    ("button-press", (0.0, 0.9, 0.115), (0.08, 0.6, 0.115), 0.8246),
)


@pytest.mark.parametrize("task,task_vector,start,native_y", _WALLS)
def test_hand_stops_at_flat_objects(task, task_vector, start, native_y):
  """The mocap runs 20+ cm past the face; the hand stops where the
  original's does, within 1 cm (native MuJoCo on our model, the hand on
  slides). With the base as its bounding box and each pane one box around
  its stiles, rails and glass, ours stopped 1.5 and 2.0 cm short of the
  original at the window's panes; without the pairs it passes through."""
  config = metaworld.base.default_config()
  config.hand = "free"  # started by its slides (qpos[:3]); same gripper
  env = metaworld.TASKS[task](config)
  model = env.mj_model
  body = model.body(env.MOVABLE_BODY).id
  model.body_pos[body] = task_vector
  data = mujoco.MjData(model)
  data.qpos[:3] = np.asarray(start) - np.asarray(scene.HAND_ORIGIN)
  data.mocap_quat[0] = scene.HAND_QUAT
  for i in range(300):
    data.mocap_pos[0] = (start[0], min(start[1] + 0.01 * i, 1.0), start[2])
    mujoco.mj_step(model, data, nstep=5)
  front = data.xpos[model.body("hand").id][1] + 0.053
  assert abs(front - native_y) < 0.01, (task, front, native_y)


@pytest.fixture(scope="module", params=TASKS)
def task_runs(request):
  rollouts = metaworld_rollouts.shared(request.param)
  return request.param, (rollouts(metaworld_rollouts.SCRIPTED),
                         rollouts(metaworld_rollouts.RANDOM))


def test_scripted_policy_solves_task(task_runs):
  task, (scripted, _) = task_runs
  # success at any step of the first SCRIPTED_STEPS
  success = scripted["success"][:SCRIPTED_STEPS].max(axis=0)
  assert success.mean() >= 0.9, (task, success)
  assert np.all(np.isfinite(scripted["obs"]))
  assert np.all(scripted["reward"] >= 0) and np.all(scripted["reward"] <= 10)


def test_random_policy_fails(task_runs):
  task, (_, random) = task_runs
  assert random["success"].max(axis=0).mean() <= 0.05, task
  assert np.all(np.isfinite(random["obs"]))

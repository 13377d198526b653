"""Tests for the MJX quadruped (DM Control quadruped_walk / quadruped_run).

Every env function is compiled once (module-scoped fixtures): the batched
reset, one 100-step rollout ``lax.scan`` (reused for random actions and for
the zero-action standing check), the per-orientation reset and the reward.
"""

import jax
import jax.numpy as jnp
import mujoco
from mujoco import mjx
import numpy as np
import pytest

import mrn_jax.envs as envs
from mrn_jax.envs import quadruped

# Module-scoped fixtures: keep this file on one xdist worker.
pytestmark = pytest.mark.xdist_group("quadruped")

NUM_ENVS = 2
STEPS = 100


@pytest.fixture(scope="module")
def batched():
  env = envs.make("quadruped_walk", num_envs=NUM_ENVS)

  @jax.jit
  def rollout(state, actions):
    def body(s, a):
      s = env.step(s, a)
      return s, (s.reward, s.done, s.data.xmat[:, 1, 2, 2], s.data.qpos[:, 2])
    return jax.lax.scan(body, state, actions)

  state = jax.jit(env.reset)(jax.random.PRNGKey(0))
  return env, rollout, state


@pytest.fixture(scope="module")
def random_rollout(batched):
  env, rollout, state = batched
  actions = jax.random.uniform(jax.random.PRNGKey(1),
                               (STEPS, NUM_ENVS, env.action_size),
                               minval=-1.0, maxval=1.0)
  return rollout(state, actions)


@pytest.fixture(scope="module")
def walk():
  return envs.make("quadruped_walk").unwrapped


@pytest.fixture(scope="module")
def reset_with_orientation(walk):
  return jax.jit(walk.reset_with_orientation)


_REWARD_FNS = {}


def _reward_fn(name):
  """(env, jitted env.reward), built once per task."""
  if name not in _REWARD_FNS:
    env = envs.make(name).unwrapped
    _REWARD_FNS[name] = (env, jax.jit(env.reward))
  return _REWARD_FNS[name]


def test_registered_with_dmc_timing():
  assert {"quadruped_walk", "quadruped_run"} <= set(envs.list_tasks())
  for name, speed in (("quadruped_walk", 0.5), ("quadruped_run", 5.0)):
    assert envs.get_spec(name).family == "dmc"
    config = envs.task_config(name)
    assert (config.ctrl_dt, config.sim_dt) == (0.02, 0.005)
    assert (config.episode_length, config.action_repeat) == (1000, 1)
    env = envs.make(name).unwrapped
    assert env.n_substeps == 4 and env.desired_speed == speed
    assert env.action_size == 12


def test_reset_and_step_shapes_finite(batched, random_rollout):
  _, _, state = batched
  final, (rewards, dones, _, _) = random_rollout
  assert state.obs.shape == (NUM_ENVS, quadruped.OBS_SIZE)
  assert final.obs.shape == (NUM_ENVS, quadruped.OBS_SIZE)
  assert bool(jnp.isfinite(state.obs).all())
  assert bool(jnp.isfinite(final.obs).all())
  assert bool(jnp.isfinite(final.data.qpos).all())
  assert rewards.shape == (STEPS, NUM_ENVS)
  assert bool(((rewards >= 0) & (rewards <= 1)).all())
  assert not bool(dones.any())
  assert int(final.info["steps"][0]) == STEPS
  # The auto-reset wrapper swaps metrics/info: same keys and shapes.
  assert jax.tree.structure(state.metrics) == jax.tree.structure(final.metrics)
  for key in state.metrics:
    assert state.metrics[key].shape == final.metrics[key].shape


def test_observation_slices_match_model_quantities(walk, random_rollout):
  final, _ = random_rollout
  m = walk.mj_model
  slices = quadruped.OBS_SLICES
  bounds = sorted((s.start, s.stop) for s in slices.values())
  assert bounds[0][0] == 0 and bounds[-1][1] == quadruped.OBS_SIZE
  assert all(a[1] == b[0] for a, b in zip(bounds, bounds[1:]))  # contiguous
  obs, data = final.obs[0], jax.tree.map(lambda x: x[0], final.data)
  np.testing.assert_allclose(obs[slices["egocentric_state"]],
                             jnp.concatenate([data.qpos[7:], data.qvel[6:],
                                              data.act]), rtol=1e-6)

  def sensor(name):
    adr, dim = m.sensor(name).adr[0], m.sensor(name).dim[0]
    return data.sensordata[adr:adr + dim]

  np.testing.assert_allclose(obs[slices["torso_velocity"]],
                             sensor("velocimeter"), rtol=1e-6)
  np.testing.assert_allclose(obs[slices["torso_upright"]],
                             data.xmat[m.body("torso").id, 2, 2:], rtol=1e-6)
  np.testing.assert_allclose(
      obs[slices["imu"]],
      jnp.concatenate([sensor("imu_accel"), sensor("imu_gyro")]), rtol=1e-6)
  toes = ("front_left", "front_right", "back_right", "back_left")
  raw = jnp.concatenate([sensor(f"force_toe_{t}") for t in toes] +
                        [sensor(f"torque_toe_{t}") for t in toes])
  np.testing.assert_allclose(obs[slices["force_torque"]], jnp.arcsinh(raw),
                             rtol=1e-5, atol=1e-6)
  assert float(jnp.abs(raw).max()) > 0  # the toes felt something


def test_tolerance_shapes_match_dm_control_formula():
  # upright = (1 + zz) / 2; move = 1 above the speed, then linear with
  # 0.5 at one margin (v = 0) below the speed, 0 at two margins.
  zz = jnp.array([1.0, 0.0, -1.0, 0.5])
  np.testing.assert_allclose(quadruped.upright_reward(zz),
                             [1.0, 0.5, 0.0, 0.75], atol=1e-6)
  v = jnp.array([0.5, 2.0, 0.25, 0.0, -0.25, -0.5, -1.0])
  np.testing.assert_allclose(quadruped.move_reward(v, 0.5),
                             [1.0, 1.0, 0.75, 0.5, 0.25, 0.0, 0.0], atol=1e-6)


def _hand_built(mj_model, quat, root_velocity):
  """mjx.Data from a native mj_forward of a hand-set root pose/velocity."""
  d = mujoco.MjData(mj_model)
  d.qpos[2], d.qpos[3:7] = 1.0, quat
  d.qvel[:3] = root_velocity
  mujoco.mj_forward(mj_model, d)
  return mjx.put_data(mj_model, d)


@pytest.mark.parametrize("name,quat,velocity,expected", [
    # Upright at the walk speed: 1.
    ("quadruped_walk", (1, 0, 0, 0), (0.5, 0, 0), 1.0),
    # Upright, standing still: 1 * 0.5.
    ("quadruped_walk", (1, 0, 0, 0), (0, 0, 0), 0.5),
    # Yawed 90 degrees: world-y motion is torso-frame forward motion.
    ("quadruped_walk", (np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)),
     (0, 0.5, 0), 1.0),
    # Lying on its back (180 degrees about x) while moving: 0.
    ("quadruped_walk", (0, 1, 0, 0), (0.5, 0, 0), 0.0),
    # Run at 0.5 m/s upright: 1 - (5 - 0.5) / 5 / 2 = 0.55.
    ("quadruped_run", (1, 0, 0, 0), (0.5, 0, 0), 0.55),
    # Run at the run speed, tilted 90 degrees about y (zz = 0): 0.5 * move,
    # where the torso-frame x axis now points down: v_x = -(-5) = 5 => 1.
    ("quadruped_run", (np.cos(np.pi / 4), 0, np.sin(np.pi / 4), 0),
     (0, 0, -5.0), 0.5),
])
def test_reward_at_hand_built_states(name, quat, velocity, expected):
  env, reward_fn = _reward_fn(name)
  data = _hand_built(env.mj_model, np.array(quat, float), velocity)
  reward, _ = reward_fn(data)
  assert float(reward) == pytest.approx(expected, abs=1e-4)


def test_reset_height_is_dm_controls_non_contacting_height(
    batched, walk, reset_with_orientation):
  # Upright, hinges at zero: toe bottoms are 0.11 - 0.25 - 0.3 - 0.08 = -0.52
  # below the root, so the toes just touch at 0.52 (DM Control's loop stops
  # there too); on its back the ellipsoid's 0.2 m half-height sets it.
  upright = reset_with_orientation(jnp.array([1.0, 0.0, 0.0, 0.0]))
  assert float(upright.data.qpos[2]) == pytest.approx(0.52, abs=1e-5)
  on_back = reset_with_orientation(jnp.array([0.0, 1.0, 0.0, 0.0]))
  assert float(on_back.data.qpos[2]) == pytest.approx(0.20, abs=1e-5)
  assert float(walk.torso_upright(upright.data)) == pytest.approx(1.0)
  # The batched reset's random orientations: unit quaternions, not upright,
  # hinges at zero; native MuJoCo sees no contact, and the lowest point of
  # the colliders and the ellipsoid torso is at most one 1 cm step above
  # the floor.
  _, _, state = batched
  quats = np.asarray(state.data.qpos[:, 3:7])
  assert np.allclose(np.linalg.norm(quats, axis=1), 1.0)
  assert not np.allclose(quats[0], quats[1])
  assert np.all(np.asarray(state.data.qpos[:, 7:]) == 0)
  for i in range(NUM_ENVS):
    d = mujoco.MjData(walk.mj_model)
    d.qpos[:] = np.asarray(state.data.qpos[i])
    mujoco.mj_forward(walk.mj_model, d)
    assert d.ncon == 0
    # Reset skips mjx.forward: its observation must equal the one built from
    # a full native forward pass (sensors of a body at rest in free fall).
    sensor = lambda name: d.sensor(name).data  # pylint: disable=cell-var-from-loop
    toes = ("front_left", "front_right", "back_right", "back_left")
    native_obs = np.concatenate(
        [d.qpos[7:], d.qvel[6:], d.act, sensor("velocimeter"), d.xmat[1][8:],
         sensor("imu_accel"), sensor("imu_gyro")] +
        [np.arcsinh(sensor(f"{kind}_toe_{t}"))
         for kind in ("force", "torque") for t in toes])
    np.testing.assert_allclose(state.obs[i], native_obs, atol=1e-4)
    data_i = jax.tree.map(lambda x, i=i: x[i], state.data)
    lowest = float(walk._lowest_point(data_i))  # pylint: disable=protected-access
    assert -1e-4 <= lowest <= 0.01 + 1e-6


def test_standing_still_with_zero_action_stays_upright(
    batched, reset_with_orientation):
  env, rollout, state = batched
  start = reset_with_orientation(jnp.array([1.0, 0, 0, 0]))
  qpos = jnp.broadcast_to(start.data.qpos, state.data.qpos.shape)
  upright_start = state.replace(data=state.data.replace(
      qpos=qpos, qvel=jnp.zeros_like(state.data.qvel),
      act=jnp.zeros_like(state.data.act)))
  final, (rewards, dones, zz, height) = rollout(
      upright_start, jnp.zeros((STEPS, NUM_ENVS, env.action_size)))
  assert bool(jnp.isfinite(final.data.qpos).all()) and not bool(dones.any())
  assert float(zz.min()) > 0.99  # never tips
  # Settles on its legs near DM Control's standing height (0.454 m in native
  # MuJoCo with DM Control's own model), no sinking or bouncing away.
  assert 0.40 < float(height[-20:].min()) <= float(height[-20:].max()) < 0.50
  assert float(jnp.abs(final.data.qvel).max()) < 0.05  # at rest
  np.testing.assert_allclose(rewards[-1], 0.5, atol=0.02)  # upright, v = 0

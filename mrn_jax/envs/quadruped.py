"""DM Control quadruped_walk and quadruped_run on MJX, with our own MJCF.

The model (``quadruped.xml`` next to this file) follows DM Control's
``suite/quadruped.xml``: same bodies, link lengths, masses and inertias, joint
ranges, damping, tendons, coupling equalities, actuators and sensors, on a flat
plane, with colliders MJX's JAX implementation supports and explicit floor
contact pairs (the file's header lists every change).

Task (DM Control ``suite/quadruped.py``, ``Move``): control timestep 0.02 s,
physics 0.005 s (4 substeps), desired speed 0.5 m/s (walk) or 5 m/s (run),
reward = upright × move with DM Control's tolerance shapes:

- upright = tolerance(torso_zz, bounds=(1, inf), margin=2, value_at_margin=0,
  sigmoid="linear") = (1 + torso_zz) / 2, torso_zz the z-z entry of the torso
  rotation (``_upright_reward`` with deviation_angle 0);
- move = tolerance(v_x, bounds=(speed, inf), margin=speed, value_at_margin=0.5,
  sigmoid="linear") with v_x the velocimeter's x reading (torso frame):
  1 for v_x ≥ speed, 1 − (speed − v_x) / (2 speed) down to 0 at v_x = −speed.

Observation: DM Control's ``_common_observations`` concatenated in its order
into one vector of size 78:

  ====================  ========  ==============================================
  key                   slice     content
  ====================  ========  ==============================================
  egocentric_state      [0:44]    hinge qpos (16), hinge qvel (16), act (12)
  torso_velocity        [44:47]   velocimeter at the torso site (torso frame)
  torso_upright         [47:48]   torso z-axis · world z-axis
  imu                   [48:54]   accelerometer (3), gyro (3) (model order)
  force_torque          [54:78]   arcsinh of toe force (4×3) then torque (4×3)
  ====================  ========  ==============================================

Hinges and toes are ordered front_left, front_right, back_right, back_left;
each leg's hinges are yaw, pitch, knee, ankle. :data:`OBS_SLICES` holds the
slices.

Actions: 12 values in [−1, 1], mapped affinely onto each actuator's
``ctrlrange`` (yaw [−1, 1], lift [−1, 1.1], extend [−0.8, 0.8]), as dmc2gym
(used by B-Pref/PEBBLE/MRN) does for DM Control tasks. Set
``normalize_action=False`` to pass raw controls (MuJoCo clamps them).

Reset (``Move.initialize_episode``): hinges at zero, a uniformly random root
orientation (a normalised 4-d Gaussian), and the root height DM Control's
``_find_non_contacting_height`` would pick: the first multiple of 1 cm at
which no collider (nor the ellipsoid torso) is below the floor, computed in
closed form from one kinematics pass, so it is jittable.

Checked against DM Control's ``quadruped.xml`` compiled by MuJoCo (walk/run
edits applied): identical body masses (total 107.118 kg; torso 67.858),
inertias, body positions (link lengths 0.3195, 0.3536, 0.3 m), joint axes,
ranges, damping and armature, tendons, equalities, actuator gain/bias/gear/
ctrlrange/filter, and sensor order; in native MuJoCo both models settle upright
at the same torso height (0.4538 m with zero control, 0.4827 m with the
centred control), and 2 s zero-action drops from six orientations end in the
same height and uprightness in DM Control's model, ours natively, and ours in
MJX.

``done`` is 1 only if the physics produced NaNs (DM Control would raise a
PhysicsError there); the time limit comes from the registry's wrapper.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Dict, Optional, Union

import jax
import jax.numpy as jnp
from ml_collections import config_dict
import mujoco
from mujoco import mjx
import numpy as np

from mujoco_playground._src import mjx_env
from mujoco_playground._src import reward as reward_lib

from mrn_jax.envs import registry

XML_PATH = Path(__file__).parent / "quadruped.xml"

WALK_SPEED = 0.5  # DM Control _WALK_SPEED
RUN_SPEED = 5.0  # DM Control _RUN_SPEED
_HEIGHT_STEP = 0.01  # _find_non_contacting_height moves up in 1 cm steps.

OBS_SLICES = {
    "egocentric_state": slice(0, 44),
    "torso_velocity": slice(44, 47),
    "torso_upright": slice(47, 48),
    "imu": slice(48, 54),
    "force_torque": slice(54, 78),
}
OBS_SIZE = 78


def default_config() -> config_dict.ConfigDict:
  """Quadruped defaults: DM Control timing, MJX JAX implementation."""
  return config_dict.create(
      ctrl_dt=0.02,
      sim_dt=0.005,
      episode_length=1000,
      action_repeat=1,
      normalize_action=True,
      impl=registry.default_impl(),
      naconmax=32 * 8192,  # Warp only: all worlds (<= 30 contacts each).
      njmax=192,  # Warp only: constraint rows per world.
  )


def upright_reward(torso_zz: jax.Array) -> jax.Array:
  """DM Control ``_upright_reward`` (deviation_angle 0) of the torso's zz."""
  return reward_lib.tolerance(torso_zz, bounds=(1.0, float("inf")),
                              sigmoid="linear", margin=2.0, value_at_margin=0.0)


def move_reward(forward_velocity: jax.Array, speed: float) -> jax.Array:
  """DM Control ``Move.get_reward``'s move term of the torso-frame x velocity."""
  return reward_lib.tolerance(forward_velocity, bounds=(speed, float("inf")),
                              margin=speed, value_at_margin=0.5,
                              sigmoid="linear")


class Move(mjx_env.MjxEnv):
  """Quadruped moving forward at a desired speed (DM Control ``Move``)."""

  def __init__(
      self,
      desired_speed: float,
      config: config_dict.ConfigDict = default_config(),
      config_overrides: Optional[Dict[str, Union[str, int, list[Any]]]] = None,
  ):
    super().__init__(config, config_overrides)
    self._desired_speed = float(desired_speed)
    self._xml_path = XML_PATH.as_posix()
    self._mj_model = mujoco.MjModel.from_xml_path(self._xml_path)
    self._mj_model.opt.timestep = self.sim_dt
    self._mjx_model = mjx.put_model(self._mj_model, impl=self._config.impl)
    self._init_indices()

  def _init_indices(self) -> None:
    m = self._mj_model
    self._torso_id = m.body("torso").id
    hinges = np.nonzero(m.jnt_type == mujoco.mjtJoint.mjJNT_HINGE)[0]
    self._hinge_qpos = jnp.asarray(m.jnt_qposadr[hinges])
    self._hinge_qvel = jnp.asarray(m.jnt_dofadr[hinges])

    def sensor_slices(*types):
      wanted = {int(t) for t in types}
      ids = [i for i in range(m.nsensor) if int(m.sensor_type[i]) in wanted]
      return np.concatenate([np.arange(m.sensor_adr[i],
                                       m.sensor_adr[i] + m.sensor_dim[i])
                             for i in ids])

    s = mujoco.mjtSensor
    self._velocimeter = sensor_slices(s.mjSENS_VELOCIMETER)
    self._imu = sensor_slices(s.mjSENS_GYRO, s.mjSENS_ACCELEROMETER)
    self._force_torque = sensor_slices(s.mjSENS_FORCE, s.mjSENS_TORQUE)
    lo, hi = m.actuator_ctrlrange.T
    self._ctrl_center = jnp.asarray((hi + lo) / 2)
    self._ctrl_half_range = jnp.asarray((hi - lo) / 2)
    # Geoms whose lowest point must clear the floor at reset: every floor-pair
    # collider plus the (non-colliding) ellipsoid torso, as DM Control's
    # torso ellipsoid is what touches there.
    floor = m.geom("floor").id
    pair_geoms = set(m.pair_geom1) | set(m.pair_geom2)
    geoms = sorted((pair_geoms - {floor}) | {m.geom("torso").id})
    self._clear_geoms = np.array(geoms)
    self._clear_type = m.geom_type[geoms]
    self._clear_size = m.geom_size[geoms]

  def _lowest_point(self, data: mjx.Data) -> jax.Array:
    """Lowest world z over the reset-clearance geoms (spheres/capsules/ellipsoid)."""
    rot_z = data.geom_xmat[self._clear_geoms, 2, :]  # world z of local axes
    center_z = data.geom_xpos[self._clear_geoms, 2]
    size = self._clear_size
    g = {t: int(getattr(mujoco.mjtGeom, t)) for t in
         ("mjGEOM_SPHERE", "mjGEOM_CAPSULE")}
    sphere = jnp.asarray(size[:, 0])
    capsule = size[:, 0] + size[:, 1] * jnp.abs(rot_z[:, 2])
    ellipsoid = jnp.sqrt(jnp.sum((size * rot_z) ** 2, axis=-1))
    t = self._clear_type
    reach = jnp.where(t == g["mjGEOM_SPHERE"], sphere,
                      jnp.where(t == g["mjGEOM_CAPSULE"], capsule, ellipsoid))
    return jnp.min(center_z - reach)

  def reset(self, rng: jax.Array) -> mjx_env.State:
    quat = jax.random.normal(rng, (4,))
    return self.reset_with_orientation(quat / jnp.linalg.norm(quat))

  def reset_with_orientation(self, quat: jax.Array) -> mjx_env.State:
    """Episode start with the given root quaternion (w, x, y, z)."""
    qpos = jnp.zeros(self._mj_model.nq).at[3:7].set(quat)
    data = mjx_env.make_data(self._mj_model, qpos=qpos,
                             impl=self._mjx_model.impl.value,
                             naconmax=self._config.naconmax,
                             njmax=self._config.njmax)
    data = mjx.kinematics(self._mjx_model, data)
    depth = -self._lowest_point(data)  # root z = 0: how far below the floor
    # The first 1 cm step at which the lowest point is at or above the floor;
    # the 1e-3-step slack absorbs float32 rounding so that exact grid cases
    # land where DM Control's float64 loop does (upright: 0.52 m).
    height = jnp.ceil(depth / _HEIGHT_STEP - 1e-3) * _HEIGHT_STEP
    data = data.replace(qpos=data.qpos.at[2].set(height))
    # Kinematics only, not mjx.forward: the body starts at rest, out of
    # contact, with zero activations and every hinge at zero (inside its range,
    # coupling equalities and actuator lengths exactly satisfied), so it is in
    # free fall with no internal forces and every sensor reads exactly what the
    # fresh data holds, zero (velocimeter, gyro, accelerometer, toe
    # force/torque). Skipping forward halves what reset compiles.
    data = mjx.kinematics(self._mjx_model, data)
    metrics = {"reward/upright": jnp.zeros(()), "reward/move": jnp.zeros(()),
               "torso_velocity_x": jnp.zeros(())}
    return mjx_env.State(data, self._get_obs(data), jnp.zeros(()),
                         jnp.zeros(()), metrics, {})

  def step(self, state: mjx_env.State, action: jax.Array) -> mjx_env.State:
    if self._config.normalize_action:
      action = self._ctrl_center + self._ctrl_half_range * action
    data = mjx_env.step(self._mjx_model, state.data, action, self.n_substeps)
    reward, metrics = self.reward(data)
    done = jnp.isnan(data.qpos).any() | jnp.isnan(data.qvel).any()
    return mjx_env.State(data, self._get_obs(data), reward,
                         done.astype(jnp.float32), metrics, state.info)

  def reward(self, data: mjx.Data) -> tuple[jax.Array, dict[str, jax.Array]]:
    """DM Control ``Move.get_reward``: upright × move, and its terms."""
    upright = upright_reward(self.torso_upright(data))
    forward_velocity = data.sensordata[self._velocimeter][0]
    move = move_reward(forward_velocity, self._desired_speed)
    metrics = {"reward/upright": upright, "reward/move": move,
               "torso_velocity_x": forward_velocity}
    return upright * move, metrics

  @property
  def desired_speed(self) -> float:
    return self._desired_speed

  def torso_upright(self, data: mjx.Data) -> jax.Array:
    """Torso z-axis · world z-axis (DM Control ``Physics.torso_upright``)."""
    return data.xmat[self._torso_id, 2, 2]

  def _get_obs(self, data: mjx.Data) -> jax.Array:
    return jnp.concatenate([
        data.qpos[self._hinge_qpos], data.qvel[self._hinge_qvel], data.act,
        data.sensordata[self._velocimeter],
        self.torso_upright(data)[None],
        data.sensordata[self._imu],
        jnp.arcsinh(data.sensordata[self._force_torque]),
    ])

  @property
  def xml_path(self) -> str:
    return self._xml_path

  @property
  def action_size(self) -> int:
    return self._mjx_model.nu

  @property
  def mj_model(self) -> mujoco.MjModel:
    return self._mj_model

  @property
  def mjx_model(self) -> mjx.Model:
    return self._mjx_model


def _walk(config: config_dict.ConfigDict) -> Move:
  return Move(WALK_SPEED, config=config)


def _run(config: config_dict.ConfigDict) -> Move:
  return Move(RUN_SPEED, config=config)


registry.register("quadruped_walk", _walk, default_config, family="dmc")
registry.register("quadruped_run", _run, default_config, family="dmc")

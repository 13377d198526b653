"""Sawyer base for the Meta-world tasks on MJX (``sawyer_xyz_env.py``).

A task subclasses :class:`SawyerEnv` and provides

* ``task_model()`` -> :class:`scene.TaskModel` (its bodies and contact pairs),
* class attributes ``HAND_INIT_POS``, ``TASK_LOW``/``TASK_HIGH`` (the range of
  Meta-world's ``rand_vec``, ``_random_reset_space``), ``GOAL_LOW``/
  ``GOAL_HIGH`` (``goal_space``, the obs clip of the goal slice) and
  ``MOVABLE_BODY`` (the body whose ``model.body_pos`` Meta-world overwrites
  with the task vector at reset, or ``None``),
* ``_reset_objects(data, task_vector) -> data``: place the objects
  (qpos/qvel; default: every non-hand joint at qpos0 and at rest),
* ``_task_info(data, task_vector) -> dict``: the task's constants of this
  episode (``target_pos`` and what the reward needs), read after kinematics,
* ``_object_obs(data) -> (14,)``: the obs object block ``[4:18]``,
* ``_reward(obs, data, info, action) -> (reward, success, terms)``.

Facts reproduced (Meta-world 3.1.1's ``sawyer_xyz_env.py``): action
``a[:3]`` clipped to [-1, 1], times 1/100, added to ``mocap_pos`` and clipped
to the mocap bounds (-0.5, 0.40, 0.05)/(0.5, 1.0, 0.5); gripper
``ctrl = [a3, -a3]``; frame_skip 5 at 2.5 ms, then the kinematics of the
state reached (its ``mj_forward``); the 39-dim observation ``[hand xpos,
gripper opening, 14 object slots, previous [0:18], goal]`` clipped to
``sawyer_observation_space`` before the reward; goal zeroed unless
``goal_observable``.

Hand reset: ``hand_reset_iterations`` x (mocap at ``HAND_INIT_POS``, gripper
open ``[-1, 1]``, 5 substeps), then ``init_tcp = tcp_center``. It starts from
the same state every time (after ``mj_resetData`` in the original; here the
hand starts at ``HAND_INIT_POS`` with the fingers open) and does not touch the
objects, so its result is a constant: by default (``hand_reset =
"precomputed"``) it is simulated once with native MuJoCo when the env is
built and copied into every reset, which costs no compile or run time;
``hand_reset = "simulate"`` runs the iterations in MJX (a ``lax.scan``) at
every reset. The tests check that the precomputed state is a fixed point of
the MJX dynamics under the reset action.

``State.info``: ``rng``, ``task_vector``, ``init_tcp``, ``body_pos`` (where
``MOVABLE_BODY`` is set), ``target_pos`` and the task's own constants.
``State.metrics``: ``success`` plus the task's reward terms (``near_object``,
``grasp_reward``, ``in_place_reward``, ``obj_to_target``, as Meta-world's info).

The task vector is drawn in :meth:`SawyerEnv.reset` and applied by the public
:meth:`SawyerEnv.reset_to_task`, so a run can be replayed from its vector.
Where ``MOVABLE_BODY`` is set, its position lives in ``info["body_pos"]`` and
is written into the MJX model inside every step (the batched model differs
per env only in that field).
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from ml_collections import config_dict
from mujoco import mjx
from mujoco_playground._src import mjx_env

from mrn_jax.envs import registry
from mrn_jax.envs.metaworld import arm, scene

ACTION_SCALE = 1.0 / 100.0
MOCAP_LOW = (-0.5, 0.40, 0.05)
MOCAP_HIGH = (0.5, 1.0, 0.5)
# SawyerXYZEnv._HAND_SPACE: obs clip bounds of the hand slices.
HAND_SPACE_LOW = (-0.525, 0.348, -0.0525)
HAND_SPACE_HIGH = (0.525, 1.025, 0.7)
OBS_SIZE = 39
# Gripper opening normaliser: claws are ~0.1 m apart when open.
GRIPPER_OPEN_DISTANCE = 0.1


def default_config() -> config_dict.ConfigDict:
  """Config shared by every Meta-world task (override per task as needed)."""
  return config_dict.create(
      ctrl_dt=0.0125,  # frame_skip 5 x 2.5 ms
      sim_dt=0.0025,
      episode_length=500,  # max_path_length; the EpisodeWrapper truncates
      action_repeat=1,
      impl=registry.default_impl(),
      goal_observable=False,  # the paper's setting: obs[36:39] = 0
      hand_reset_iterations=50,  # Meta-world's _reset_hand(steps=50)
      # "precomputed": the settled hand state of those iterations, computed
      # once with native MuJoCo at construction (no compile or run cost);
      # "simulate": run them in MJX at every reset (a lax.scan).
      hand_reset="precomputed",
      # "arm": the original's 7-joint arm carries the hand (envs/metaworld/
      # arm.py); "free": the hand on three slides, the arm stood in for by
      # the next four fields and arm_load / arm_reach
      hand="arm",
      hand_axis_mass=(0.2, 0.2, 2.3),
      hand_damping=0.0,
      hand_weld_timeconst=0.0275,  # the arm's lag (scene.compose_xml)
      arm_weld_timeconst=arm.WELD_TIMECONST,  # s: "arm"'s weld to the mocap
      arm_load=scene.ARM_LOAD,  # N down on the hand: the arm's weight
      arm_reach=True,  # the hand stops where the arm's reach ends (scene.ARM_REACH_*)
      solver_iterations=None,  # Newton iterations; None: the task's SOLVER_ITERATIONS (the original: 50)
      solver_ls_iterations=8,  # line-search iterations
      solver_cone="pyramidal",  # the original's elliptic runs far slower in MJX
      # pyramidal contacts as soft as elliptic ones (scene.soften_as_elliptic)
      soften_as_elliptic=True,
      naconmax=None,
      njmax=None,
  )


def mat_to_quat_xyzw(m):
  """scipy ``Rotation.from_matrix(m).as_quat()``: (x, y, z, w), scipy's sign.

  Same largest-of-four choice as scipy (``argmax([m00, m11, m22, trace])``),
  no sign canonicalisation, so door-open and sweep-into read the quaternion
  Meta-world reports.
  """
  trace = m[0, 0] + m[1, 1] + m[2, 2]
  candidates = jnp.stack([
      jnp.array([1.0 + m[0, 0] - m[1, 1] - m[2, 2], m[1, 0] + m[0, 1],
                 m[2, 0] + m[0, 2], m[2, 1] - m[1, 2]]),
      jnp.array([m[0, 1] + m[1, 0], 1.0 + m[1, 1] - m[2, 2] - m[0, 0],
                 m[2, 1] + m[1, 2], m[0, 2] - m[2, 0]]),
      jnp.array([m[0, 2] + m[2, 0], m[1, 2] + m[2, 1],
                 1.0 + m[2, 2] - m[0, 0] - m[1, 1], m[1, 0] - m[0, 1]]),
      jnp.array([m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1],
                 1.0 + trace]),
  ])
  choice = jnp.argmax(jnp.array([m[0, 0], m[1, 1], m[2, 2], trace]))
  q = candidates[choice]
  return q / jnp.linalg.norm(q)


class SawyerEnv(mjx_env.MjxEnv):
  """Meta-world Sawyer base: mocap-driven hand, 39-dim obs, true reward."""

  HAND_INIT_POS: tuple[float, float, float] = (0.0, 0.6, 0.2)
  TASK_LOW: tuple[float, ...] = ()
  TASK_HIGH: tuple[float, ...] = ()
  GOAL_LOW: tuple[float, float, float] = MOCAP_LOW
  GOAL_HIGH: tuple[float, float, float] = MOCAP_HIGH
  MOVABLE_BODY: str | None = None
  # Newton iterations when the config's solver_iterations is None.
  SOLVER_ITERATIONS: int = 4

  def __init__(self, config: config_dict.ConfigDict,
               config_overrides: dict[str, Any] | None = None):
    super().__init__(config, config_overrides)
    self._xml = scene.compose_xml(
        self.task_model(),
        hand_axis_mass=tuple(self._config.hand_axis_mass),
        hand_damping=float(self._config.hand_damping),
        weld_timeconst=float(self._config.hand_weld_timeconst),
        arm_weld_timeconst=float(self._config.arm_weld_timeconst),
        iterations=self.solver_iterations,
        ls_iterations=int(self._config.solver_ls_iterations),
        cone=str(self._config.solver_cone),
        reach_timeconst=(scene.ARM_REACH_TIMECONST if self._config.arm_reach
                         else None),
        hand=str(self._config.hand))
    self._mj_model = mujoco.MjModel.from_xml_string(self._xml)
    self._mj_model.opt.timestep = self.sim_dt
    if (self._config.soften_as_elliptic
        and self._mj_model.opt.cone == mujoco.mjtCone.mjCONE_PYRAMIDAL):
      scene.soften_as_elliptic(self._mj_model)
    self._mjx_model = mjx.put_model(self._mj_model, impl=self._config.impl)
    m = self._mj_model
    self._hand_body = m.body("hand").id
    self._rightclaw_body = m.body("rightclaw").id
    self._leftclaw_body = m.body("leftclaw").id
    self._right_ee_site = m.site("rightEndEffector").id
    self._left_ee_site = m.site("leftEndEffector").id
    self._movable_body = (None if self.MOVABLE_BODY is None
                          else m.body(self.MOVABLE_BODY).id)
    self._obs_low, self._obs_high = self._observation_bounds()
    joints = (arm.ARM_JOINTS if self._config.hand == "arm"
              else ("hand_x", "hand_y", "hand_z")) + ("r_close", "l_close")
    self._hand_dofs = [int(m.jnt_dofadr[m.joint(n).id]) for n in joints]
    self._hand_qpos = [int(m.jnt_qposadr[m.joint(n).id]) for n in joints]
    if self._hand_qpos != list(range(len(joints))):
      raise ValueError("the hand's joints must be the first ones")
    self._settled_hand = self._settle_hand_natively()

  # ----- task hooks -------------------------------------------------------
  @classmethod
  def task_model(cls) -> scene.TaskModel:
    raise NotImplementedError

  def _reset_objects(self, data: mjx.Data,
                     task_vector: jax.Array) -> mjx.Data:
    """Object joints at qpos0 and at rest (Meta-world's ``_set_obj_xyz``)."""
    del task_vector
    n_hand = len(self._hand_qpos)
    qpos0 = jnp.asarray(self._mj_model.qpos0, jnp.float32)
    return data.replace(qpos=data.qpos.at[n_hand:].set(qpos0[n_hand:]),
                        qvel=data.qvel.at[len(self._hand_dofs):].set(0.0))

  def _task_info(self, data: mjx.Data, task_vector: jax.Array) -> dict:
    raise NotImplementedError

  def _object_obs(self, data: mjx.Data) -> jax.Array:
    raise NotImplementedError

  def _reward(self, obs: jax.Array, data: mjx.Data, info: dict,
              action: jax.Array) -> tuple[jax.Array, jax.Array, dict]:
    raise NotImplementedError

  def _movable_body_pos(self, task_vector: jax.Array) -> jax.Array:
    """Position of ``MOVABLE_BODY`` for a task vector (default: its xyz)."""
    return task_vector[:3]

  # ----- helpers tasks use ------------------------------------------------
  def tcp_center(self, data: mjx.Data) -> jax.Array:
    """Mean of sites rightEndEffector and leftEndEffector."""
    return 0.5 * (data.site_xpos[self._right_ee_site] +
                  data.site_xpos[self._left_ee_site])

  def body_pos(self, data: mjx.Data, name: str) -> jax.Array:
    """``data.body(name).xpos`` (what Meta-world's ``get_body_com`` reads)."""
    return data.xpos[self._mj_model.body(name).id]

  def body_quat(self, data: mjx.Data, name: str) -> jax.Array:
    """``data.body(name).xquat`` (w, x, y, z)."""
    return data.xquat[self._mj_model.body(name).id]

  def site_pos(self, data: mjx.Data, name: str) -> jax.Array:
    return data.site_xpos[self._mj_model.site(name).id]

  def geom_pos(self, data: mjx.Data, name: str) -> jax.Array:
    return data.geom_xpos[self._mj_model.geom(name).id]

  def geom_xmat(self, data: mjx.Data, name: str) -> jax.Array:
    return data.geom_xmat[self._mj_model.geom(name).id]

  def qpos_adr(self, joint: str) -> int:
    return int(self._mj_model.jnt_qposadr[self._mj_model.joint(joint).id])

  def qvel_adr(self, joint: str) -> int:
    return int(self._mj_model.jnt_dofadr[self._mj_model.joint(joint).id])

  def model_for(self, info: dict) -> mjx.Model:
    """The MJX model of one env: ``MOVABLE_BODY`` placed at its position."""
    if self._movable_body is None:
      return self._mjx_model
    body_pos = self._mjx_model.body_pos.at[self._movable_body].set(
        info["body_pos"])
    return self._mjx_model.replace(body_pos=body_pos)

  # ----- observation ------------------------------------------------------
  def _observation_bounds(self):
    inf = jnp.inf
    goal_low = jnp.asarray(self.GOAL_LOW if self._config.goal_observable
                           else (0.0, 0.0, 0.0))
    goal_high = jnp.asarray(self.GOAL_HIGH if self._config.goal_observable
                            else (0.0, 0.0, 0.0))
    frame_low = jnp.concatenate([jnp.asarray(HAND_SPACE_LOW), jnp.array([-1.0]),
                                 jnp.full(14, -inf)])
    frame_high = jnp.concatenate([jnp.asarray(HAND_SPACE_HIGH),
                                  jnp.array([1.0]), jnp.full(14, inf)])
    return (jnp.concatenate([frame_low, frame_low, goal_low]),
            jnp.concatenate([frame_high, frame_high, goal_high]))

  def current_frame(self, data: mjx.Data) -> jax.Array:
    """``_get_curr_obs_combined_no_goal``: the 18-dim current frame."""
    hand = data.xpos[self._hand_body]
    claws = (data.xpos[self._rightclaw_body] - data.xpos[self._leftclaw_body])
    opening = jnp.clip(jnp.linalg.norm(claws) / GRIPPER_OPEN_DISTANCE, 0.0, 1.0)
    return jnp.concatenate([hand, opening[None], self._object_obs(data)])

  def observation(self, frame, prev_frame, target_pos) -> jax.Array:
    """39-dim obs ``[frame, prev_frame, goal]`` clipped to the obs space."""
    obs = jnp.concatenate([frame, prev_frame, target_pos])
    return jnp.clip(obs, self._obs_low, self._obs_high)

  # ----- reset / step -----------------------------------------------------
  def sample_task_vector(self, rng: jax.Array) -> jax.Array:
    """Meta-world's ``rand_vec ~ U(TASK_LOW, TASK_HIGH)``."""
    low, high = jnp.asarray(self.TASK_LOW), jnp.asarray(self.TASK_HIGH)
    return jax.random.uniform(rng, low.shape, minval=low, maxval=high)

  def reset(self, rng: jax.Array) -> mjx_env.State:
    rng, task_rng = jax.random.split(rng)
    return self.reset_to_task(rng, self.sample_task_vector(task_rng))

  def reset_to_task(self, rng: jax.Array,
                    task_vector: jax.Array) -> mjx_env.State:
    """Resets with a given task vector (the original's ``rand_vec``)."""
    task_vector = jnp.asarray(task_vector, jnp.float32)
    info = {"rng": rng, "task_vector": task_vector}
    if self._movable_body is not None:
      info["body_pos"] = self._movable_body_pos(task_vector)
    model = self.model_for(info)
    hand_init = jnp.asarray(self.HAND_INIT_POS, jnp.float32)
    data = mjx_env.make_data(
        self._mj_model, qpos=self._initial_hand_qpos(),
        ctrl=jnp.array([-1.0, 1.0]),
        mocap_pos=hand_init, mocap_quat=jnp.asarray(scene.HAND_QUAT),
        impl=self._config.impl, naconmax=self._config.naconmax,
        njmax=self._config.njmax)
    data = data.replace(qfrc_applied=self.arm_load_qfrc())
    data = self._reset_hand(model, data)
    data = mjx.kinematics(model, self._reset_objects(data, task_vector))
    # The objects do not move the hand, so this is the tcp right after the
    # hand reset, as in the original.
    info["init_tcp"] = self.tcp_center(data)
    info.update(self._task_info(data, task_vector))
    frame = self.current_frame(data)
    obs = self.observation(frame, frame, info["target_pos"])
    _, success, terms = self._reward(obs, data, info, jnp.zeros(4))
    metrics = dict(terms, success=jnp.zeros_like(success))
    return mjx_env.State(data, obs, jnp.zeros(()), jnp.zeros(()), metrics,
                         info)

  def arm_load_qfrc(self) -> jax.Array:
    """``qfrc_applied``: the arm's weight (``arm_load``) down the hand_z slide.

    It stays in ``data`` through every step (nothing else writes it). With
    ``hand = "arm"`` it is zero: gravity pulls the arm itself.
    """
    qfrc = jnp.zeros(self._mj_model.nv, jnp.float32)
    if self._config.hand == "arm":
      return qfrc
    return qfrc.at[2].set(-float(self._config.arm_load))

  def _initial_hand_qpos(self):
    """qpos0 with the hand slides at ``HAND_INIT_POS`` (the arm: qpos0).

    The original's reset starts from ``mj_resetData``'s qpos0, where every
    arm joint is at 0, and its mocap drags the arm to ``HAND_INIT_POS``.
    """
    qpos = jnp.asarray(self._mj_model.qpos0, jnp.float32)
    if self._config.hand == "arm":
      return qpos
    offset = jnp.asarray(self.HAND_INIT_POS) - jnp.asarray(scene.HAND_ORIGIN)
    return qpos.at[:3].set(offset)

  def _settle_hand_natively(self):
    """Hand/finger (qpos, qvel) after the hand reset, in native MuJoCo."""
    m = self._mj_model
    d = mujoco.MjData(m)
    d.qpos[:] = self._initial_hand_qpos()
    d.mocap_pos[0] = self.HAND_INIT_POS
    d.mocap_quat[0] = scene.HAND_QUAT
    d.ctrl[:] = (-1.0, 1.0)
    d.qfrc_applied[:] = np.asarray(self.arm_load_qfrc())
    n = int(self._config.hand_reset_iterations) * self.n_substeps
    mujoco.mj_step(m, d, nstep=max(n, 1)) if n else mujoco.mj_forward(m, d)
    return (jnp.asarray(d.qpos[self._hand_qpos], jnp.float32),
            jnp.asarray(d.qvel[self._hand_dofs], jnp.float32))

  def _reset_hand(self, model: mjx.Model, data: mjx.Data) -> mjx.Data:
    """``_reset_hand``: mocap held at HAND_INIT_POS, gripper open [-1, 1]."""
    n = int(self._config.hand_reset_iterations) * self.n_substeps
    if self._config.hand_reset == "precomputed":
      qpos, qvel = self._settled_hand
      return data.replace(
          qpos=data.qpos.at[jnp.asarray(self._hand_qpos)].set(qpos),
          qvel=data.qvel.at[jnp.asarray(self._hand_dofs)].set(qvel))
    if self._config.hand_reset != "simulate":
      raise ValueError(f"hand_reset must be 'precomputed' or 'simulate', got "
                       f"{self._config.hand_reset!r}")
    if n == 0:
      return data
    data = data.replace(ctrl=jnp.array([-1.0, 1.0]))

    def substep(d, _):
      return mjx.step(model, d), None

    data, _ = jax.lax.scan(substep, data, None, length=n)
    return data

  def step(self, state: mjx_env.State, action: jax.Array) -> mjx_env.State:
    model = self.model_for(state.info)
    data = state.data
    delta = jnp.clip(action[:3], -1.0, 1.0) * ACTION_SCALE
    mocap_pos = jnp.clip(data.mocap_pos + delta[None], jnp.asarray(MOCAP_LOW),
                         jnp.asarray(MOCAP_HIGH))
    data = data.replace(mocap_pos=mocap_pos,
                        mocap_quat=jnp.asarray(scene.HAND_QUAT)[None])
    grip = jnp.clip(action[3], -1.0, 1.0)  # MuJoCo clamps ctrl (ctrllimited)
    data = mjx_env.step(model, data, jnp.stack([grip, -grip]),
                        self.n_substeps)
    # Meta-world runs mj_forward after the physics: the observation and the
    # reward read the positions the last substep integrated to, where
    # mjx.step leaves those of the state before it (2.5 ms earlier).
    data = mjx.kinematics(model, data)
    obs, reward, success, terms = self.evaluate(data, state.info,
                                                state.obs[:18], action)
    metrics = dict(terms, success=success)
    # Meta-world never terminates: episodes end only at the time limit, which
    # the EpisodeWrapper applies (as truncation).
    return state.replace(data=data, obs=obs, reward=reward, metrics=metrics,
                         done=jnp.zeros_like(state.done))

  def evaluate(self, data: mjx.Data, info: dict, prev_frame: jax.Array,
               action: jax.Array):
    """Obs and true reward of ``data`` (the end of ``step``).

    Also usable on hand-built states (set qpos, run ``mjx.kinematics``).

    Args:
      data: state after the physics step, its kinematics computed from its
        qpos (``mjx.kinematics``).
      info: ``State.info`` of the episode (targets, init_tcp, ...).
      prev_frame: the previous observation's ``[0:18]``.
      action: the action of this step (some rewards read it).

    Returns:
      ``(obs, reward, success, terms)``: the clipped 39-dim obs, the reward
      computed from it, success (float 0/1) and the task's reward terms.
    """
    frame = self.current_frame(data)
    obs = self.observation(frame, prev_frame, info["target_pos"])
    reward, success, terms = self._reward(obs, data, info, action)
    return obs, reward, success.astype(jnp.float32), terms

  # ----- MjxEnv properties ------------------------------------------------
  @property
  def xml_path(self) -> str:
    return "<generated by mrn_jax.envs.metaworld.scene.compose_xml>"

  @property
  def xml(self) -> str:
    """The composed MJCF text."""
    return self._xml

  @property
  def settled_hand(self):
    """The hand's and fingers' (qpos, qvel) after the hand reset, as every
    reset starts them (``hand_reset = "precomputed"``)."""
    return self._settled_hand

  @property
  def solver_iterations(self) -> int:
    """Newton iterations: the config's, or the task's own when it is None."""
    value = self._config.solver_iterations
    return int(self.SOLVER_ITERATIONS if value is None else value)

  @property
  def num_hand_qpos(self) -> int:
    """qpos entries of the hand (arm or slides, then both fingers), which
    come first; the objects' follow."""
    return len(self._hand_qpos)

  @property
  def action_size(self) -> int:
    return 4

  @property
  def observation_size(self) -> int:
    return OBS_SIZE

  @property
  def mj_model(self) -> mujoco.MjModel:
    return self._mj_model

  @property
  def mjx_model(self) -> mjx.Model:
    return self._mjx_model


def settle_objects_natively(env, n_steps: int) -> np.ndarray:
  """qpos after ``n_steps`` native MuJoCo steps from qpos0, hand at rest.

  The base precomputes the hand reset natively and places the objects after
  it, so objects that Meta-world lets settle during ``_reset_hand`` (the
  sweep-into puck's height, the hammer's orientation) are settled here once,
  the same way, at construction.
  """
  m = env.mj_model
  d = mujoco.MjData(m)
  d.qpos[:] = np.asarray(env._initial_hand_qpos())  # pylint: disable=protected-access
  d.mocap_pos[0] = env.HAND_INIT_POS
  d.mocap_quat[0] = scene.HAND_QUAT
  d.ctrl[:] = (-1.0, 1.0)
  d.qfrc_applied[:] = np.asarray(env.arm_load_qfrc())
  mujoco.mj_step(m, d, nstep=n_steps)
  return d.qpos.copy()

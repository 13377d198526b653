"""Replay of native Meta-world recordings on our MJX tasks (fidelity checks).

A recording (made by ``benchmarks/metaworld_reference/native.py record``)
holds matched resets (``task_vectors``, the original's ``rand_vec``) and, for
each action kind (``expert``: Meta-world's v3 expert, closed-loop on the
native env; ``random``: smooth random actions), the actions and the native
trajectory: ``*_frames`` (R, T + 1, 18) = obs[0:18] at steps 0..T,
``*_reward`` and ``*_success`` (R, T + 1).

:func:`replay` plays the same actions open-loop from the same resets on our
task; :func:`errors` compares the two: the hand (obs[0:3]), the gripper
opening (obs[3]) and each object position slot the task reports (obs[4:7],
and obs[11:14] where the task has a second object) at given steps.
:func:`tcp_after_mocap_walk` is the arm's-reach check: where the hand ends
under a mocap walked out to a point (``native.py reach`` on the original).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from mrn_jax.envs.metaworld import TASKS, base, scene

# Object position slots of the 18-dim frame, per task (a second object only
# where the task reports one: hammer's nail).
OBJECT_SLOTS = {task: ((4, 7),) for task in TASKS}
OBJECT_SLOTS["hammer"] = ((4, 7), (11, 14))
ACTION_KINDS = ("expert", "random")


@functools.lru_cache(maxsize=None)
def _replayer(task: str, overrides=()):
  config = base.default_config()
  for field, value in overrides:
    config[field] = value
  env = TASKS[task](config)

  @jax.jit
  def run(task_vectors, actions):
    keys = jax.random.split(jax.random.PRNGKey(0), task_vectors.shape[0])
    state = jax.vmap(env.reset_to_task)(keys, task_vectors)

    def body(state, action):
      state = jax.vmap(env.step)(state, action)
      return state, (state.obs[:, :18], state.reward, state.metrics["success"])

    _, (frames, reward, success) = jax.lax.scan(
        body, state, jnp.swapaxes(actions, 0, 1))
    frames = jnp.concatenate([state.obs[None, :, :18], frames])
    zero = jnp.zeros((1,) + reward.shape[1:])
    return (jnp.swapaxes(frames, 0, 1),
            jnp.swapaxes(jnp.concatenate([zero, reward]), 0, 1),
            jnp.swapaxes(jnp.concatenate([zero, success]), 0, 1))

  return run


def replay(task: str, task_vectors, actions,
           overrides=()) -> dict[str, np.ndarray]:
  """Our task's trajectory under open-loop ``actions`` (R, T, 4).

  ``overrides``: ((field, value), ...) of the task's config.

  Returns ``frames`` (R, T + 1, 18), ``reward`` and ``success`` (R, T + 1),
  laid out as a recording's.
  """
  frames, reward, success = _replayer(task, tuple(overrides))(
      jnp.asarray(task_vectors, jnp.float32), jnp.asarray(actions, jnp.float32))
  return {"frames": np.asarray(frames), "reward": np.asarray(reward),
          "success": np.asarray(success)}


def errors(task: str, native_frames, our_frames, steps=(10, 50, 200)) -> dict:
  """Per-step errors, each (R,) per reset: ``hand``, ``gripper``, ``object``.

  ``hand`` and ``object`` are Euclidean distances (m); ``object`` is the
  largest over the task's object slots; ``gripper`` is |Δ obs[3]|.
  """
  out = {}
  for t in steps:
    if t >= native_frames.shape[1]:
      continue
    a, b = native_frames[:, t], our_frames[:, t]
    objects = [np.linalg.norm(a[:, lo:hi] - b[:, lo:hi], axis=-1)
               for lo, hi in OBJECT_SLOTS[task]]
    out[t] = {"hand": np.linalg.norm(a[:, :3] - b[:, :3], axis=-1),
              "gripper": np.abs(a[:, 3] - b[:, 3]),
              "object": np.max(objects, axis=0)}
  return out


# The reach check: the mocap walked from the hand's start at 1 cm per env
# step to a point and held there, this many env steps in all (``compare.py
# reach`` has ``native.py reach`` walk the original's as long).
REACH_WALK_STEPS = 200


def reach_scene(reach_timeconst=scene.ARM_REACH_TIMECONST):
  """Our hand alone (no objects, no contacts) as a ``mujoco.MjModel``;
  ``reach_timeconst=None`` leaves the arm's reach out."""
  xml = scene.compose_xml(scene.TaskModel(worldbody="", contact_pairs=()),
                          reach_timeconst=reach_timeconst)
  return mujoco.MjModel.from_xml_string(xml)  # its timestep: the env's sim_dt


def tcp_after_mocap_walk(model, point) -> np.ndarray:
  """Where our tcp (the pads' midpoint) ends after the mocap walk to
  ``point``, with the arm's load on the hand (native MuJoCo, an env step's
  substeps each step)."""
  config = base.default_config()
  substeps = round(config.ctrl_dt / config.sim_dt)
  data = mujoco.MjData(model)
  data.qfrc_applied[2] = -scene.ARM_LOAD
  pos, point = np.asarray(scene.HAND_ORIGIN, float), np.asarray(point, float)
  for _ in range(REACH_WALK_STEPS):
    pos = pos + np.clip(point - pos, -0.01, 0.01)
    data.mocap_pos[0] = pos
    mujoco.mj_step(model, data, nstep=substeps)
  return (data.body("rightpad").xpos + data.body("leftpad").xpos) / 2

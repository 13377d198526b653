"""Scripted policies (our own), pure jittable ``obs (39,) -> action (4,)``.

Each is a P-controller on the hand position ``obs[0:3]`` toward a waypoint
chosen from the object position ``obs[4:7]``; the phase is read from the
observation alone, so the policies are memoryless and ``vmap``-able. They
exist to show each task is solvable in this re-creation; they are written for
our geometry (hand frame, gripper-base box) and are not Meta-world's experts.
"""

import jax
import jax.numpy as jnp


def _move(hand, target, gain):
  return jnp.clip(gain * (target - hand), -1.0, 1.0)


def button_press(obs):
  """Line the gripper base up in front of the button, then push along +y."""
  hand, button = obs[0:3], obs[4:7]
  # The gripper-base box spans 0.039..0.093 above the hand: centre it on the
  # button by keeping the hand 0.07 below it (clipped by the mocap floor).
  aligned_xz = jnp.array([button[0], button[1] - 0.15, button[2] - 0.07])
  lined_up = jnp.all(jnp.abs((hand - aligned_xz)[jnp.array([0, 2])]) < 0.02)
  target = jnp.where(lined_up, aligned_xz.at[1].set(button[1] + 0.05),
                     aligned_xz.at[1].set(jnp.minimum(hand[1],
                                                      button[1] - 0.15)))
  return jnp.concatenate([_move(hand, target, 25.0), jnp.array([-1.0])])


def drawer_open(obs):
  """Come down behind the handle bar with open fingers and pull along -y."""
  hand, handle = obs[0:3], obs[4:7]
  above = handle + jnp.array([0.0, 0.0, 0.12])
  at_handle = handle + jnp.array([0.0, 0.0, -0.02])
  pull = handle + jnp.array([0.0, -0.3, -0.02])
  xy_far = jnp.linalg.norm(hand[:2] - handle[:2]) > 0.06
  z_far = jnp.abs(hand[2] - at_handle[2]) > 0.03
  target = jnp.where(xy_far, above, jnp.where(z_far, at_handle, pull))
  gain = jnp.where(xy_far | z_far, 10.0, 50.0)
  return jnp.concatenate([_move(hand, target, gain), jnp.array([-1.0])])


def window_open(obs):
  """Put the gripper base left of the handle bar, then push along +x."""
  hand, handle = obs[0:3], obs[4:7]
  ready = handle + jnp.array([-0.06, -0.03, -0.08])
  aligned_yz = jnp.all(jnp.abs((hand - ready)[1:]) < 0.02)
  x_clear = jnp.abs(hand[0] - ready[0]) < 0.02
  # Hold back in y until the hand is left of the bar, so it does not hit it.
  approach = ready.at[1].set(jnp.where(x_clear, ready[1], handle[1] - 0.12))
  push = ready.at[0].set(handle[0] + 0.1)
  target = jnp.where(aligned_yz, push, approach)
  return jnp.concatenate([_move(hand, target, 25.0), jnp.array([1.0])])


POLICIES = {
    "button-press": button_press,
    "drawer-open": drawer_open,
    "window-open": window_open,
}


def make_rollout(env, policy):
  """A jitted batch rollout of ``policy`` mixed with open-loop actions.

  Args:
    env: an unwrapped :class:`~mrn_jax.envs.metaworld.base.SawyerEnv`.
    policy: ``obs -> action``.

  Returns:
    ``run(rng, scripted_weight, open_loop)`` with ``scripted_weight`` (N,)
    and ``open_loop`` (T, N, 4), T the episode steps (one ``lax.scan``):
    env ``i`` takes ``w_i * policy(obs) + (1 - w_i) * open_loop[t, i]``. It returns a dict
    with ``obs`` (T + 1, N, 39; row 0 is the reset), ``reward`` and
    ``success`` (T, N) and ``task_vector`` (N, k). Reset and step are
    ``vmap``ped over N envs with independent task draws.
  """
  batched_policy = jax.vmap(policy)

  def run(rng, scripted_weight, open_loop):
    n = scripted_weight.shape[0]
    state = jax.vmap(env.reset)(jax.random.split(rng, n))

    def body(state, actions):
      w = scripted_weight[:, None]
      action = w * batched_policy(state.obs) + (1.0 - w) * actions
      state = jax.vmap(env.step)(state, action)
      return state, (state.obs, state.reward, state.metrics["success"])

    _, (obs, reward, success) = jax.lax.scan(body, state, open_loop)
    return {"obs": jnp.concatenate([state.obs[None], obs]), "reward": reward,
            "success": success, "task_vector": state.info["task_vector"]}

  return jax.jit(run)


# --- door-open, sweep-into, hammer (metaworld part 2) ----------------------
# Our own pure, jittable obs -> action policies. They read only the hand,
# gripper and object slots of the observation (never the goal slot, which the
# paper's setting zeroes) and emit P-control deltas clipped to [-1, 1].

# door-open: the handle frame at doorjoint = 0 (scipy (x, y, z, w) quaternion)
# and its offset from the hinge in door_link coordinates (door_open.py).
_DOOR_HANDLE_QUAT0 = (0.69078, -0.15058, 0.69087, 0.15116)
# Doorjoint angle at which the handle's x is mid-way through the success
# window |handle_x - target_x| <= 0.08 (theta in [-1.82, -1.38]); the policy
# stops pulling there instead of running into the joint limit.
_DOOR_STOP_ANGLE = -1.6


def door_angle_from_obs(obs):
  """Doorjoint angle from the handle quaternion obs[7:11] (scipy order).

  The handle turns with the door about world z, so q = q_z(theta) * q0.
  """
  x, y, z, w = obs[7], obs[8], obs[9], obs[10]
  x0, y0, z0, w0 = _DOOR_HANDLE_QUAT0
  # q * conj(q0), Hamilton product in (x, y, z, w) order.
  rz = w * (-z0) + z * w0 + x * (-y0) - y * (-x0)
  rw = w * w0 - x * (-x0) - y * (-y0) - z * (-z0)
  angle = 2.0 * jnp.arctan2(rz, rw)
  return jnp.arctan2(jnp.sin(angle), jnp.cos(angle))


def door_open(obs):
  """Hook the closed fingers behind the handle bar and pull the door round.

  Phases (as Meta-world's door expert): above the point behind the handle,
  down to handle height, then chase the handle (which pulls it round); stop
  once the door angle is inside the success window.
  """
  hand = obs[0:3]
  door = obs[4:7] + jnp.array([-0.05, 0.0, 0.0])
  far_xy = jnp.linalg.norm(hand[:2] - door[:2]) > 0.12
  high = jnp.abs(hand[2] - door[2]) > 0.04
  target = jnp.where(far_xy, door + jnp.array([0.06, 0.02, 0.2]),
                     jnp.where(high, door + jnp.array([0.06, 0.02, 0.0]),
                               door))
  opened = door_angle_from_obs(obs) <= _DOOR_STOP_ANGLE
  delta = jnp.where(opened, 0.0, _move(hand, target, 25.0))
  return jnp.concatenate([delta, jnp.ones(1)])


_SWEEP_HOLE = (0.0, 0.84, 0.02)


def sweep_into(obs):
  """Above the puck, down onto it, close the fingers, drag it to the hole."""
  hand = obs[0:3]
  puck = obs[4:7]
  grip_point = puck + jnp.array([-0.005, 0.0, 0.01])
  far_xy = jnp.linalg.norm(hand[:2] - grip_point[:2]) > 0.04
  high = jnp.abs(hand[2] - grip_point[2]) > 0.04
  target = jnp.where(far_xy, grip_point + jnp.array([0.0, 0.0, 0.3]),
                     jnp.where(high, grip_point, jnp.array(_SWEEP_HOLE)))
  near = (jnp.linalg.norm(hand[:2] - puck[:2]) <= 0.04) & (
      jnp.abs(hand[2] - puck[2]) <= 0.15)
  grab = jnp.where(near, 0.7, -1.0)
  return jnp.concatenate([_move(hand, target, 25.0), grab[None]])


# Where the hand drives the held hammer: the handle is gripped 0.04 behind the
# hammer origin, so the head's +y face comes down the nail's line (x 0.24,
# z 0.11) and pushes the nail head along +y.
_HAMMER_SWING_POINT = (0.05, 0.71, 0.16)
# Gripper opening obs[3]: 1.0 open, 0.33-0.45 closed on the r = 0.02 handle
# (the pads sink in under the squeeze), exactly 0.3 closed on nothing.
_HAMMER_HOLDING = (0.31, 0.6)


def hammer(obs):
  """Grasp the handle near its end, lift, line up with the nail, push.

  Unlike Meta-world's expert (which closes 4 cm above the handle axis and
  lifts while the fingers still close), the hand goes down until the pads
  cover the whole handle (the mocap floor, z = 0.05, stops it), closes, and
  moves only once the gripper opening says it holds the handle; closed on
  nothing, it opens and tries again.
  """
  hand = obs[0:3]
  hammer_pos = obs[4:7]
  grip_point = hammer_pos + jnp.array([-0.04, 0.0, 0.0])
  goal = jnp.array(_HAMMER_SWING_POINT)
  far_xy = jnp.linalg.norm(hand[:2] - grip_point[:2]) > 0.04
  hand_low = hand[2] < grip_point[2] + 0.025
  holding = (obs[3] > _HAMMER_HOLDING[0]) & (obs[3] < _HAMMER_HOLDING[1])
  empty = obs[3] <= _HAMMER_HOLDING[0]
  off_plane = jnp.linalg.norm(hand[jnp.array([0, 2])]
                              - goal[jnp.array([0, 2])]) > 0.02
  swing = jnp.where(off_plane, jnp.array([goal[0], hand[1], goal[2]]), goal)
  target = jnp.where(
      far_xy, grip_point + jnp.array([0.0, 0.0, 0.1]),
      jnp.where(holding, swing,
                jnp.where(empty, grip_point + jnp.array([0.0, 0.0, 0.1]),
                          grip_point)))
  grab = jnp.where(holding | (hand_low & ~far_xy & ~empty), 1.0, 0.0)
  return jnp.concatenate([_move(hand, target, 10.0), grab[None]])


POLICIES.update({
    "door-open": door_open,
    "sweep-into": sweep_into,
    "hammer": hammer,
})

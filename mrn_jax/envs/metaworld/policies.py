"""Scripted policies (our own), pure jittable ``obs (39,) -> action (4,)``.

Each is a P-controller on the hand position ``obs[0:3]`` toward a waypoint
chosen from the object position ``obs[4:7]``; the phase is read from the
observation alone, so the policies are memoryless and ``vmap``-able. They
exist to show each task is solvable in this re-creation; they are written for
our geometry (hand frame, gripper-base box) and are not Meta-world's experts.
"""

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
  push = ready.at[0].set(handle[0] + 0.25)
  target = jnp.where(aligned_yz, push, approach)
  return jnp.concatenate([_move(hand, target, 25.0), jnp.array([1.0])])


POLICIES = {
    "button-press": button_press,
    "drawer-open": drawer_open,
    "window-open": window_open,
}

"""Scripted policies (our own), pure jittable ``obs (39,) -> action (4,)``.

Each is a P-controller on the hand position ``obs[0:3]`` toward a waypoint
chosen from the object position ``obs[4:7]``; the phase is read from the
observation alone, so the policies are memoryless and ``vmap``-able. They
exist to show each task is solvable in this re-creation; they are written for
our geometry (hand frame, gripper-base box) and are not Meta-world's experts.
"""

import functools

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


@functools.lru_cache(maxsize=None)
def task_rollout(task: str):
  """``(env, make_rollout(env, POLICIES[task]))`` for a task's default config.

  Cached per process, so tests and scripts that share a task compile once.
  """
  from mrn_jax.envs import metaworld  # pylint: disable=import-outside-toplevel
  env = metaworld.TASKS[task](metaworld.base.default_config())
  return env, make_rollout(env, POLICIES[task])

"""One compiled rollout program per Meta-world task, shared by
tests/test_metaworld_base.py, test_metaworld_part1.py, test_metaworld_part2.py
and the native replay check in tests/test_metaworld_fidelity.py (all in the
xdist group ``metaworld``, so one process compiles each task once).

The program: ``NUM_ENVS`` resets from given task vectors and reset keys,
vmapped, then a ``lax.scan`` of ``NUM_STEPS`` steps whose actions come from
the scripted policy, uniform noise, a task-specific probe or given open-loop
actions, chosen by a traced ``mode``.
"""

import jax
import jax.numpy as jnp
import numpy as np

from mrn_jax.envs import registry
from mrn_jax.envs.metaworld import policies

NUM_ENVS = 20
NUM_STEPS = 160
SCRIPTED, RANDOM, PROBE, OPEN_LOOP = 0, 1, 2, 3
TASKS = ("button-press", "drawer-open", "window-open", "door-open",
         "sweep-into", "hammer")
XDIST_GROUP = "metaworld"
# hammer probe: scripted policy until this step (handle grasped and lifted
# off the table), then straight up at 0.5 cm/step for the remaining steps.
LIFT_START = 60


def _hammer_probe(obs, t):
  lift = jnp.array([0.0, 0.0, 0.5, 0.8])
  return jnp.where(t < LIFT_START, policies.hammer(obs), lift)


def _still(obs, t):
  del obs, t
  return jnp.zeros(4)


_PROBES = {**{task: _still for task in TASKS}, "hammer": _hammer_probe}


class Rollouts:
  """One compiled vmapped reset + scan for a task."""

  def __init__(self, name):
    self.name = name
    self.env = registry.get_spec(name).env_class(registry.task_config(name))
    policy, probe = policies.POLICIES[name], _PROBES[name]
    env = self.env

    def run(task_vectors, reset_keys, key, mode, open_loop):
      states = jax.vmap(env.reset_to_task)(reset_keys, task_vectors)

      def body(carry, step):
        state, key = carry
        t, given = step
        key, sub = jax.random.split(key)
        noise = jax.random.uniform(sub, (NUM_ENVS, 4), minval=-1.0,
                                   maxval=1.0)
        scripted = jax.vmap(policy)(state.obs)
        probed = jax.vmap(probe, in_axes=(0, None))(state.obs, t)
        action = jnp.select([mode == SCRIPTED, mode == RANDOM, mode == PROBE],
                            [scripted, noise, probed], given)
        state = jax.vmap(env.step)(state, action)
        return (state, key), (state.obs, state.reward,
                              state.metrics["success"])

      _, out = jax.lax.scan(body, (states, key),
                            (jnp.arange(NUM_STEPS), open_loop))
      return states.obs, out

    self._run = jax.jit(run)
    self._cache = {}

  def task_vectors(self, seed):
    keys = jax.random.split(jax.random.PRNGKey(seed), NUM_ENVS)
    return jax.vmap(self.env.sample_task_vector)(keys)

  def __call__(self, mode, task_vectors=None, seed=0, open_loop=None):
    """Rollout results as numpy; cached for the default random task draw.

    ``open_loop`` (NUM_STEPS, NUM_ENVS, 4): the actions of mode OPEN_LOOP.
    """
    cache_key = (mode, seed)
    if task_vectors is None and open_loop is None and cache_key in self._cache:
      return self._cache[cache_key]
    vectors = self.task_vectors(seed) if task_vectors is None else task_vectors
    keys = jax.random.split(jax.random.PRNGKey(seed + 1), NUM_ENVS + 1)
    given = (jnp.zeros((NUM_STEPS, NUM_ENVS, 4)) if open_loop is None
             else jnp.asarray(open_loop, jnp.float32))
    obs0, (obs, reward, success) = self._run(vectors, keys[1:], keys[0],
                                             mode, given)
    result = dict(obs0=np.asarray(obs0), obs=np.asarray(obs),
                  reward=np.asarray(reward), success=np.asarray(success),
                  task_vectors=np.asarray(vectors))
    if task_vectors is None and open_loop is None:
      self._cache[cache_key] = result
    return result

  def replay(self, task_vectors, actions):
    """``fidelity.replay``'s result (the same resets: keys of PRNGKey(0)) for
    R <= NUM_ENVS resets and T <= NUM_STEPS open-loop ``actions`` (R, T, 4),
    padded into this program's shape."""
    r, t = np.shape(actions)[:2]
    vectors = np.zeros((NUM_ENVS, np.shape(task_vectors)[1]), np.float32)
    vectors[:] = task_vectors[0]
    vectors[:r] = task_vectors
    keys = np.zeros((NUM_ENVS, 2), np.uint32)
    keys[:r] = np.asarray(jax.random.split(jax.random.PRNGKey(0), r))
    given = np.zeros((NUM_STEPS, NUM_ENVS, 4), np.float32)
    given[:t, :r] = np.swapaxes(actions, 0, 1)
    obs0, (obs, reward, success) = self._run(
        jnp.asarray(vectors), jnp.asarray(keys), jax.random.PRNGKey(0),
        OPEN_LOOP, jnp.asarray(given))
    obs0, obs = np.asarray(obs0)[:r, :18], np.asarray(obs)[:t, :r, :18]
    frames = np.concatenate([obs0[:, None], np.swapaxes(obs, 0, 1)], axis=1)
    zero = np.zeros((r, 1), np.float32)
    return {"frames": frames,
            "reward": np.concatenate(
                [zero, np.asarray(reward)[:t, :r].T], axis=1),
            "success": np.concatenate(
                [zero, np.asarray(success)[:t, :r].T], axis=1)}


_SHARED = {}


def shared(name):
  """One :class:`Rollouts` (one compile) per task for the whole process."""
  if name not in _SHARED:
    _SHARED[name] = Rollouts(name)
  return _SHARED[name]

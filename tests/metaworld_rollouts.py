"""One compiled rollout program per Meta-world task, shared by
tests/test_metaworld_base.py, test_metaworld_part1.py, test_metaworld_part2.py
and the native replay check in tests/test_metaworld_fidelity.py (all in the
xdist group ``metaworld``, so one process compiles each task once).

The programs: ``NUM_ENVS`` resets from given task vectors and reset keys,
vmapped, and a ``lax.scan`` of ``CHUNK`` steps from given states, whose
actions come from the scripted policy, uniform noise, a task-specific probe
or given open-loop actions, chosen by a traced ``mode``. A rollout runs the
scan chunk after chunk: ``NUM_STEPS`` for a policy (``RANDOM_STEPS`` for the
uniform noise), and only as long as the
recording for a replay (the native recordings are 60 steps; all of a
task's replay in one rollout, ``Rollouts.replay_all``).
"""

import jax
import jax.numpy as jnp
import numpy as np

import conftest
from mrn_jax.envs import registry
from mrn_jax.envs.metaworld import policies

NUM_ENVS = 12  # the replays: 6 expert and 6 random resets side by side
NUM_STEPS = 160
# The random policy's rollouts: long enough to show it does not succeed and
# stays finite, 3 chunks instead of 8 (each chunk of window-open's program
# runs 3.5 s at 12 envs).
RANDOM_STEPS = 60
CHUNK = 20  # steps per call of the compiled scan; NUM_STEPS is a multiple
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
  """A task's vmapped reset and a ``CHUNK``-step scan, each compiled once.

  A rollout is the reset, then as many chunks as its steps need: the
  scripted, random and probe modes run ``NUM_STEPS``, a replay only as many
  chunks as its recording's length.
  """

  def __init__(self, name):
    self.name = name
    self.env = registry.get_spec(name).env_class(registry.task_config(name))
    policy, probe = policies.POLICIES[name], _PROBES[name]
    env = self.env

    def start(task_vectors, reset_keys):
      return jax.vmap(env.reset_to_task)(reset_keys, task_vectors)

    def advance(states, key, first_step, mode, open_loop):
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

      steps = first_step + jnp.arange(CHUNK)
      (states, key), out = jax.lax.scan(body, (states, key),
                                        (steps, open_loop))
      return states, key, out

    # 19 chunks per task (and a reset of 250 physics steps per rollout):
    # worth LLVM's optimisations, which the suite turns off
    # (tests/conftest.py). window-open's chunk ran in 3.8 s with them and
    # 14.9 s without, for 56 s of compile against 35.
    self._start = jax.jit(start, compiler_options=conftest.OPTIMIZED)
    self._advance = jax.jit(advance, compiler_options=conftest.OPTIMIZED)
    self._cache = {}

  def _rollout(self, task_vectors, reset_keys, key, mode, open_loop):
    """obs0 and the per-step (obs, reward, success), as numpy, for the
    ``len(open_loop)`` (a multiple of ``CHUNK``) steps; the last states are
    kept as ``self.last_states``."""
    states = self._start(task_vectors, reset_keys)
    obs0, outs = states.obs, []
    mode = jnp.int32(mode)
    for first in range(0, len(open_loop), CHUNK):
      states, key, out = self._advance(states, key, jnp.int32(first), mode,
                                       open_loop[first:first + CHUNK])
      outs.append(out)
    self.last_states = states
    return np.asarray(obs0), tuple(
        np.concatenate([np.asarray(out[i]) for out in outs]) for i in range(3))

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
    steps = RANDOM_STEPS if mode == RANDOM else NUM_STEPS
    given = (jnp.zeros((steps, NUM_ENVS, 4)) if open_loop is None
             else jnp.asarray(open_loop, jnp.float32))
    obs0, (obs, reward, success) = self._rollout(vectors, keys[1:], keys[0],
                                                 mode, given)
    result = dict(obs0=obs0, obs=obs, reward=reward, success=success,
                  task_vectors=np.asarray(vectors), last=self.last_states)
    if task_vectors is None and open_loop is None:
      self._cache[cache_key] = result
    return result

  def replay(self, task_vectors, actions):
    """``replay_all`` of one recording."""
    return self.replay_all([(task_vectors, actions)])[0]

  def replay_all(self, recordings):
    """``fidelity.replay``'s result (the same resets: keys of PRNGKey(0))
    for each of ``recordings``, ``(task_vectors, actions)`` pairs of R resets
    and T <= NUM_STEPS open-loop ``actions`` (R, T, 4), all in one rollout
    (their R summed <= NUM_ENVS), padded into this program's shape."""
    sizes = [np.shape(actions)[0] for _, actions in recordings]
    if sum(sizes) > NUM_ENVS:
      raise ValueError(f"{sizes} resets: more than NUM_ENVS = {NUM_ENVS}")
    horizon = max(np.shape(actions)[1] for _, actions in recordings)
    steps = -(-horizon // CHUNK) * CHUNK
    width = np.shape(recordings[0][0])[1]
    vectors = np.zeros((NUM_ENVS, width), np.float32)
    vectors[:] = recordings[0][0][0]
    keys = np.zeros((NUM_ENVS, 2), np.uint32)
    given = np.zeros((steps, NUM_ENVS, 4), np.float32)
    offsets = np.cumsum([0] + sizes)
    for (task_vectors, actions), lo, r in zip(recordings, offsets, sizes):
      vectors[lo:lo + r] = task_vectors
      keys[lo:lo + r] = np.asarray(jax.random.split(jax.random.PRNGKey(0), r))
      given[:np.shape(actions)[1], lo:lo + r] = np.swapaxes(actions, 0, 1)
    obs0, (obs, reward, success) = self._rollout(
        jnp.asarray(vectors), jnp.asarray(keys), jax.random.PRNGKey(0),
        OPEN_LOOP, jnp.asarray(given))
    results = []
    for (_, actions), lo, r in zip(recordings, offsets, sizes):
      t, envs = np.shape(actions)[1], slice(lo, lo + r)
      frames = np.concatenate([obs0[envs, None, :18],
                               np.swapaxes(obs[:t, envs, :18], 0, 1)], axis=1)
      zero = np.zeros((r, 1), np.float32)
      results.append({
          "frames": frames,
          "reward": np.concatenate([zero, reward[:t, envs].T], axis=1),
          "success": np.concatenate([zero, success[:t, envs].T], axis=1)})
    return results


_SHARED = {}


def shared(name):
  """One :class:`Rollouts` (one compile) per task for the whole process."""
  if name not in _SHARED:
    _SHARED[name] = Rollouts(name)
  return _SHARED[name]

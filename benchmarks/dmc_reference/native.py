"""Real dm_control's side of ``compare.py``; runs in the official code's venv
(``benchmarks/official_learning/setup.sh``: dm-control with its own MuJoCo),
with NumPy and dm_control only.

  python native.py replay TASK STATES.npz OUT.npz [--physics playground]
      From each given state (``qpos``, ``qvel``: (R, nq), (R, nv)), the
      given actions open-loop (``actions``: (R, T, nu)); writes the
      observations (R, T + 1, obs), rewards (R, T) and qpos (R, T + 1, nq).
  python native.py transfer TASK WEIGHTS.npz STATES.npz OUT.npz [--physics ...]
      From each given state, an exported actor (``policy_export.py``)
      closed-loop for ``--steps`` steps: writes ``returns`` (R,) and
      ``rewards`` (R, T).

``--physics playground`` sets the physics options MuJoCo Playground's copy of
the task's model sets (its solver iterations and line-search iterations,
and Euler damping off), so that a gap between the two simulators can be put
down to those options or not. Observations are the suite's dict flattened in
its key order, as the official code's ``dmc2gym`` does.
"""

import argparse
import os
import sys

import mujoco
import numpy as np
from dm_control import suite

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)),
                                "..", "metaworld_reference"))
import policy_export  # noqa: E402  its NumPy forward pass imports no JAX

# The physics options Playground's XML gives each task's model; dm_control's
# models use MuJoCo's defaults (100 iterations, 50 line-search iterations,
# Euler damping on).
PLAYGROUND_SOLVER = {
    "walker": {"iterations": 2, "ls_iterations": 5},
    "cheetah": {"iterations": 4, "ls_iterations": 8},
}


def load(task, physics):
  domain, _, name = task.partition("_")
  env = suite.load(domain, name, task_kwargs={"random": 0})
  if physics == "playground":
    opt = env.physics.model.opt
    for field, value in PLAYGROUND_SOLVER[domain].items():
      setattr(opt, field, value)
    opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_EULERDAMP)
  return env


def flat(observation):
  return np.concatenate([np.asarray(v, np.float64).ravel()
                         for v in observation.values()])


def set_state(env, qpos, qvel):
  """The suite task's episode start, then the given state; its observation."""
  env.reset()
  with env.physics.reset_context():
    env.physics.data.qpos[:] = qpos
    env.physics.data.qvel[:] = qvel
  return flat(env.task.get_observation(env.physics))


def replay(env, states):
  obs, rewards, qpos = [], [], []
  for i in range(len(states["qpos"])):
    o = [set_state(env, states["qpos"][i], states["qvel"][i])]
    q = [env.physics.data.qpos.copy()]
    r = []
    for action in states["actions"][i]:
      step = env.step(action)
      o.append(flat(step.observation))
      q.append(env.physics.data.qpos.copy())
      r.append(step.reward)
    obs.append(o), rewards.append(r), qpos.append(q)
  return {"obs": np.asarray(obs), "rewards": np.asarray(rewards),
          "qpos": np.asarray(qpos)}


def transfer(env, weights, states, steps):
  act = policy_export.numpy_policy(weights)
  rewards = np.zeros((len(states["qpos"]), steps))
  for i in range(len(states["qpos"])):
    obs = set_state(env, states["qpos"][i], states["qvel"][i])
    for t in range(steps):
      step = env.step(act(obs[None])[0].astype(np.float64))
      obs = flat(step.observation)
      rewards[i, t] = step.reward
  return {"returns": rewards.sum(axis=1), "rewards": rewards}


def main():
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  sub = parser.add_subparsers(dest="command", required=True)
  rp = sub.add_parser("replay")
  rp.add_argument("task")
  rp.add_argument("states")
  rp.add_argument("out")
  tr = sub.add_parser("transfer")
  tr.add_argument("task")
  tr.add_argument("weights")
  tr.add_argument("states")
  tr.add_argument("out")
  tr.add_argument("--steps", type=int, default=1000)
  for p in (rp, tr):
    p.add_argument("--physics", choices=("dm_control", "playground"),
                   default="dm_control")
  args = parser.parse_args()
  env = load(args.task, args.physics)
  states = dict(np.load(args.states))
  if args.command == "replay":
    out = replay(env, states)
  else:
    out = transfer(env, args.weights, states, args.steps)
  np.savez(args.out, **out)


if __name__ == "__main__":
  main()

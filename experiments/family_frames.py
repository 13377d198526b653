"""One rendered frame per task family, as PNGs (the docs' ``docs/frames``).

Usage::

  python -m experiments.family_frames [--out docs/frames] [--step 60]
      [--run walker_walk=runs/x ...] [--width 320 --height 240]

Each task runs ``--step`` steps from a reset and its last frame is saved as
``<out>/<task>.png``: walker_walk, cheetah_run and quadruped_walk with zero
actions (or the deterministic policy of a run's latest checkpoint, given
as ``--run task=workdir``), door-open with this project's scripted policy
(:mod:`mrn_jax.envs.metaworld.policies`), its door and goal placed.
"""

from __future__ import annotations

import argparse
import os

TASKS = ("walker_walk", "cheetah_run", "quadruped_walk", "door-open")


def _zero_policy(size):
  import jax.numpy as jnp  # pylint: disable=g-import-not-at-top
  return lambda params, obs: jnp.zeros(size)


def _policy(task: str, env, runs: dict):
  """``(policy_fn, params)`` for ``task``."""
  if task in runs:
    from experiments import render as render_cli  # pylint: disable=g-import-not-at-top
    workdir = runs[task]
    trainer = render_cli._trainer(render_cli.load_config(workdir))  # pylint: disable=protected-access
    state = render_cli.restore_state(trainer, workdir,
                                     render_cli.pick_step(workdir, None))
    return render_cli.policy_of(trainer, state)
  from mrn_jax.envs.metaworld import policies  # pylint: disable=g-import-not-at-top
  if task in policies.POLICIES:
    scripted = policies.POLICIES[task]
    return (lambda params, obs: scripted(obs)), None
  return _zero_policy(env.action_size), None


def main(argv=None) -> None:
  p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
  p.add_argument("--out", default=os.path.join("docs", "frames"))
  p.add_argument("--step", type=int, default=60)
  p.add_argument("--run", action="append", default=[],
                 help="task=workdir: that run's policy for that task")
  p.add_argument("--width", type=int, default=320)
  p.add_argument("--height", type=int, default=240)
  args = p.parse_args(argv)

  import jax  # pylint: disable=g-import-not-at-top
  from PIL import Image  # pylint: disable=g-import-not-at-top
  from mrn_jax import envs, render  # pylint: disable=g-import-not-at-top

  runs = dict(r.split("=", 1) for r in args.run)
  os.makedirs(args.out, exist_ok=True)
  for task in TASKS:
    env = envs.make(task, episode_length=args.step)
    policy_fn, params = _policy(task, env, runs)
    run = render.rollout(env, policy_fn, params, jax.random.PRNGKey(0), 1,
                         args.step)
    frame = render.frames(task, run.qpos[0, -1:], width=args.width,
                          height=args.height, **run.scenes[0])[0]
    path = os.path.join(args.out, f"{task}.png")
    Image.fromarray(frame).save(path)
    print(f"{path}: step {args.step}, return {run.returns[0, -1]:.1f}")


if __name__ == "__main__":
  main()

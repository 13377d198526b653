"""Command-line entry: a video of a run's deterministic policy.

``mrn-render --workdir runs/x [--step N] [--episodes 3] --out x.mp4``
restores the run's config (``<workdir>/config.json``) and a checkpoint (the
latest, or ``--step``), runs the deterministic policy for ``--episodes``
episodes in one env and writes one H.264 MP4: the episodes one after
another, each frame with the true return so far and, for Meta-world, the
success flag. A run of several seeds (``num_seeds`` > 1) renders seed 0
unless ``--seed_index`` says otherwise.

Checkpoints are read as a relaunch reads them (``checkpoint.Checkpointer``,
read-only, so the temporary directory of a checkpoint being written stays):
a live run can be rendered while it trains, and a damaged checkpoint is an
error, not a state with zeros or flipped bytes in it.

Exit codes: 0 done; 2 bad input (no run, no checkpoint, unknown step).
"""

from __future__ import annotations

import argparse
import functools
import importlib
import json
import os
import sys
import time


class RunError(ValueError):
  """The workdir holds no run or no checkpoint that can be rendered."""


def _parser() -> argparse.ArgumentParser:
  p = argparse.ArgumentParser(
      prog="mrn-render", description=__doc__.split("\n\n")[1],
      formatter_class=argparse.RawDescriptionHelpFormatter)
  p.add_argument("--workdir", required=True, help="run directory")
  p.add_argument("--out", default="", help="MP4 to write (default: "
                 "<workdir>/videos/step_<N>.mp4)")
  p.add_argument("--step", type=int, default=None,
                 help="checkpoint step (default: the latest)")
  p.add_argument("--episodes", type=int, default=3)
  p.add_argument("--seed_index", type=int, default=0,
                 help="which seed of a run with num_seeds > 1")
  p.add_argument("--episode_seed", type=int, default=0,
                 help="PRNG seed of the episodes' resets")
  p.add_argument("--episode_length", type=int, default=0,
                 help="steps per episode (default: the run's)")
  p.add_argument("--width", type=int, default=320)
  p.add_argument("--height", type=int, default=240)
  p.add_argument("--fps", type=float, default=0.0,
                 help="frames per second (default: the env's control rate)")
  return p


# -- the run ---------------------------------------------------------------
def _merge(base, saved: dict):
  """``base`` (a ConfigDict) with every value of ``saved`` written in."""
  from ml_collections import config_dict  # pylint: disable=g-import-not-at-top
  with base.unlocked():
    for key, value in saved.items():
      current = base.get(key)
      if isinstance(value, dict) and isinstance(current,
                                                config_dict.ConfigDict):
        _merge(current, value)
      elif isinstance(value, dict):
        base[key] = config_dict.ConfigDict(value)
      elif isinstance(current, tuple) and isinstance(value, list):
        base[key] = tuple(value)
      else:
        base[key] = value
  return base


def load_config(workdir: str):
  """The run's config: ``config.json`` written over its algorithm's config
  file (fields added to the configs since the run keep their defaults)."""
  path = os.path.join(workdir, "config.json")
  if not os.path.isfile(path):
    parts = (sorted(d for d in os.listdir(workdir) if d.startswith("process_"))
             if os.path.isdir(workdir) else [])
    hint = (f"; a multi-process run: pass --workdir {workdir}/{parts[0]}"
            if parts else "")
    raise RunError(f"no run in {workdir}: {path} is missing{hint}")
  with open(path, encoding="utf-8") as f:
    saved = json.load(f)
  try:
    module = importlib.import_module(f"experiments.configs.{saved['algo']}")
  except (KeyError, ModuleNotFoundError):
    from experiments.configs import default as module  # pylint: disable=g-import-not-at-top
  try:
    base = module.get_config(saved.get("task", "tiny"))
  except ValueError:  # a task without paper settings (e.g. the probe)
    base = module.get_config("tiny")
  return _merge(base, saved)


def checkpoint_steps(workdir: str) -> list[int]:
  """Steps of the finished checkpoints in ``<workdir>/checkpoints``."""
  directory = os.path.join(workdir, "checkpoints")
  if not os.path.isdir(directory):
    return []
  return sorted(int(d) for d in os.listdir(directory) if d.isdigit() and
                os.path.isdir(os.path.join(directory, d, "default")))


def pick_step(workdir: str, step: int | None) -> int:
  """``step``, or the latest checkpoint; :class:`RunError` if none."""
  steps = checkpoint_steps(workdir)
  if not steps:
    raise RunError(f"no checkpoint in {os.path.join(workdir, 'checkpoints')}"
                   " (a run writes one every checkpoint_frequency steps and "
                   "at its end)")
  if step is None:
    return steps[-1]
  if step not in steps:
    raise RunError(f"no checkpoint at step {step} in {workdir}; steps there: "
                   f"{', '.join(map(str, steps))}")
  return step


def _trainer(config):
  from mrn_jax import train  # pylint: disable=g-import-not-at-top
  return train.make_trainer(config)


@functools.lru_cache(maxsize=4)
def _abstract_state(trainer):
  """Shapes and dtypes of one seed's state (traced, nothing computed)."""
  import jax  # pylint: disable=g-import-not-at-top
  return jax.eval_shape(trainer.init_state, jax.random.PRNGKey(0))


def restore_state(trainer, workdir: str, step: int, seed_index: int = 0):
  """The train state of one seed at ``step``.

  Raises:
    RunError: ``seed_index`` is not a seed of the run, or the checkpoint is
      damaged, of another config, or fails to read (the cause named).
  """
  import jax  # pylint: disable=g-import-not-at-top
  from mrn_jax import checkpoint, seeds as seeds_lib  # pylint: disable=g-import-not-at-top

  num_seeds = trainer.num_seeds
  if not 0 <= seed_index < num_seeds:
    raise RunError(f"--seed_index {seed_index} is not a seed of this run "
                   f"(num_seeds={num_seeds})")
  template = _abstract_state(trainer)
  if num_seeds > 1:  # the seed axis on every leaf but the shared step
    template = jax.tree_util.tree_map_with_path(
        lambda where, x: x if jax.tree_util.keystr(where) == ".env_steps" else
        jax.ShapeDtypeStruct((num_seeds, *x.shape), x.dtype), template)
  ckpt = checkpoint.Checkpointer(os.path.join(workdir, "checkpoints"),
                                 read_only=True)
  try:
    state = ckpt.restore(step, template)
  except checkpoint.CheckpointError as e:
    raise RunError(str(e)) from None
  except Exception as e:  # pylint: disable=broad-except
    raise RunError(str(ckpt.read_failure(step, e))) from e
  return seeds_lib.unstack(state, seed_index) if num_seeds > 1 else state


# -- the video -------------------------------------------------------------
def render_run(workdir: str, out: str = "", *, step: int | None = None,
               episodes: int = 3, seed_index: int = 0, episode_seed: int = 0,
               episode_length: int = 0, width: int = 320, height: int = 240, fps: float = 0.0,
               say=print) -> str:
  """Writes the video of a run's checkpoint (see the module docstring) and
  returns its path."""
  import jax  # pylint: disable=g-import-not-at-top
  from mrn_jax import envs, render  # pylint: disable=g-import-not-at-top

  if episodes < 1:
    raise RunError(f"--episodes must be >= 1, got {episodes}")
  config = load_config(workdir)
  step = pick_step(workdir, step)
  trainer = _trainer(config)
  state = restore_state(trainer, workdir, step, seed_index)
  policy_fn, params = render.policy_of(trainer, state)
  overrides = dict(config.env_overrides)
  if episode_length:
    overrides["episode_length"] = episode_length
  env = envs.make(config.task, **overrides)
  length = int(envs.task_config(config.task, **overrides).episode_length)
  out = out or os.path.join(workdir, "videos", f"step_{step}.mp4")
  say(f"mrn-render: {config.algo} on {config.task}, step {step}, "
      f"{episodes} episodes of {length} steps -> {out}")
  start = time.perf_counter()
  run, _ = render.policy_video(
      config.task, env, policy_fn, params, out, episodes=episodes,
      episode_length=length, header=[f"{config.algo} {config.task} step "
                                     f"{step}"],
      key=jax.random.PRNGKey(episode_seed), fps=fps, width=width,
      height=height)
  finals = ", ".join(f"{r[-1]:.1f}" for r in run.returns)
  say(f"mrn-render: wrote {out} ({episodes * length} frames, returns "
      f"{finals}, {time.perf_counter() - start:.1f} s)")
  return out


def main(argv: list[str] | None = None) -> int:
  """``mrn-render``; returns the exit code (0 done, 2 bad input)."""
  args = _parser().parse_args(sys.argv[1:] if argv is None else argv)
  from mrn_jax import render  # pylint: disable=g-import-not-at-top
  try:
    render_run(args.workdir, args.out, step=args.step,
               episodes=args.episodes, seed_index=args.seed_index,
               episode_seed=args.episode_seed,
               episode_length=args.episode_length, width=args.width,
               height=args.height, fps=args.fps)
  except (RunError, render.RenderError) as e:
    print(f"error: {e}", file=sys.stderr, flush=True)
    return 2
  return 0


if __name__ == "__main__":
  sys.exit(main())

"""A run's deterministic SAC actor as plain arrays, for the native side.

``native.py transfer`` runs in the reference venv without JAX, so the actor
travels as ``w0, b0, w1, b1, ...`` (ReLU hidden layers, a linear head whose
first ``action_size`` outputs are the mean) and both sides evaluate it with
the same NumPy forward pass: tanh of the mean, SAC's deterministic action.
"""

from __future__ import annotations

import os
import sys

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(
    os.path.abspath(__file__))))
if ROOT not in sys.path:
  sys.path.insert(0, ROOT)


def num_seeds(workdir: str) -> int:
  from experiments import render  # pylint: disable=import-outside-toplevel
  return int(render.load_config(workdir).num_seeds)


def actor_layers(workdir: str, seed_index: int = 0, step: int | None = None):
  """``(step, [(kernel, bias), ...], action_size)`` of a run's checkpoint."""
  import jax  # pylint: disable=import-outside-toplevel
  from experiments import render  # pylint: disable=import-outside-toplevel
  config = render.load_config(workdir)
  step = render.pick_step(workdir, step)
  trainer = render._trainer(config)  # pylint: disable=protected-access
  if not hasattr(trainer, "sac"):
    raise SystemExit(f"{workdir}: transfer needs a SAC-family run, not "
                     f"{config.algo!r}")
  state = render.restore_state(trainer, workdir, step, seed_index)
  params = trainer.eval_args(state, None)[0]
  params = params.get("params", params)
  # Actor > MLP > Dense_0..Dense_n (flax's names, in layer order).
  mlp = next(iter(params.values()))
  mlp = mlp if "Dense_0" in mlp else next(iter(mlp.values()))
  names = sorted(mlp, key=lambda n: int(n.split("_")[1]))
  layers = [(np.asarray(jax.device_get(mlp[n]["kernel"]), np.float32),
             np.asarray(jax.device_get(mlp[n]["bias"]), np.float32))
            for n in names]
  return step, layers, layers[-1][0].shape[1] // 2


def save_actor(workdir: str, out: str, seed_index: int = 0,
               step: int | None = None) -> int:
  """Writes the actor to ``out`` (.npz); returns the checkpoint's step."""
  step, layers, action_size = actor_layers(workdir, seed_index, step)
  arrays = {"action_size": np.asarray(action_size)}
  for i, (w, b) in enumerate(layers):
    arrays[f"w{i}"], arrays[f"b{i}"] = w, b
  np.savez(out, **arrays)
  return step


def numpy_policy(path: str):
  """``obs batch -> actions`` from a saved actor (native.py's forward)."""
  weights = np.load(path)
  n = len([k for k in weights.files if k.startswith("w")])
  layers = [(weights[f"w{i}"], weights[f"b{i}"]) for i in range(n)]
  action_size = int(weights["action_size"])

  def act(obs):
    x = np.asarray(obs, np.float32)
    for i, (w, b) in enumerate(layers):
      x = x @ w + b
      if i < n - 1:
        x = np.maximum(x, 0.0)
    return np.tanh(x[..., :action_size])

  return act


def main(argv=None):
  import argparse  # pylint: disable=import-outside-toplevel
  parser = argparse.ArgumentParser(
      description="Export a run's deterministic actor for compare.py "
      "transfer --weights.")
  parser.add_argument("workdir")
  parser.add_argument("out", help="the .npz to write")
  parser.add_argument("--seed_index", type=int, default=0)
  parser.add_argument("--step", type=int, default=None,
                      help="the checkpoint (default: the latest)")
  args = parser.parse_args(argv)
  step = save_actor(args.workdir, args.out, args.seed_index, args.step)
  print(f"{args.out}: step {step}, seed index {args.seed_index}")


if __name__ == "__main__":
  main()

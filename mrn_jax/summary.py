"""The end-of-run summary printed by the CLI."""

import os

from mrn_jax import logger


def first_and_last_returns(workdir: str):
  """``((step, return), (step, return))`` of the run's first and last
  evaluations in ``metrics.csv`` (each the mean over the seeds evaluated at
  that step), or ``None`` when the run has no evaluation yet."""
  if not os.path.exists(os.path.join(workdir, "metrics.csv")):
    return None
  by_step: dict[int, list[float]] = {}
  for row in logger.read_metrics(workdir):
    value = row.get("eval/episode_return", "")
    if value not in ("", None):
      by_step.setdefault(int(row["step"]), []).append(float(value))
  if not by_step:
    return None
  return tuple((step, sum(by_step[step]) / len(by_step[step]))
               for step in (min(by_step), max(by_step)))


def format_summary(config, final: dict, workdir: str) -> str:
  """A few lines: labels used, reward-model accuracy, and the true return
  at the run's first evaluation (step 0 for a new run) and at its end."""
  lines = [f"== {config.algo} on {config.task}: {config.num_train_steps} steps"]
  num_seeds = config.get("num_seeds", 1)
  if num_seeds > 1:
    lines.append(f"seeds {config.seed}–{config.seed + num_seeds - 1}; the "
                 "figures below are their means (metrics.csv has a row per "
                 "seed)")
  if "pbrl/total_feedback" in final:
    lines.append(f"labels used: {int(final['pbrl/total_feedback'])} of "
                 f"{config.reward.max_feedback}")
  if "pbrl/reward_accuracy" in final:
    lines.append(f"reward-model accuracy (labelled pairs): "
                 f"{final['pbrl/reward_accuracy']:.3f}")
  if "eval/episode_return" in final:
    returns = first_and_last_returns(workdir)
    end = f"{final['eval/episode_return']:.2f}"
    if returns and returns[0][0] < returns[1][0]:
      (first, start), (last, _) = returns
      end = f"{start:.2f} at step {first} -> {end} at step {last}"
    lines.append(f"true return (deterministic policy, "
                 f"{config.num_eval_episodes} episodes): {end}")
  if "eval/success" in final:
    lines.append(f"success rate: {final['eval/success']:.2f}")
  lines.append(f"run directory: {workdir} (metrics.csv, tb/, checkpoints/)")
  return "\n".join(lines)

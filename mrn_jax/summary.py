"""The end-of-run summary printed by the CLI."""


def format_summary(config, final: dict, workdir: str) -> str:
  """A few lines: labels used, reward-model accuracy, the true return."""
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
    lines.append(f"true return (deterministic policy, "
                 f"{config.num_eval_episodes} episodes): "
                 f"{final['eval/episode_return']:.2f}")
  if "eval/success" in final:
    lines.append(f"success rate: {final['eval/success']:.2f}")
  lines.append(f"run directory: {workdir} (metrics.csv, tb/, checkpoints/)")
  return "\n".join(lines)

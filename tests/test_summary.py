"""The CLI's end-of-run summary: the true return at the start and the end."""

import ml_collections

from mrn_jax import summary


def _config(num_seeds):
  return ml_collections.ConfigDict(dict(
      algo="mrn", task="cartpole_swingup", num_train_steps=2000, seed=3,
      num_seeds=num_seeds, num_eval_episodes=4,
      reward=dict(max_feedback=50)))


def _write(tmp_path, rows):
  header = "step,seed,eval/episode_return,pbrl/reward_accuracy\n"
  (tmp_path / "metrics.csv").write_text(
      header + "".join(",".join(map(str, r)) + "\n" for r in rows))


def test_the_summary_gives_the_first_and_last_evaluations_seed_means(tmp_path):
  # Two seeds; the middle row (step 1000) has no evaluation.
  _write(tmp_path, [(0, 3, 10.0, ""), (0, 4, 20.0, ""), (1000, 3, "", 0.5),
                    (1000, 4, "", 0.6), (2000, 3, 300.0, 0.8),
                    (2000, 4, 500.0, 0.9)])
  final = {"eval/episode_return": 400.0, "pbrl/reward_accuracy": 0.85,
           "pbrl/total_feedback": 50.0}
  text = summary.format_summary(_config(2), final, str(tmp_path))
  lines = text.splitlines()
  assert ("true return (deterministic policy, 4 episodes): 15.00 at step 0 "
          "-> 400.00 at step 2000") in lines
  assert "reward-model accuracy (labelled pairs): 0.850" in lines
  assert "labels used: 50 of 50" in lines
  assert summary.first_and_last_returns(str(tmp_path)) == ((0, 15.0),
                                                           (2000, 400.0))


def test_one_evaluation_or_no_metrics_file_gives_the_final_return_alone(
    tmp_path):
  final = {"eval/episode_return": 7.5}
  assert summary.first_and_last_returns(str(tmp_path)) is None
  assert "episodes): 7.50\n" in summary.format_summary(_config(1), final,
                                                       str(tmp_path))
  _write(tmp_path, [(2000, 3, 7.5, 0.9)])
  assert summary.first_and_last_returns(str(tmp_path)) == ((2000, 7.5),
                                                           (2000, 7.5))
  assert "episodes): 7.50\n" in summary.format_summary(_config(1), final,
                                                       str(tmp_path))

"""experiments/plot.py: the table over seeds, panels, --max_step."""

import json
import os

from experiments import plot


def _run(root, seed, values):
  workdir = os.path.join(root, f"s{seed}")
  os.makedirs(workdir)
  with open(os.path.join(workdir, "config.json"), "w") as f:
    json.dump({"algo": "sac", "task": "point_probe", "seed": seed}, f)
  with open(os.path.join(workdir, "metrics.csv"), "w") as f:
    f.write("step,eval/episode_return,eval/success\n")
    for i, v in enumerate(values):
      f.write(f"{i * 10},{v},{v / 10}\n")
  return workdir


def test_table_and_panels(tmp_path, capsys):
  runs = [_run(str(tmp_path), 0, [0, 2, 4, 100]),
          _run(str(tmp_path), 1, [0, 4, 8, 100])]
  out = str(tmp_path / "curves.png")
  plot.main(runs + ["--metric", "eval/episode_return,eval/success",
                    "--max_step", "20", "--out", out])
  printed = capsys.readouterr().out
  # At step 20 (the last kept): returns 4 and 8, success 0.4 and 0.8.
  assert "| sac | point_probe | 2 | 20 | 6.00 ± 2.00 |" in printed
  assert "| sac | point_probe | 2 | 20 | 0.60 ± 0.20 |" in printed
  assert os.path.getsize(out) > 0

"""mrn-reproduce: the grids, skip/resume, the figures and the table."""

import os

import pytest

from experiments import reproduce
from mrn_jax import checkpoint, config as config_lib

pytestmark = pytest.mark.xdist_group("reproduce")


def test_paper_grid_is_the_papers():
  cells = reproduce.paper_cells()
  main = [c for c in cells if c.figure == "figures_2_3"]
  assert {c.task for c in main} == set(reproduce.DMC + reproduce.METAWORLD)
  assert {"sac", "pebble", "mrn"} <= {c.algo for c in main}
  assert all(c.num_seeds == 10 and c.config_arg == c.task for c in main)
  door = [c for c in main if c.name == "mrn/door-open"][0].config()
  assert door.reward.max_feedback == 1000 and door.num_seeds == 10
  fig4 = [c for c in cells if c.figure == "figure_4"]
  assert sorted({(c.task, c.labels) for c in fig4}) == sorted(
      (t, n) for t in ("door-open", "walker_walk")
      for n in (100, 400, 1000, 2000))
  assert [c for c in fig4 if c.name == "mrn/walker_walk/labels_400"][
      0].config().reward.max_feedback == 400


def test_every_cell_of_every_suite_has_a_valid_config():
  for suite, cells in reproduce.SUITES.items():
    names = [c.name for c in cells()]
    assert len(names) == len(set(names)), suite
    for cell in cells():
      config = cell.config()
      config_lib.validate(config)
      assert config.num_seeds == cell.num_seeds
  cells = reproduce.cpu_cells()
  cpu = {c.name: c.config() for c in cells}
  walker, sac = cpu["mrn/walker_walk"], cpu["sac/cheetah_run"]
  assert walker.sac.hidden_dim == 256 and walker.batch_size == 256
  assert sac.num_seeds == 3 and walker.num_seeds == 5
  assert walker.reward.max_feedback == 100
  # Every SAC-family cell at one SAC update per env step.
  for cell in cells:
    if not config_lib.algorithm(cpu[cell.name]).on_policy:
      assert cpu[cell.name].update_to_data == 1.0, cell.name
  for task in ("walker_walk", "cheetah_run", "button-press"):
    assert {f"{a}/{task}" for a in ("sac", "pebble", "mrn")} <= set(cpu)
  assert {cpu[f"{a}/walker_walk/labels_{n}"].reward.max_feedback
          for a in ("pebble", "mrn") for n in (50, 200)} == {50, 200}
  assert cpu["pebble/button-press"].num_train_steps == 100_000


def test_cpu_methods_comparison_is_like_for_like():
  """walker_walk with 100 labels, 3 seeds, 100k steps for every method; the
  figure also shows the PEBBLE and MRN cells; each spends its budget."""
  cells = reproduce.cpu_cells()
  shown = {c.name: c for c in cells if "walker_methods" in c.figures}
  assert set(shown) == {"sac/walker_walk", "pebble/walker_walk",
                        "mrn/walker_walk", "surf/walker_walk",
                        "rune/walker_walk", "prefppo/walker_walk"}
  for name, cell in shown.items():
    config = cell.config()
    assert config.num_train_steps == 100_000 and cell.num_seeds >= 3, name
    algorithm = config_lib.algorithm(config)
    if algorithm.on_policy or not algorithm.learns_reward:
      continue
    assert config.update_to_data == 1.0, name  # as the SAC cell's
  for name in ("surf/walker_walk", "rune/walker_walk", "prefppo/walker_walk"):
    r = shown[name].config().reward
    assert r.max_feedback == 100 and shown[name].num_seeds == 3
    first = (shown[name].config().num_seed_steps
             + shown[name].config().unsup.num_unsup_steps)
    last = first + (-(-r.max_feedback // r.reward_batch) - 1) * r.num_interact
    assert last < 100_000, name  # the whole budget is spent in the run
  assert config_lib.algorithm(shown["surf/walker_walk"].config()).surf


def test_smoke_suite_trains_reports_and_then_skips(tmp_path, capsys):
  root = str(tmp_path)
  assert reproduce.main(["--suite", "smoke", "--root", root,
                         "--dry_run"]) == 0
  assert capsys.readouterr().out.count(" new") == 2
  reproduce.main(["--suite", "smoke", "--root", root])
  out = capsys.readouterr().out
  assert "2 cells: 0 done, 0 to resume, 2 new" in out
  suite = os.path.join(root, "smoke")
  assert os.path.getsize(os.path.join(suite, "smoke.png")) > 10_000
  table = open(os.path.join(suite, "results.md")).read()
  rows = [line for line in table.splitlines() if "| point_probe |" in line]
  assert len(rows) == 2 and all("| 2 | 400 |" in r for r in rows)
  # A second launch trains nothing and writes the same table.
  reproduce.main(["--suite", "smoke", "--root", root])
  out = capsys.readouterr().out
  assert "2 cells: 2 done, 0 to resume, 0 new" in out
  assert out.count("skipped (done)") == 2
  assert open(os.path.join(suite, "results.md")).read() == table
  # A cell whose last checkpoint is before the end is resumed to the end
  # (the SAC cell: its programs compile fastest).
  mrn = reproduce.smoke_cells()[0]
  workdir = os.path.join(suite, mrn.name)
  ckpt = checkpoint.Checkpointer(os.path.join(workdir, "checkpoints"))
  assert ckpt.steps() == [200, 400]
  ckpt.manager.delete(400)
  assert reproduce.status(mrn, workdir) == "resume"
  reproduce.main(["--suite", "smoke", "--root", root])
  out = capsys.readouterr().out
  assert "2 cells: 1 done, 1 to resume, 0 new" in out
  assert "sac/point_probe: trained (resume" in out
  assert reproduce.status(mrn, workdir) == "done"


@pytest.mark.parametrize("argv, message", [
    (["--suite", "cpu", "--only", "ppo/none", "--dry_run"],
     "error: --only 'ppo/none' matches no cell of the cpu suite"),
    (["--suite", "nope"], "error: argument --suite: invalid choice: 'nope'"),
    (["--suite", "cpu", "--jobs", "0", "--dry_run"],
     "error: --jobs must be >= 1, got 0"),
    ([], "error: the following arguments are required: --suite"),
])
def test_bad_arguments_are_refused(capsys, argv, message):
  """Bad arguments exit with 2 and argparse's usage and one error line."""
  with pytest.raises(SystemExit) as e:
    reproduce.main(argv)
  assert e.value.code == 2
  err = capsys.readouterr().err
  assert err.startswith("usage: ") and message in err.splitlines()[-1], err

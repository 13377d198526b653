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


def test_side_by_side_cells_follow_the_official_harness_protocol():
  """Our half of the comparison uses the official harness's protocol and
  per-task values, cell for cell (benchmarks/official_learning/harness.py)."""
  import importlib.util
  path = os.path.join(os.path.dirname(os.path.dirname(__file__)), "benchmarks",
                      "official_learning", "harness.py")
  spec = importlib.util.spec_from_file_location("official_harness", path)
  harness = importlib.util.module_from_spec(spec)
  spec.loader.exec_module(harness)
  p = harness.PROTOCOL
  cells = reproduce.side_by_side_cells()
  assert [c.name for c in cells[:2]] == ["pebble/walker_walk", "mrn/walker_walk"]
  assert {c.name for c in cells} == {f"{a}/{t}" for a in ("sac", "pebble", "mrn")
                                     for t in ("walker_walk", "button-press")}
  for cell in cells:
    c = cell.config()
    t = harness.TASKS[harness.ALIASES.get(cell.task, cell.task)]
    assert (c.num_envs, c.update_to_data, c.num_seeds) == (1, 1.0, 5), cell.name
    assert c.sac.matmul_dtype == "float32", cell.name  # the official code's
    if cell.algo == "sac":  # plain SAC on both sides
      assert harness.overrides(cell.task.replace("-", "_"), "sac", 1, "d", p
                               ).count("num_unsup_steps=0") == 1
    assert (c.num_train_steps, c.num_seed_steps, c.eval_frequency,
            c.num_eval_episodes) == (p["steps"], p["num_seed_steps"],
                                     p["eval_frequency"],
                                     p["num_eval_episodes"]), cell.name
    assert (c.sac.hidden_dim, c.sac.hidden_depth, c.batch_size) == (
        p["hidden_dim"], p["hidden_depth"], p["batch_size"]), cell.name
    assert c.sac.actor_lr == c.sac.critic_lr == t["lr"], cell.name
    if cell.algo != "sac":
      assert (c.unsup.num_unsup_steps, c.reward.num_interact,
              c.reward.reward_batch, c.reward.max_feedback,
              c.reward.reward_update) == (
                  p["num_unsup_steps"], p["num_interact"], p["reward_batch"],
                  p["max_feedback"], t["reward_update"]), cell.name
      assert c.meta.num_meta_steps == t["num_meta_steps"], cell.name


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


def test_each_preference_cell_is_tested_against_pebble_s():
  """The report's Welch p-value pairs a method's cell with PEBBLE's of the
  same task and labels, and leaves SAC and PEBBLE itself without one."""
  from experiments import stats
  finals = {("walker_walk", 100, "pebble"): [1.0, 2.0, 3.0],
            ("walker_walk", 100, "mrn"): [2.0, 4.0, 5.0],
            ("walker_walk", 50, "mrn"): [9.0, 8.0, 7.0],
            ("walker_walk", 50, "pebble"): [1.0, 1.5, 2.5],
            ("walker_walk", 0, "sac"): [5.0, 6.0],
            ("cheetah_run", 100, "mrn"): [1.0, 2.0]}
  p = reproduce.versus_pebble(finals)
  assert p == {("walker_walk", 100, "mrn"):
               stats.welch([2.0, 4.0, 5.0], [1.0, 2.0, 3.0]).p,
               ("walker_walk", 50, "mrn"):
               stats.welch([9.0, 8.0, 7.0], [1.0, 1.5, 2.5]).p}
  assert p["walker_walk", 50, "mrn"] < 0.01 < p["walker_walk", 100, "mrn"]


def test_one_job_trains_in_the_main_thread(tmp_path, monkeypatch):
  """With --jobs 1 each cell trains in this process's main thread, where
  the trainer installs its SIGINT/SIGTERM handlers (a checkpoint at the
  next chunk boundary); from a worker thread a SIGTERM would kill the run
  with nothing saved."""
  import threading
  threads = []
  monkeypatch.setattr(reproduce, "_run_in_process", lambda cell, workdir:
                      threads.append(threading.current_thread()))
  outcome = reproduce.run(reproduce.smoke_cells(), str(tmp_path), jobs=1,
                          say=lambda message: None)
  assert len(outcome) == 2 and threads == [threading.main_thread()] * 2


def test_a_signal_stops_the_grid_with_the_trainer_s_exit_code(
    tmp_path, monkeypatch, capsys):
  """SIGTERM while a cell trains (--jobs 1): the trainer checkpoints and
  stops; mrn-reproduce says so in one line and exits 143, as mrn-train."""
  import signal
  from mrn_jax import train

  def interrupted(cell, workdir):
    raise train.Interrupted(signal.SIGTERM, 200, workdir + "/checkpoints")

  monkeypatch.setattr(reproduce, "_run_in_process", interrupted)
  code = reproduce.main(["--suite", "smoke", "--root", str(tmp_path)])
  assert code == 143
  err = capsys.readouterr().err.strip().splitlines()
  assert err[-1].startswith("mrn-reproduce: SIGTERM: stopped at step 200, "
                            "checkpoint saved in "), err

"""mrn-reproduce: the grids, skip/resume, the figures and the table."""

import os

import numpy as np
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


ROBUST_TEACHERS = {"oracle": ("oracle", None), "mistake0.1": ("mistake", 0.1),
                   "mistake0.2": ("mistake", 0.2), "noisy": ("noisy", None),
                   "equal": ("equal", None)}


def _robust_grid(cells):
  """{(algo, task, teacher): cell} of the noisy-teacher cells in ``cells``."""
  return {(c.algo, c.task, c.teacher): c for c in cells if c.teacher}


def test_robust_suite_is_the_noisy_teacher_grid(capsys):
  """4 methods × 5 teachers × 2 tasks, 3 seeds, the CPU size at one update
  per env step; each cell's validated config has its teacher and ε; the
  paper suite has the same 40 cells at the paper's size."""
  cells = reproduce.SUITES["robust"]()
  grid = _robust_grid(cells)
  assert len(cells) == len(grid) == 40
  assert set(grid) == {(a, t, teacher) for a in ("pebble", "mrn", "rime", "qpa")
                       for t in ("walker_walk", "button-press")
                       for teacher in ROBUST_TEACHERS}
  for (algo, task, teacher), cell in grid.items():
    assert cell.name == f"robust/{algo}/{task}/{teacher}"
    assert cell.num_seeds == 3 and cell.config_arg == f"{task}_cpu", cell.name
    config = cell.config()
    config_lib.validate(config)
    assert (config.algo, config.task, config.num_seeds) == (algo, task, 3)
    assert config.sac.hidden_dim == 256 and config.update_to_data == 1.0
    name, eps = ROBUST_TEACHERS[teacher]
    assert config.reward.teacher == name, cell.name
    if eps is not None:
      assert config.reward.teacher_eps_mistake == eps, cell.name
  paper = _robust_grid(reproduce.paper_cells())
  assert set(paper) == set(grid)
  for key, cell in paper.items():
    assert cell.name == grid[key].name and cell.num_seeds == 3
    assert cell.config_arg == cell.task  # the paper's size
    config = cell.config()
    config_lib.validate(config)
    assert config.reward.teacher == ROBUST_TEACHERS[cell.teacher][0]
    assert config.reward.teacher_eps_mistake == (
        ROBUST_TEACHERS[cell.teacher][1] or 0.1)
    assert (config.sac.hidden_dim, config.num_envs) == (
        {"walker_walk": 1024, "button-press": 256}[cell.task], 1)
  # --only picks a cell of the grid by its name.
  assert reproduce.main(["--suite", "robust", "--only",
                         "robust/rime/walker_walk/mistake0.2", "--dry_run",
                         "--root", "/nonexistent"]) == 0
  out = capsys.readouterr().out.splitlines()
  assert len(out) == 1 and out[0].startswith(
      "robust/rime/walker_walk/mistake0.2 "), out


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
    (["--suite", "cpu", "--num_seeds", "0", "--dry_run"],
     "error: --num_seeds must be >= 1, got 0"),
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


def _write_finished_cell(root, cell, finals):
  """A run directory as a finished cell leaves it: its config and one
  final evaluation per seed (``finals``) at 100k steps."""
  import json
  workdir = os.path.join(root, cell.name)
  os.makedirs(workdir)
  with open(os.path.join(workdir, "config.json"), "w") as f:
    json.dump({"algo": cell.algo, "task": cell.task, "seed": 0}, f)
  with open(os.path.join(workdir, "metrics.csv"), "w") as f:
    f.write("step,seed,eval/episode_return\n")
    for seed, value in enumerate(finals):
      f.write(f"0,{seed},1.0\n100000,{seed},{value}\n")


def test_robust_p_values_pair_pebble_of_the_same_teacher(tmp_path,
                                                         monkeypatch):
  """In the report, each method of the noisy-teacher grid is tested against
  PEBBLE's cell of the same task and teacher, not of another teacher's: the
  cells here differ only in teacher and PEBBLE's means differ by teacher."""
  from experiments import stats
  cells = [c for c in reproduce.robust_cells() if c.task == "walker_walk"
           and c.teacher in ("oracle", "mistake0.2")]
  finals = {("pebble", "oracle"): [100.0, 110.0, 120.0],
            ("pebble", "mistake0.2"): [10.0, 20.0, 30.0],
            ("mrn", "oracle"): [100.0, 110.0, 120.0],  # = PEBBLE's: p = 1
            ("mrn", "mistake0.2"): [100.0, 110.0, 120.0],
            ("rime", "oracle"): [50.0, 60.0, 80.0],
            ("rime", "mistake0.2"): [15.0, 25.0, 40.0],
            ("qpa", "oracle"): [130.0, 90.0, 110.0],
            ("qpa", "mistake0.2"): [10.0, 20.0, 30.0]}  # = PEBBLE's: p = 1
  for cell in cells:
    _write_finished_cell(tmp_path, cell, finals[cell.algo, cell.teacher])
  monkeypatch.setattr(reproduce, "_plot_figure", lambda *args: None)
  table = reproduce.report(cells, str(tmp_path))
  rows = {}
  for line in table.splitlines()[2:]:
    fields = [f.strip() for f in line.strip("|").split("|")]
    rows[fields[2], fields[3]] = fields  # algo, teacher
  assert set(rows) == {(a, t) for a in ("pebble", "mrn", "rime", "qpa")
                       for t in ("oracle", "mistake (ε 0.2)")}
  teachers = {"oracle": "oracle", "mistake0.2": "mistake (ε 0.2)"}
  for (algo, teacher), values in finals.items():
    fields = rows[algo, teachers[teacher]]
    assert fields[7] == (f"{np.mean(values):.3g} ± "
                         f"{np.std(values):.2g}"), fields
    if algo == "pebble":
      assert fields[8] == "—"
      continue
    p = stats.welch(values, finals["pebble", teacher]).p
    assert fields[8] == f"{p:.2g}", (algo, teacher, fields)
  assert rows["mrn", "oracle"][8] == rows["qpa", "mistake (ε 0.2)"][8] == "1"
  assert float(rows["mrn", "mistake (ε 0.2)"][8]) < 0.01  # vs its PEBBLE
  # The pairing itself: the teacher is part of the condition.
  p = reproduce.versus_pebble({("w", 100, "a", "pebble"): [1.0, 2.0, 3.0],
                               ("w", 100, "b", "pebble"): [7.0, 8.0, 9.5],
                               ("w", 100, "b", "mrn"): [1.0, 2.0, 3.0]})
  assert p == {("w", 100, "b", "mrn"):
               stats.welch([1.0, 2.0, 3.0], [7.0, 8.0, 9.5]).p}


def test_a_labels_sweep_cell_is_tested_against_pebble_of_its_own_sweep(
    tmp_path, monkeypatch):
  """The paper suite's Figures 2-3 cells (the config's 100 labels) and its
  Figure 4 cells at 100 labels are other run directories with the same task,
  label count and teacher: each MRN cell is tested against the PEBBLE cell
  of its own figure, not the other's seeds."""
  from experiments import stats
  cells = [c for c in reproduce.paper_cells() if c.task == "walker_walk"
           and c.algo in ("pebble", "mrn") and c.labels in (0, 100)
           and not c.teacher]
  assert sorted(c.name for c in cells) == [
      "mrn/walker_walk", "mrn/walker_walk/labels_100", "pebble/walker_walk",
      "pebble/walker_walk/labels_100"]
  finals = {"pebble/walker_walk": [100.0, 110.0, 120.0],
            "mrn/walker_walk": [100.0, 110.0, 120.0],  # = its PEBBLE: p = 1
            "pebble/walker_walk/labels_100": [10.0, 20.0, 30.0],
            "mrn/walker_walk/labels_100": [100.0, 105.0, 125.0]}
  for cell in cells:
    _write_finished_cell(tmp_path, cell, finals[cell.name])
  monkeypatch.setattr(reproduce, "_plot_figure", lambda *args: None)
  table = reproduce.report(cells, str(tmp_path))
  p_values = {}
  for line in table.splitlines()[2:]:
    fields = [f.strip() for f in line.strip("|").split("|")]
    p_values.setdefault(fields[2], []).append((fields[0], fields[8]))
  mrn = dict(p_values["mrn"])
  assert mrn["figures_2_3"] == "1", mrn
  expected = stats.welch(finals["mrn/walker_walk/labels_100"],
                         finals["pebble/walker_walk/labels_100"]).p
  assert mrn["figure_4"] == f"{expected:.2g}", mrn


def test_num_seeds_cuts_each_cell_s_seeds_in_this_process_and_a_child(
    tmp_path, monkeypatch):
  """--num_seeds 3 trains the side-by-side cells (5 seeds each) with 3, in
  this process (--jobs 1) and in the child that --jobs 2 starts per cell."""
  trained, commands = [], []
  monkeypatch.setattr(reproduce, "_run_in_process",
                      lambda cell, workdir: trained.append(cell.num_seeds))
  monkeypatch.setattr(reproduce, "report", lambda cells, root: "")

  def child(cmd, **kwargs):
    del kwargs
    commands.append(cmd)
    return reproduce.subprocess.CompletedProcess(cmd, 0)
  monkeypatch.setattr(reproduce.subprocess, "run", child)
  argv = ["--suite", "side_by_side", "--only", "pebble/walker_walk",
          "--num_seeds", "3", "--root", str(tmp_path)]
  assert reproduce.main(argv) == 0
  assert trained == [3]
  assert reproduce.main(argv + ["--jobs", "2"]) == 0
  (cmd,) = commands
  assert reproduce.main(cmd[2:]) == 0  # the child's own arguments
  assert trained == [3, 3]
  assert reproduce.main(argv[:-4] + ["--root", str(tmp_path)]) == 0
  assert trained == [3, 3, 5]  # no cut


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

"""The paper's experiment grid in one command: ``mrn-reproduce --suite S``.

Suites (:data:`SUITES`):

* ``paper``: Figures 2–3, the nine tasks × SAC (true reward), PEBBLE, SURF,
  RUNE, PrefPPO and MRN, 10 seeds each, the paper's configs and label
  budgets (``<algo>.py:<task>``); Figure 4, walker_walk and door-open ×
  PEBBLE/MRN with 100/400/1000/2000 labels, 5 seeds; and the robust
  suite's noisy-teacher grid at the paper's size (``--only robust/``).
* ``cpu``: a reduced grid for a 2-core CPU, at the CPU size
  (``<algo>.py:<task>_cpu``: 256×2 networks, batch 256, 4 envs, 100k steps)
  and one SAC update per env step in every SAC-family cell
  (:data:`CPU_RATIO`): SAC on walker_walk, cheetah_run and button-press with
  3 seeds; PEBBLE and MRN on the same tasks with 5 seeds and 100 labels;
  walker_walk PEBBLE and MRN with 50 and 200 labels (figure
  ``walker_labels``); and the methods on walker_walk (figure
  ``walker_methods``): SURF (its CPU-size session, ``tasks.CPU_SURF``), RUNE
  and PrefPPO with 3 seeds and 100 labels beside the SAC, PEBBLE and MRN
  walker cells.
* ``side_by_side``: our half of the comparison with the official scripts
  (``benchmarks/official_learning``): walker_walk and button-press ×
  PEBBLE, MRN and SAC, 5 seeds, at the CPU size with 1 env, one update per
  env step and 10 evaluation episodes (:data:`SIDE_BY_SIDE`).
* ``robust``: the noisy-teacher grid (:func:`robust_cells`): PEBBLE, MRN,
  RIME and QPA × the B-Pref teachers oracle, mistake with ε = 0.1 and 0.2
  (``reward.teacher_eps_mistake``), noisy and equal × walker_walk and
  button-press, 3 seeds each, at the CPU size with one update per env step
  (:data:`CPU_RATIO`); each method is tested against PEBBLE under the same
  teacher.
* ``smoke``: two probe-task cells of 2 seeds (the tests' size).

Each cell (algo × task × label budget) is one run directory
``<root>/<suite>/<algo>/<task>[/labels_<n>]`` (a cell of the noisy-teacher
grid: ``<root>/<suite>/robust/<algo>/<task>/<teacher>``) whose seeds train
together in one program (``num_seeds``). A cell whose checkpoint is at
``num_train_steps`` is skipped; one with an earlier checkpoint resumes from
it (``mrn_jax.train.train``); so the command can be killed and relaunched.
``--jobs 2`` runs two cells at a time, each in its own process pinned to
one core. At the end (and with ``--report_only``) it writes
``<root>/<suite>/``:

* ``<figure>.png``: per task, mean ± std over seeds of the evaluation
  return (DMC) or success rate (Meta-world) against env steps;
* ``results.md``: the final value of each cell (mean ± std over seeds) and
  the critic's Q-error (``eval/q_mse_normalized``), next to the paper's
  Table 1 where the paper gives one (it gives no final returns there), and
  each preference method's Welch p-value against PEBBLE's cell of the same
  task, labels and teacher.

Examples::

  mrn-reproduce --suite cpu --jobs 2
  mrn-reproduce --suite paper --only mrn/walker_walk --root runs/reproduce
  mrn-reproduce --suite cpu --dry_run
  mrn-reproduce --suite robust --only robust/rime/walker_walk --jobs 2
"""

from __future__ import annotations

import argparse
import concurrent.futures
import dataclasses
import math
import os
import queue
import subprocess
import sys
import time

from experiments import stats

_HERE = os.path.dirname(os.path.abspath(__file__))
CONFIGS = os.path.join(_HERE, "configs")
DMC = ("walker_walk", "cheetah_run", "quadruped_walk")
METAWORLD = ("button-press", "window-open", "door-open", "drawer-open",
             "sweep-into", "hammer")
# The paper's Table 1: Q-function MSE, mean ± std of 10 seeds.
PAPER_Q_MSE = {("walker_walk", "pebble"): "0.12 ± 0.04",
               ("walker_walk", "mrn"): "0.10 ± 0.02",
               ("walker_walk", "sac"): "0.07 ± 0.02",
               ("walker_walk", "surf"): "0.11 ± 0.04",
               ("door-open", "pebble"): "0.42 ± 0.91",
               ("door-open", "mrn"): "0.12 ± 0.12",
               ("door-open", "sac"): "0.03 ± 0.02",
               ("door-open", "surf"): "0.31 ± 0.58"}


@dataclasses.dataclass(frozen=True)
class Cell:
  """One run directory of the grid: an algorithm on a task, all its seeds."""
  figure: str  # the figure it belongs to (its output file's name)
  algo: str  # experiments/configs/<algo>.py
  task: str
  config_arg: str  # the config's ``:<arg>``
  num_seeds: int
  labels: int = 0  # 0: the config's max_feedback
  overrides: tuple = ()  # ((field, value), ...) set on the config
  also_in: tuple = ()  # further figures that show this cell
  # A key of ROBUST_TEACHERS (its overrides are in ``overrides``): the cell
  # is one of the noisy-teacher grid's, named robust/<algo>/<task>/<teacher>.
  # "": the config's teacher (oracle), outside that grid.
  teacher: str = ""

  @property
  def name(self) -> str:
    return (("robust/" if self.teacher else "") + f"{self.algo}/{self.task}"
            + (f"/labels_{self.labels}" if self.labels else "")
            + (f"/{self.teacher}" if self.teacher else ""))

  @property
  def figures(self) -> tuple:
    return (self.figure,) + self.also_in

  def config(self):
    """The cell's validated experiment config."""
    import importlib
    module = importlib.import_module(f"experiments.configs.{self.algo}")
    config = module.get_config(self.config_arg)
    config.num_seeds = self.num_seeds
    config.progress_bar = False
    if self.labels:
      config.reward.max_feedback = self.labels
    for field, value in self.overrides:
      node = config
      *parents, leaf = field.split(".")
      for p in parents:
        node = node[p]
      node[leaf] = value
    return config


def _algos() -> list[str]:
  """SAC, PEBBLE, MRN, and the other baselines whose configs exist."""
  return [a for a in ("sac", "pebble", "surf", "rune", "prefppo", "mrn")
          if os.path.exists(os.path.join(CONFIGS, f"{a}.py"))]


# The noisy-teacher grid's B-Pref teachers: name -> the overrides that set
# it (the mistake teacher's ε explicitly, at 0.1 too).
ROBUST_TEACHERS = {
    "oracle": (("reward.teacher", "oracle"),),
    "mistake0.1": (("reward.teacher", "mistake"),
                   ("reward.teacher_eps_mistake", 0.1)),
    "mistake0.2": (("reward.teacher", "mistake"),
                   ("reward.teacher_eps_mistake", 0.2)),
    "noisy": (("reward.teacher", "noisy"),),
    "equal": (("reward.teacher", "equal"),),
}
ROBUST_METHODS = ("pebble", "mrn", "rime", "qpa")
ROBUST_TASKS = ("walker_walk", "button-press")


def robust_cells(cpu_size: bool = True) -> list[Cell]:
  """The noisy-teacher grid: PEBBLE, MRN, RIME and QPA × the teachers of
  :data:`ROBUST_TEACHERS` × walker_walk and button-press, 3 seeds each;
  at the CPU size (``<task>_cpu``, one update per env step:
  :data:`CPU_RATIO`) or the paper's (``<task>``). One figure per teacher
  (``robust_<teacher>``)."""
  return [Cell(f"robust_{teacher}", algo, task,
               f"{task}_cpu" if cpu_size else task, 3,
               overrides=(CPU_RATIO if cpu_size else ()) + overrides,
               teacher=teacher)
          for teacher, overrides in ROBUST_TEACHERS.items()
          for task in ROBUST_TASKS for algo in ROBUST_METHODS]


def paper_cells() -> list[Cell]:
  cells = [Cell("figures_2_3", algo, task, task, 10)
           for task in DMC + METAWORLD for algo in _algos()]
  cells += [Cell("figure_4", algo, task, task, 5, labels=n)
            for task in ("walker_walk", "door-open")
            for algo in ("pebble", "mrn") for n in (100, 400, 1000, 2000)]
  cells += robust_cells(cpu_size=False)
  return cells


# PrefPPO at the CPU suite's size: one 16 × 125-step rollout per chunk, the
# unsupervised phase ending at 16k steps (the first whole episode of each of
# its 16 envs; PEBBLE's cells: 10k) and 10 labels every 8k steps (PEBBLE's:
# every 5k), so its 100 labels are spent by 88k of the 100k steps.
PREFPPO_CPU = (("num_train_steps", 100_000), ("log_frequency", 2000),
               ("eval_frequency", 10_000), ("checkpoint_frequency", 10_000),
               ("unsup.num_unsup_steps", 16_000),
               ("reward.num_interact", 8000))


# The update-to-data ratio of every SAC-family cell of the cpu suite: the
# paper's one SAC update per env step, so the cells differ only in method.
CPU_RATIO = (("update_to_data", 1.0),)


def cpu_cells() -> list[Cell]:
  """At one update-to-data ratio (:data:`CPU_RATIO`) for every SAC-family
  cell: SAC (true reward, the upper bound, 3 seeds), then PEBBLE vs MRN (5
  seeds, 100 labels) on walker_walk, cheetah_run and button-press; walker_walk
  PEBBLE vs MRN with 50 and 200 labels (figure ``walker_labels``, with the
  100-label cells: Figure 4's shape); then the other methods on walker_walk
  with 100 labels, 3 seeds (figure ``walker_methods``, which also shows the
  walker SAC, PEBBLE and MRN cells)."""
  tasks = ("walker_walk", "cheetah_run", "button-press")
  walker = lambda task, *more: (("walker_methods",) + more
                                if task == "walker_walk" else ())
  cells = [Cell("cpu", "sac", task, f"{task}_cpu", 3, overrides=CPU_RATIO,
                also_in=walker(task))
           for task in tasks]
  cells += [Cell("cpu", algo, task, f"{task}_cpu", 5, overrides=CPU_RATIO,
                 also_in=walker(task, "walker_labels"))
            for task in tasks for algo in ("pebble", "mrn")]
  cells += [Cell("walker_labels", algo, "walker_walk", "walker_walk_cpu", 5,
                 labels=labels, overrides=CPU_RATIO)
            for labels in (50, 200) for algo in ("pebble", "mrn")]
  cells += [Cell("walker_methods", algo, "walker_walk", "walker_walk_cpu", 3,
                 overrides=CPU_RATIO)
            for algo in ("surf", "rune")]
  cells += [Cell("walker_methods", "prefppo", "walker_walk",
                 "walker_walk_cpu", 3, overrides=PREFPPO_CPU)]
  return cells


# The side-by-side protocol with the official scripts
# (benchmarks/official_learning): 1 env, one SAC update per env step, 10
# evaluation episodes every 10k steps, f32 matmuls as theirs on any CPU; the
# rest is the CPU size.
SIDE_BY_SIDE = (("num_envs", 1), ("update_to_data", 1.0),
                ("num_eval_episodes", 10), ("sac.matmul_dtype", "float32"))


def side_by_side_cells() -> list[Cell]:
  """Our half of the comparison with the official code, 5 seeds each, in
  the order a cut budget keeps: walker_walk PEBBLE and MRN, button-press
  PEBBLE and MRN, then SAC (true reward, 1000 seed steps as the official
  script's) on both tasks."""
  cells = [Cell("side_by_side", algo, task, f"{task}_cpu", 5,
                overrides=SIDE_BY_SIDE)
           for task in ("walker_walk", "button-press")
           for algo in ("pebble", "mrn")]
  cells += [Cell("side_by_side", "sac", task, f"{task}_cpu", 5,
                 overrides=SIDE_BY_SIDE + (("num_seed_steps", 1000),))
            for task in ("walker_walk", "button-press")]
  return cells


def smoke_cells() -> list[Cell]:
  short = (("num_train_steps", 400), ("eval_frequency", 200),
           ("checkpoint_frequency", 200))
  return [Cell("smoke", algo, "point_probe", "probe", 2, overrides=short)
          for algo in ("sac", "mrn")]


SUITES = {"paper": paper_cells, "cpu": cpu_cells,
          "side_by_side": side_by_side_cells, "robust": robust_cells,
          "smoke": smoke_cells}


def status(cell: Cell, workdir: str) -> str:
  """``done`` (checkpoint at num_train_steps), ``resume`` (an earlier one)
  or ``new``."""
  directory = os.path.join(workdir, "checkpoints")
  if not os.path.isdir(directory):
    return "new"
  # Finished checkpoints are directories named by their step (orbax writes
  # into a temporary name and renames); read them without starting orbax.
  steps = sorted(int(name) for name in os.listdir(directory)
                 if name.isdigit())
  if not steps:
    return "new"
  return "done" if steps[-1] >= cell.config().num_train_steps else "resume"


def _run_in_process(cell: Cell, workdir: str) -> None:
  from mrn_jax import train
  train.train(cell.config(), workdir)


def _run_subprocess(cell: Cell, suite: str, root: str, workdir: str,
                    core: int | None) -> None:
  """Trains ``cell`` in a child process (``--cell``), pinned to ``core``."""
  cmd = [sys.executable, os.path.abspath(__file__), "--suite", suite,
         "--root", os.path.dirname(root), "--cell", cell.name,
         "--num_seeds", str(cell.num_seeds)]
  if core is not None:  # the child pins itself before JAX starts threads
    cmd += ["--core", str(core)]
  os.makedirs(workdir, exist_ok=True)
  with open(os.path.join(workdir, "reproduce.log"), "a") as log:
    done = subprocess.run(cmd, stdout=log, stderr=subprocess.STDOUT,
                          cwd=os.path.dirname(_HERE))
  if done.returncode != 0:
    raise RuntimeError(f"{cell.name}: its process exited with "
                       f"{done.returncode}; see {workdir}/reproduce.log")


def run(cells: list[Cell], root: str, jobs: int = 1, suite: str = "",
        say=print) -> dict[str, str]:
  """Trains every cell that is not done; returns ``{name: outcome}``."""
  todo, outcome = [], {}
  for cell in cells:
    workdir = os.path.join(root, cell.name)
    state = status(cell, workdir)
    if state == "done":
      outcome[cell.name] = "skipped (done)"
    else:
      todo.append((cell, workdir, state))
  say(f"{len(cells)} cells: {len(cells) - len(todo)} done, "
      f"{sum(s == 'resume' for *_, s in todo)} to resume, "
      f"{sum(s == 'new' for *_, s in todo)} new")

  cores = sorted(os.sched_getaffinity(0))
  free_cores = None
  if jobs > 1 and len(cores) >= jobs:
    free_cores = queue.SimpleQueue()
    for core in cores[:jobs]:
      free_cores.put(core)

  def one(i, cell, workdir, state):
    start = time.perf_counter()
    say(f"[{i + 1}/{len(todo)}] {cell.name} ({cell.num_seeds} seeds, "
        f"{state}) -> {workdir}")
    if jobs == 1:
      _run_in_process(cell, workdir)
    else:  # on a core no other cell holds; returned when the cell ends
      core = free_cores.get() if free_cores else None
      try:
        _run_subprocess(cell, suite, root, workdir, core)
      finally:
        if core is not None:
          free_cores.put(core)
    minutes = (time.perf_counter() - start) / 60
    say(f"[{i + 1}/{len(todo)}] {cell.name} done in {minutes:.1f} min")
    return f"trained ({state}, {minutes:.1f} min)"

  if jobs == 1:  # in this thread, the main one: the trainer's SIGINT and
    # SIGTERM handlers (a checkpoint at the next chunk boundary) need it
    for i, t in enumerate(todo):
      outcome[t[0].name] = one(i, *t)
    return outcome
  with concurrent.futures.ThreadPoolExecutor(max_workers=jobs) as pool:
    futures = {pool.submit(one, i, *t): t[0].name for i, t in enumerate(todo)}
    for future in concurrent.futures.as_completed(futures):
      outcome[futures[future]] = future.result()
  return outcome


def _metric(task: str) -> str:
  return "eval/success" if task in METAWORLD else "eval/episode_return"


def versus_pebble(finals: dict) -> dict:
  """``{(*condition, algo): Welch p}`` of each preference method's final
  values against PEBBLE's under the same condition (the paper's claim is
  MRN against PEBBLE); ``finals`` maps the same keys to the per-seed final
  values. The report's condition is (task, the cell's label sweep, teacher):
  a cell is never tested against PEBBLE under another teacher, or against
  another figure's cells."""
  out = {}
  for (*condition, algo), values in finals.items():
    pebble = finals.get((*condition, "pebble"))
    if algo not in ("pebble", "sac") and pebble is not None:
      out[(*condition, algo)] = stats.welch(values, pebble).p
  return out


def _teacher_text(config) -> str:
  """A preference cell's teacher as the report shows it."""
  r = config.reward
  return (f"{r.teacher} (ε {r.teacher_eps_mistake:g})"
          if r.teacher == "mistake" else r.teacher)


def _condition(cell: Cell) -> tuple:
  """The report's key of a cell, ``(task, labels, teacher, algo)``: paired
  with PEBBLE's cell of the same task, label sweep and teacher. ``labels``
  is the cell's own (0: the config's count, as in Figures 2-3; Figure 4's
  100-label cells are other runs), the teacher the grid's name ("" outside
  it: the config's oracle)."""
  return (cell.task, cell.labels, cell.teacher, cell.algo)


def report(cells: list[Cell], root: str) -> str:
  """Writes the figures and ``results.md`` under ``root``; returns the
  Markdown."""
  from experiments import plot
  lines = ["| figure | task | algo | teacher | labels | seeds | steps | final "
           "(mean ± std) | vs PEBBLE, Welch p | Q-error, normalised "
           "(mean ± std) | paper Q-MSE (Table 1) |",
           "|---|---|---|---|---|---|---|---|---|---|---|"]
  by_figure: dict = {}
  rows, finals = [], {}
  for cell in cells:
    workdir = os.path.join(root, cell.name)
    if not os.path.exists(os.path.join(workdir, "metrics.csv")):
      continue
    label = cell.algo + (f" ({cell.labels} labels)" if cell.labels else "")
    row = {}
    for metric in (_metric(cell.task), "eval/q_mse_normalized"):
      runs = plot.load_runs(workdir, metric)
      groups = plot.summarise(runs, metric)
      if groups:
        steps, table, _ = next(iter(groups.values()))
        row[metric] = (steps, table)
    if _metric(cell.task) not in row:
      continue
    steps, table = row[_metric(cell.task)]
    for figure in cell.figures:
      by_figure.setdefault(figure, {}).setdefault(cell.task, []).append(
          (label, steps, table))
    config = cell.config()
    labels = (cell.labels or config.reward.max_feedback
              if cell.algo != "sac" else 0)
    finals[_condition(cell)] = table[:, -1]
    teacher = _teacher_text(config) if cell.algo != "sac" else "—"
    rows.append((cell, labels, teacher, steps, table,
                 row.get("eval/q_mse_normalized")))
  p_values = versus_pebble(finals)
  for cell, labels, teacher, steps, table, q in rows:
    final = f"{table[:, -1].mean():.3g} ± {table[:, -1].std():.2g}"
    q_text = (f"{q[1][:, -1].mean():.3g} ± {q[1][:, -1].std():.2g}"
              if q is not None else "—")
    p = p_values.get(_condition(cell))
    p_text = "—" if p is None or math.isnan(p) else f"{p:.2g}"
    lines.append(f"| {', '.join(cell.figures)} | {cell.task} | {cell.algo} | "
                 f"{teacher} | "
                 f"{labels or '—'} | {table.shape[0]} | {int(steps[-1])} | "
                 f"{final} | {p_text} | {q_text} | "
                 f"{PAPER_Q_MSE.get((cell.task, cell.algo), '—')} |")
  for figure, tasks in by_figure.items():
    _plot_figure(figure, tasks, os.path.join(root, f"{figure}.png"))
  text = "\n".join(lines) + "\n"
  with open(os.path.join(root, "results.md"), "w") as f:
    f.write(text)
  return text


def _plot_figure(figure: str, tasks: dict, path: str) -> None:
  import matplotlib
  matplotlib.use("Agg")
  import matplotlib.pyplot as plt
  fig, axes = plt.subplots(1, len(tasks), figsize=(4.5 * len(tasks), 3.5),
                           squeeze=False)
  for ax, (task, curves) in zip(axes[0], sorted(tasks.items())):
    for label, steps, table in curves:
      mean, std = table.mean(0), table.std(0)
      ax.plot(steps, mean, label=f"{label} (n={table.shape[0]})")
      ax.fill_between(steps, mean - std, mean + std, alpha=0.2)
    ax.set_title(task)
    ax.set_xlabel("env steps")
    ax.set_ylabel(_metric(task).split("/")[1])
    ax.legend(fontsize=7)
  fig.suptitle(f"{figure}: mean ± std over seeds")
  fig.tight_layout()
  fig.savefig(path, dpi=100)
  plt.close(fig)


def main(argv=None) -> int:
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("--suite", choices=sorted(SUITES), required=True)
  parser.add_argument("--root", default="runs/reproduce",
                      help="runs go to <root>/<suite>/<algo>/<task>/...")
  parser.add_argument("--only", default="",
                      help="comma-separated cell-name prefixes, e.g. "
                      "mrn/walker_walk,sac")
  parser.add_argument("--jobs", type=int, default=1,
                      help="cells at a time (each in a process on one core)")
  parser.add_argument("--num_seeds", type=int, default=None,
                      help="at most this many seeds per cell (a cut budget "
                      "cuts seeds before cells)")
  parser.add_argument("--dry_run", action="store_true",
                      help="list the cells and their status, train nothing")
  parser.add_argument("--report_only", action="store_true",
                      help="write the figures and table from what exists")
  parser.add_argument("--cell", default="", help=argparse.SUPPRESS)
  parser.add_argument("--core", type=int, default=None, help=argparse.SUPPRESS)
  args = parser.parse_args(argv)
  if args.core is not None:
    os.sched_setaffinity(0, {args.core})
  if args.jobs < 1:
    parser.error(f"--jobs must be >= 1, got {args.jobs}")
  if args.num_seeds is not None and args.num_seeds < 1:
    parser.error(f"--num_seeds must be >= 1, got {args.num_seeds}")
  root = os.path.join(args.root, args.suite)
  cells = SUITES[args.suite]()
  if args.only:
    prefixes = args.only.split(",")
    cells = [c for c in cells if c.name.startswith(tuple(prefixes))]
    if not cells:
      parser.error(f"--only {args.only!r} matches no cell of the "
                   f"{args.suite} suite")
  if args.num_seeds:
    cells = [dataclasses.replace(c, num_seeds=min(c.num_seeds, args.num_seeds))
             for c in cells]
  if args.cell:  # one cell, in this process (the child of --jobs > 1)
    cell = {c.name: c for c in cells}[args.cell]
    _run_in_process(cell, os.path.join(root, cell.name))
    return 0
  if args.dry_run:
    for cell in cells:
      print(f"{cell.name:40s} {cell.num_seeds:2d} seeds  "
            f"{status(cell, os.path.join(root, cell.name))}")
    return 0
  os.makedirs(root, exist_ok=True)
  if not args.report_only:
    from mrn_jax import train  # pylint: disable=import-outside-toplevel
    try:
      outcome = run(cells, root, args.jobs, args.suite)
    except train.Interrupted as e:  # the cell's checkpoint is written
      print(f"mrn-reproduce: {e}", file=sys.stderr, flush=True)
      return 128 + e.signum  # 130 SIGINT, 143 SIGTERM
    for name, what in sorted(outcome.items()):
      print(f"  {name}: {what}")
  print(report(cells, root))
  print(f"figures and results.md in {root}")
  return 0


def cli():
  sys.exit(main())


if __name__ == "__main__":
  cli()

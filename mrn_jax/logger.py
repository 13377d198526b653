"""Run-directory logging: resolved config, CSV, TensorBoard, progress bar.

Crash safety: ``config.json`` and every full rewrite of ``metrics.csv`` go to
a temporary file that replaces the old one (``os.replace``), rows are
appended whole; a row cut short by a kill (no final newline) is dropped on
resume, and so is every row after the checkpoint the run resumes from
(TensorBoard hides those events too: ``purge_step``).
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from typing import Mapping, Sequence

import tqdm

# Fields that may change between launches on one workdir: they change neither
# the state nor the rows a run writes (num_train_steps extends a run, unless
# something is sized or scheduled by it: check_workdir's horizon_users).
RESUMABLE_FIELDS = ("num_train_steps", "progress_bar", "checkpoint_frequency",
                    "checkpoints_kept", "watchdog_factor", "watchdog_min_s")


# Fields a config may leave to the machine ('auto'); config.json holds what
# they resolved to. A resume with 'auto' must resolve them alike; a value set
# explicitly is the user's and may differ (check_workdir's auto_fields).
MACHINE_FIELDS = ("sac.matmul_dtype",)


# Columns that measure time, the only ones allowed to differ between a resumed
# and an uninterrupted run.
TIMING_COLUMNS = ("training/steps_per_s", "time/wall_s")


def read_metrics(workdir: str, drop_timing: bool = True) -> list[dict]:
  """The rows of ``metrics.csv`` as raw strings ("" for a missing metric)."""
  with open(os.path.join(workdir, "metrics.csv"), newline="") as f:
    rows = list(csv.DictReader(f))
  if drop_timing:
    rows = [{k: v for k, v in r.items() if k not in TIMING_COLUMNS}
            for r in rows]
  return rows


def seed_mean(per_seed: list[Mapping[str, float]]) -> dict:
  """Each metric's mean over the seeds that have it."""
  keys = sorted({k for m in per_seed for k in m})
  return {k: sum(m[k] for m in per_seed if k in m) /
          sum(k in m for m in per_seed) for k in keys}


class RunDirError(ValueError):
  """The workdir cannot hold this run; the message says why."""


def _atomic_write(path: str, text: str) -> None:
  tmp = f"{path}.tmp-{os.getpid()}"
  with open(tmp, "w", newline="") as f:
    f.write(text)
    f.flush()
    os.fsync(f.fileno())
  os.replace(tmp, path)


def _flatten(d: Mapping, prefix: str = "") -> dict:
  out = {}
  for k, v in d.items():
    if isinstance(v, Mapping):
      out.update(_flatten(v, f"{prefix}{k}."))
    else:
      out[f"{prefix}{k}"] = v
  return out


def check_workdir(workdir: str, config,
                  horizon_users: Sequence[str] = (),
                  auto_fields: Mapping[str, str] | None = None) -> None:
  """Raises :class:`RunDirError` unless ``workdir`` can hold this run.

  Writes nothing that stays: a probe file is created and removed. A workdir
  whose ``config.json`` differs from ``config`` in a field outside
  :data:`RESUMABLE_FIELDS` and :data:`MACHINE_FIELDS` belongs to another
  run.

  Args:
    workdir: the run directory.
    config: the run's config, as given (``'auto'`` unresolved).
    horizon_users: what in the run is sized or scheduled by
      ``num_train_steps`` (``mrn_jax.config.horizon_users``); if any,
      ``num_train_steps`` may not change either: a linear schedule would
      jump, a buffer would change size.
    auto_fields: the fields of :data:`MACHINE_FIELDS` that ``config`` leaves
      to the machine, each with what it resolves to here
      (``mrn_jax.config.auto_fields``); each must equal the stored run's.
  """
  if not workdir:
    raise RunDirError("--workdir is empty")
  if os.path.exists(workdir) and not os.path.isdir(workdir):
    raise RunDirError(f"workdir {workdir} exists and is not a directory")
  try:
    os.makedirs(workdir, exist_ok=True)
    probe = os.path.join(workdir, f".write-test-{os.getpid()}")
    with open(probe, "w") as f:
      f.write("ok")
    os.remove(probe)
  except OSError as e:
    raise RunDirError(f"workdir {workdir} is not writable: "
                      f"{e.strerror or e}") from None
  path = os.path.join(workdir, "config.json")
  if not os.path.exists(path):
    return
  try:
    with open(path) as f:
      saved = _flatten(json.load(f))
  except (OSError, ValueError) as e:
    raise RunDirError(f"{path} is unreadable ({e}); move it away or use a "
                      "new workdir") from None
  ours = _flatten(json.loads(config.to_json_best_effort()))
  for field, here in (auto_fields or {}).items():
    there = saved.get(field, "auto")
    if there not in ("auto", here):
      raise RunDirError(
          f"workdir {workdir} holds a run of {field}={there!r}, and 'auto' "
          f"resolves to {here!r} on this machine; set --config.{field}="
          f"{there} to resume at the run's precision (or --config.{field}="
          f"{here} to change it), or use a new workdir")
  diffs = [f"{k}={ours[k]!r} here, {saved[k]!r} there"
           for k in ours if k in saved and k not in RESUMABLE_FIELDS
           and k not in MACHINE_FIELDS and saved[k] != ours[k]]
  if diffs:
    raise RunDirError(
        f"workdir {workdir} holds a run of another config ("
        + "; ".join(diffs[:4]) + ("; ..." if len(diffs) > 4 else "")
        + "); use a new workdir (only " + ", ".join(RESUMABLE_FIELDS)
        + " may change on resume)")
  steps = "num_train_steps"
  if horizon_users and steps in saved and saved[steps] != ours[steps]:
    raise RunDirError(
        f"workdir {workdir} holds a run of {steps}={saved[steps]!r}, and "
        + "; ".join(horizon_users) + f": {steps}={ours[steps]!r} here would "
        "change it; resume with the same num_train_steps or use a new "
        "workdir")


def _read_rows(path: str, resume_step: int):
  """Header and rows (raw strings) of ``metrics.csv`` up to ``resume_step``."""
  with open(path, newline="") as f:
    text = f.read()
  if text and not text.endswith("\n"):
    text = text[: text.rfind("\n") + 1]  # a row cut short by a kill
  reader = csv.DictReader(io.StringIO(text))
  fields = list(reader.fieldnames or ["step"])
  rows = []
  for row in reader:
    if None in row or any(v is None for v in row.values()):
      continue  # malformed
    try:
      step = int(row["step"])
    except (KeyError, ValueError):
      continue
    if step <= resume_step:
      rows.append(row)
  return fields, rows


class RunLogger:
  """Writes ``metrics.csv`` and TensorBoard events under ``workdir``.

  The CSV header is the union of keys seen so far; when a new key shows up
  the file is rewritten with the wider header, so no column is ever lost.
  A metric missing from a row (not produced by that chunk) is left empty.
  Every row has a ``seed`` column; a run of several seeds (``num_seeds``)
  writes one row per seed and step, and TensorBoard events per seed under
  ``tb/seed_<seed>``.
  """

  def __init__(self, workdir: str, config, total_steps: int,
               progress_bar: bool = True, resume_step: int | None = None,
               seeds: list[int] | None = None):
    os.makedirs(workdir, exist_ok=True)
    self.workdir = workdir
    _atomic_write(os.path.join(workdir, "config.json"),
                  config.to_json_best_effort(indent=2))
    self.csv_path = os.path.join(workdir, "metrics.csv")
    self.seeds = list(seeds) if seeds else [int(config.seed)]
    self.rows: list[dict] = []
    self.fields: list[str] = ["step", "seed"]
    if resume_step is not None and os.path.exists(self.csv_path):
      # Keep the rows up to the checkpoint we resume from; later ones are
      # redone (a crash after the checkpoint loses nothing else).
      self.fields, self.rows = _read_rows(self.csv_path, resume_step)
      self._rewrite()
    from tensorboardX import SummaryWriter  # heavy import, only when logging
    purge = None if resume_step is None else resume_step + 1
    tb_dir = lambda seed: os.path.join(workdir, "tb") if len(
        self.seeds) == 1 else os.path.join(workdir, "tb", f"seed_{seed}")
    self.tb = {seed: SummaryWriter(tb_dir(seed), purge_step=purge)
               for seed in self.seeds}
    self.bar = tqdm.tqdm(total=total_steps, unit="step", dynamic_ncols=True,
                         disable=not progress_bar, mininterval=1.0,
                         initial=resume_step or 0)
    self.last_eval: dict = {}

  def last_rows(self) -> list[dict]:
    """The metrics of the last step written, one dict per seed."""
    if not self.rows:
      return [{} for _ in self.seeds]
    step = str(self.rows[-1]["step"])
    by_seed = {str(r.get("seed", self.seeds[0])): r for r in self.rows
               if str(r["step"]) == step}
    return [{k: float(v) for k, v in by_seed.get(str(seed), {}).items()
             if k not in ("step", "seed") and v != ""}
            for seed in self.seeds]

  def write_seeds(self, step: int, per_seed: list[Mapping[str, float]]):
    """One row per seed (``per_seed`` in the order of ``seeds``)."""
    for seed, metrics in zip(self.seeds, per_seed):
      self.write(step, metrics, seed)
    evals = seed_mean([{k: v for k, v in m.items() if k.startswith("eval/")}
                       for m in per_seed])
    if evals:
      self.last_eval = evals

  def write(self, step: int, metrics: Mapping[str, float],
            seed: int | None = None) -> None:
    seed = self.seeds[0] if seed is None else int(seed)
    row = {"step": int(step), "seed": seed,
           **{k: float(v) for k, v in metrics.items()}}
    for key, value in row.items():
      if key not in ("step", "seed") and math.isfinite(value):
        self.tb[seed].add_scalar(key, value, step)
    new = [k for k in row if k not in self.fields]
    self.fields.extend(new)
    self.rows.append(row)
    if new or len(self.rows) == 1:
      self._rewrite()
    else:
      with open(self.csv_path, "a", newline="") as f:
        csv.DictWriter(f, fieldnames=self.fields).writerow(row)
    if any(k.startswith("eval/") for k in row):
      self.last_eval = {k: v for k, v in row.items() if k.startswith("eval/")}

  def _rewrite(self) -> None:
    out = io.StringIO()
    writer = csv.DictWriter(out, fieldnames=self.fields)
    writer.writeheader()
    writer.writerows(self.rows)
    _atomic_write(self.csv_path, out.getvalue())

  def advance(self, steps: int, steps_per_s: float) -> None:
    postfix = {"sps": f"{steps_per_s:.0f}"}
    if "eval/episode_return" in self.last_eval:
      postfix["return"] = f"{float(self.last_eval['eval/episode_return']):.1f}"
    if "eval/success" in self.last_eval:
      postfix["success"] = f"{float(self.last_eval['eval/success']):.2f}"
    self.bar.set_postfix(postfix, refresh=False)
    self.bar.update(steps)

  def add_video(self, step: int, tag: str, frames, fps: float) -> None:
    """An animated GIF of ``frames`` (N, H, W, 3) uint8 in the first
    seed's TensorBoard events (TensorBoard's Images tab plays it)."""
    from PIL import Image  # matplotlib's dependency
    from tensorboardX.proto.summary_pb2 import Summary
    images = [Image.fromarray(f) for f in frames]
    out = io.BytesIO()
    images[0].save(out, format="GIF", save_all=True,
                   append_images=images[1:], loop=0,
                   duration=max(int(1000 / fps), 20))
    height, width = frames.shape[1:3]
    image = Summary.Image(height=height, width=width, colorspace=3,
                          encoded_image_string=out.getvalue())
    writer = self.tb[self.seeds[0]]
    writer._get_file_writer().add_summary(  # pylint: disable=protected-access
        Summary(value=[Summary.Value(tag=tag, image=image)]), step)

  def flush(self) -> None:
    for writer in self.tb.values():
      writer.flush()

  def close(self) -> None:
    self.bar.close()
    for writer in self.tb.values():
      writer.close()

"""Run-directory logging: resolved config, CSV, TensorBoard, progress bar."""

from __future__ import annotations

import csv
import os
from typing import Mapping

import tqdm


class RunLogger:
  """Writes ``metrics.csv`` and TensorBoard events under ``workdir``.

  The CSV header is the union of keys seen so far; when a new key shows up
  the file is rewritten with the wider header, so no column is ever lost.
  """

  def __init__(self, workdir: str, config, total_steps: int,
               progress_bar: bool = True, resume_step: int | None = None):
    os.makedirs(workdir, exist_ok=True)
    self.workdir = workdir
    with open(os.path.join(workdir, "config.json"), "w") as f:
      f.write(config.to_json_best_effort(indent=2))
    self.csv_path = os.path.join(workdir, "metrics.csv")
    self.rows: list[dict] = []
    self.fields: list[str] = ["step"]
    if resume_step is not None and os.path.exists(self.csv_path):
      # Keep the rows up to the checkpoint we resume from; later ones are
      # redone (a crash after the checkpoint loses nothing else).
      with open(self.csv_path, newline="") as f:
        reader = csv.DictReader(f)
        self.fields = list(reader.fieldnames or ["step"])
        for row in reader:
          if int(row["step"]) <= resume_step:
            self.rows.append({k: (int(v) if k == "step" else float(v))
                              for k, v in row.items() if v != ""})
      self._rewrite()
    from tensorboardX import SummaryWriter  # heavy import, only when logging
    self.tb = SummaryWriter(os.path.join(workdir, "tb"))
    self.bar = tqdm.tqdm(total=total_steps, unit="step", dynamic_ncols=True,
                         disable=not progress_bar, mininterval=1.0,
                         initial=resume_step or 0)
    self.last_eval: dict = {}

  def write(self, step: int, metrics: Mapping[str, float]) -> None:
    row = {"step": int(step), **{k: float(v) for k, v in metrics.items()}}
    for key, value in row.items():
      if key != "step":
        self.tb.add_scalar(key, value, step)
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
    with open(self.csv_path, "w", newline="") as f:
      writer = csv.DictWriter(f, fieldnames=self.fields)
      writer.writeheader()
      writer.writerows(self.rows)

  def advance(self, steps: int, steps_per_s: float) -> None:
    postfix = {"sps": f"{steps_per_s:.0f}"}
    if "eval/episode_return" in self.last_eval:
      postfix["return"] = f"{self.last_eval['eval/episode_return']:.1f}"
    if "eval/success" in self.last_eval:
      postfix["success"] = f"{self.last_eval['eval/success']:.2f}"
    self.bar.set_postfix(postfix, refresh=False)
    self.bar.update(steps)

  def close(self) -> None:
    self.bar.close()
    self.tb.close()

"""The label log: every human label as one JSON line, written as it is given.

A record is ``{"session", "pair", "label", "value", "source", "time"}``.
``label`` is one of ``LABEL_VALUES``; ``value`` is the probability that the
right segment (segment 1) is preferred, or ``None`` for a skip (no label; it
costs no budget). Each ``append`` is flushed and fsynced before it returns, so
a crash loses nothing that was acknowledged; a crash in the middle of a write
leaves at most a torn last line, which loading tolerates and reports.
"""

from __future__ import annotations

import json
import os
import sys
import threading
import time
from typing import Callable

LABEL_VALUES = {"left": 0.0, "right": 1.0, "equal": 0.5, "skip": None}
LOG_NAME = "labels.jsonl"


class DuplicateLabel(ValueError):
  """The log already holds a label for this (session, pair)."""


class LabelLogError(ValueError):
  """A record that is not a valid label, or a damaged line mid-file."""


def log_path(workdir: str) -> str:
  """Where a run directory keeps its label log."""
  return os.path.join(workdir, LOG_NAME)


def pair_video_paths(workdir: str, session: int, pair: int) -> tuple[str, str]:
  """The two MP4s of a query pair in a run directory (segment 0, segment 1).

  The trainer writes its rendered pairs here and ``mrn-label`` serves them:
  ``<workdir>/labelling/session_<session>/pair_<pair>_{0,1}.mp4``.
  """
  folder = os.path.join(workdir, "labelling", f"session_{session}")
  return tuple(os.path.join(folder, f"pair_{pair}_{side}.mp4")
               for side in (0, 1))


def _warn(message: str) -> None:
  print(f"warning: {message}", file=sys.stderr, flush=True)


def _is_index(x) -> bool:
  return isinstance(x, int) and not isinstance(x, bool) and x >= 0


def check_record(record) -> dict:
  """Validates one label record and returns it in canonical form.

  Args:
    record: a parsed JSON object with at least ``session``, ``pair`` and
      ``label``; ``value`` (if given) must match the label.

  Returns:
    The record with ``value``, ``source`` and ``time`` filled in.

  Raises:
    LabelLogError: with the reason the record is not a valid label.
  """
  if not isinstance(record, dict):
    raise LabelLogError(f"not a JSON object: {record!r}")
  for key in ("session", "pair"):
    if not _is_index(record.get(key)):
      raise LabelLogError(f"{key} must be an integer >= 0, got "
                          f"{record.get(key)!r}")
  label = record.get("label")
  if label not in LABEL_VALUES:
    raise LabelLogError(f"label must be one of {', '.join(LABEL_VALUES)}, "
                        f"got {label!r}")
  if "value" in record and record["value"] != LABEL_VALUES[label]:
    raise LabelLogError(f"value {record['value']!r} does not match label "
                        f"{label!r} ({LABEL_VALUES[label]!r})")
  stamp = record.get("time", time.time())
  if not isinstance(stamp, (int, float)) or isinstance(stamp, bool):
    raise LabelLogError(f"time must be a number (seconds), got {stamp!r}")
  return {"session": record["session"], "pair": record["pair"],
          "label": label, "value": LABEL_VALUES[label],
          "source": str(record.get("source", "import")),
          "time": float(stamp)}


def _parse_lines(text: str, name: str) -> list[dict]:
  """Records of a log's text; a torn (unparsable) last line is dropped."""
  lines = text.split("\n")
  complete = text.endswith("\n")
  records = []
  for number, line in enumerate(lines, start=1):
    if not line.strip():
      continue
    try:
      records.append(check_record(json.loads(line)))
    except (json.JSONDecodeError, LabelLogError) as e:
      if number == len(lines) and not complete:
        _warn(f"{name}: ignoring a torn last line (a crash mid-write?): "
              f"{line[:80]!r}")
        continue
      raise LabelLogError(f"{name}:{number}: {e}") from e
  return records


def _key(record: dict) -> tuple[int, int]:
  return record["session"], record["pair"]


class LabelLog:
  """An append-only JSONL file of labels, safe to use from several threads.

  Opening a log whose last line is torn (a crash mid-write) warns and cuts
  that line off, so the next append starts on a fresh line.
  """

  def __init__(self, path: str):
    """Opens (or prepares to create) the log at ``path``."""
    self.path = path
    self._lock = threading.Lock()
    self._repair_torn_tail()
    self._keys = {_key(r) for r in self.load()}

  def _repair_torn_tail(self) -> None:
    if not os.path.exists(self.path):
      return
    with open(self.path, "rb+") as f:
      data = f.read()
      if not data or data.endswith(b"\n"):
        return
      cut = data.rfind(b"\n") + 1
      try:
        check_record(json.loads(data[cut:]))
        f.write(b"\n")  # a whole record whose newline was not written
      except (ValueError, LabelLogError):
        _warn(f"{self.path}: cutting off a torn last line (a crash "
              f"mid-write?): {data[cut:cut + 80]!r}")
        f.truncate(cut)
      f.flush()
      os.fsync(f.fileno())

  def load(self) -> list[dict]:
    """All records in file order (``[]`` if the log does not exist yet)."""
    if not os.path.exists(self.path):
      return []
    with open(self.path, encoding="utf-8") as f:
      return _parse_lines(f.read(), self.path)

  def labels_for(self, session: int) -> dict[int, str]:
    """``{pair: label}`` of one session's records."""
    return {r["pair"]: r["label"] for r in self.load()
            if r["session"] == session}

  def has(self, session: int, pair: int) -> bool:
    """Whether (session, pair) already has a label in the log."""
    with self._lock:
      return (session, pair) in self._keys

  def append(self, session: int, pair: int, label: str,
             source: str = "web") -> dict:
    """Writes one label and fsyncs it before returning.

    Raises:
      DuplicateLabel: (session, pair) is already labelled; nothing written.
      LabelLogError: the label is not one of ``LABEL_VALUES``.
    """
    record = check_record({"session": session, "pair": pair, "label": label,
                           "source": source, "time": time.time()})
    return self._write(record)

  def _write(self, record: dict) -> dict:
    with self._lock:
      if _key(record) in self._keys:
        raise DuplicateLabel(f"session {record['session']} pair "
                             f"{record['pair']} is already labelled")
      folder = os.path.dirname(self.path)
      if folder:
        os.makedirs(folder, exist_ok=True)
      with open(self.path, "a", encoding="utf-8") as f:
        f.write(json.dumps(record) + "\n")
        f.flush()
        os.fsync(f.fileno())
      self._keys.add(_key(record))
    return record

  def export(self, path_out: str) -> int:
    """Writes every record to ``path_out`` (atomically); returns the count."""
    records = self.load()
    tmp = f"{path_out}.tmp"
    with open(tmp, "w", encoding="utf-8") as f:
      f.writelines(json.dumps(r) + "\n" for r in records)
      f.flush()
      os.fsync(f.fileno())
    os.replace(tmp, path_out)
    return len(records)

  def import_labels(self, path_in: str,
                    on_problem: Callable[[str], None] = _warn) -> int:
    """Appends the valid, new records of another label file.

    Args:
      path_in: a JSONL file in this log's format (e.g. from ``export``).
      on_problem: called with a message for each line that is rejected (not
        a valid label, with the reason) or ignored (already labelled).

    Returns:
      How many records were added.
    """
    added = 0
    with open(path_in, encoding="utf-8") as f:
      for number, line in enumerate(f, start=1):
        if not line.strip():
          continue
        where = f"{path_in}:{number}"
        try:
          self._write(check_record(json.loads(line)))
          added += 1
        except DuplicateLabel as e:
          on_problem(f"{where}: ignored, {e}")
        except (json.JSONDecodeError, LabelLogError) as e:
          on_problem(f"{where}: rejected, {e}")
    return added

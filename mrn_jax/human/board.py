"""The open feedback session: which pairs are ready, which are labelled.

Everything the HTTP handler and the trainer share goes through one
``threading.Condition``: a label is checked, written to the log and counted
under it, so two tabs posting the same pair cannot both count, and
``wait_for_labels`` wakes as soon as the last pair is answered.
"""

from __future__ import annotations

import os
import threading
import time

from mrn_jax.human.labels import LABEL_VALUES, DuplicateLabel, LabelLog


class LabelRejected(Exception):
  """A label request the board refuses: an HTTP status and the reason."""

  def __init__(self, status: int, reason: str):
    super().__init__(reason)
    self.status = status
    self.reason = reason


class _Session:
  """One session's pairs: videos by pair, labels by pair."""

  def __init__(self, number: int, num_pairs: int, info: dict,
               labels: dict[int, str]):
    self.number = number
    self.num_pairs = num_pairs
    self.info = dict(info)
    self.videos: dict[int, tuple[str, str]] = {}
    self.labels = {p: l for p, l in labels.items() if p < num_pairs}

  def unlabelled(self) -> list[int]:
    return [p for p in range(self.num_pairs) if p not in self.labels]

  def labels_used(self) -> int:
    """Labels that cost budget (everything but skips)."""
    return sum(l != "skip" for l in self.labels.values())


def _check_index(name: str, x) -> None:
  if not isinstance(x, int) or isinstance(x, bool):
    raise LabelRejected(400, f"{name} must be an integer, got {x!r}")


class LabelBoard:
  """The state of the open session, shared by the server and the trainer."""

  def __init__(self, log: LabelLog):
    self.log = log
    self._cond = threading.Condition()
    self._session: _Session | None = None
    self._curve: tuple[str, int] | None = None
    self._closed = False
    self._failure: str | None = None

  def open_session(self, session: int, num_pairs: int, info: dict) -> None:
    """Starts asking for ``num_pairs`` labels; replaces any earlier session.

    Pairs of this session already in the log (a resumed run) count as given.
    ``info["labels_left"]``, if given, is the budget when the session opens;
    the page shows it minus this session's non-skip labels.
    """
    if num_pairs < 0:
      raise ValueError(f"num_pairs must be >= 0, got {num_pairs}")
    labels = self.log.labels_for(session)
    with self._cond:
      self._session = _Session(session, num_pairs, info, labels)
      self._cond.notify_all()

  def _open(self, session: int) -> _Session:
    s = self._session
    if s is None:
      raise LabelRejected(400, "no session is open")
    if s.number != session:
      raise LabelRejected(400, f"session {session} is not open (the open "
                          f"session is {s.number})")
    return s

  def add_pair(self, session: int, pair: int, video0: str,
               video1: str) -> None:
    """Makes a pair ready to label once both of its videos exist."""
    for path in (video0, video1):
      if not os.path.isfile(path):
        raise FileNotFoundError(f"no video at {path}")
    with self._cond:
      s = self._open_or_raise(session)
      if not 0 <= pair < s.num_pairs:
        raise ValueError(f"pair {pair} is not in session {session} "
                         f"(0..{s.num_pairs - 1})")
      s.videos[pair] = (os.path.abspath(video0), os.path.abspath(video1))
      self._cond.notify_all()

  def _open_or_raise(self, session: int) -> _Session:
    try:
      return self._open(session)
    except LabelRejected as e:
      raise ValueError(e.reason) from None

  def update_info(self, session: int, **info) -> None:
    """Changes what the page shows about an open session."""
    with self._cond:
      self._open_or_raise(session).info.update(info)

  def set_curve(self, png_path: str) -> None:
    """Shows a learning-curve image (a new version each call)."""
    with self._cond:
      version = self._curve[1] + 1 if self._curve else 1
      self._curve = (os.path.abspath(png_path), version)

  def curve_path(self) -> str | None:
    """The learning-curve image, if one was set."""
    with self._cond:
      return self._curve[0] if self._curve else None

  def label(self, session, pair, label, source: str = "web") -> dict:
    """Checks a label, writes it to the log and counts it.

    Raises:
      LabelRejected: 400 (bad value, wrong session), 404 (unknown pair, pair
        not ready), 409 (already labelled; nothing is written).
    """
    _check_index("session", session)
    _check_index("pair", pair)
    if not isinstance(label, str) or label not in LABEL_VALUES:
      raise LabelRejected(400, f"label must be one of "
                          f"{', '.join(LABEL_VALUES)}, got {label!r}")
    with self._cond:
      s = self._open(session)
      if not 0 <= pair < s.num_pairs:
        raise LabelRejected(404, f"session {session} has no pair {pair} "
                            f"(0..{s.num_pairs - 1})")
      if pair in s.labels:
        raise LabelRejected(409, f"pair {pair} of session {session} is "
                            f"already labelled ({s.labels[pair]})")
      if pair not in s.videos:
        raise LabelRejected(404, f"pair {pair} of session {session} is not "
                            f"ready yet (its videos are being rendered)")
      try:
        record = self.log.append(session, pair, label, source)
      except DuplicateLabel as e:
        raise LabelRejected(409, str(e)) from None
      s.labels[pair] = label
      self._cond.notify_all()
      return {**record, **self._counts(s)}

  def _counts(self, s: _Session) -> dict:
    left = s.info.get("labels_left")
    return {"labels_left": None if left is None else left - s.labels_used(),
            "pairs_remaining": len(s.unlabelled())}

  def fail(self, reason: str) -> None:
    """Says on the page that the run stopped (``reason``, one line): no
    pair is asked any more, and ``wait_for_labels`` raises."""
    with self._cond:
      self._failure = reason
      self._cond.notify_all()

  def next_pair(self) -> dict | None:
    """The lowest-numbered ready pair with no label, or ``None``."""
    with self._cond:
      s = self._session
      if s is None or self._failure is not None:
        return None
      for pair in s.unlabelled():
        if pair in s.videos:
          return {"session": s.number, "pair": pair,
                  "videos": [f"/video/{s.number}/{pair}/{side}.mp4"
                             for side in (0, 1)]}
      return None

  def video(self, session: int, pair: int, side: int) -> str | None:
    """The file of one ready pair's video, or ``None``."""
    with self._cond:
      s = self._session
      if s is None or s.number != session or pair not in s.videos:
        return None
      return s.videos[pair][side]

  def state(self) -> dict:
    """What the page shows: session, progress, budget, model accuracy, and
    ``failure``: why the run stopped (:meth:`fail`), or ``None``."""
    with self._cond:
      curve = self._curve[1] if self._curve else None
      s = self._session
      if s is None:
        return {"session": None, "status": "idle", "waiting": False,
                "curve": curve, "info": {}, "failure": self._failure}
      unlabelled = s.unlabelled()
      ready = [p for p in unlabelled if p in s.videos]
      status = ("failed" if self._failure is not None else "labelling"
                if ready else "rendering" if unlabelled else "idle")
      return {"session": s.number, "num_pairs": s.num_pairs,
              "pairs_ready": len(s.videos), "pairs_labelled": len(s.labels),
              "accuracy": s.info.get("accuracy"), "status": status,
              "waiting": bool(unlabelled) and self._failure is None,
              "curve": curve, "info": dict(s.info),
              "failure": self._failure, **self._counts(s)}

  def wait_for_labels(self, session: int, timeout: float | None = None,
                      pairs=None) -> dict[int, float | None]:
    """Blocks until every pair (or every one of ``pairs``) has a label.

    Returns:
      ``{pair: value}``: the probability that segment 1 is preferred, or
      ``None`` for a skip.

    Raises:
      TimeoutError: ``timeout`` seconds passed first.
      RuntimeError: the board was closed, or failed (:meth:`fail`), while
        waiting.
      ValueError: ``session`` is not the open session.
    """
    deadline = None if timeout is None else time.monotonic() + timeout
    with self._cond:
      s = self._open_or_raise(session)
      wanted = list(range(s.num_pairs)) if pairs is None else list(pairs)
      while any(p not in s.labels for p in wanted):
        if self._closed:
          raise RuntimeError("the label server was closed")
        if self._failure is not None:
          raise RuntimeError(self._failure)
        if self._session is not s:
          raise RuntimeError(f"session {session} was replaced")
        left = None if deadline is None else deadline - time.monotonic()
        if left is not None and left <= 0:
          raise TimeoutError(f"session {session}: "
                             f"{sum(p not in s.labels for p in wanted)} "
                             f"pairs still have no label")
        self._cond.wait(0.5 if left is None else min(left, 0.5))
      return {p: LABEL_VALUES[s.labels[p]] for p in wanted}

  def close(self) -> None:
    """Wakes every waiter with a ``RuntimeError``."""
    with self._cond:
      self._closed = True
      self._cond.notify_all()

"""A stall watchdog: dumps every stack and exits when a call runs far too long.

The main thread arms a deadline before each long call (a train chunk, an
evaluation, a feedback session, compiling) and disarms it after. A separate
thread waits for the deadline, so it fires even while the main thread is
blocked inside XLA (where no Python signal handler would run). On firing it
writes ``<workdir>/stall-<step>.txt`` with the Python stacks of all threads
(``faulthandler``) and the native stacks (``gdb -p <pid> -batch -ex "thread
apply all bt"`` in a child process, skipped when gdb is missing), runs the
``on_fire`` callbacks (flushing logs), and ends the process with
:data:`EXIT_CODE`, so a supervisor's relaunch resumes from the last
checkpoint.

Deadline of a call of kind ``k``: ``max(min_s, factor × median)`` of the last
:data:`HISTORY` calls of that kind; ``factor × min_s`` before the first one
completed (and at least :data:`COMPILE_S` for compiling).
"""

from __future__ import annotations

import collections
import contextlib
import faulthandler
import os
import shutil
import statistics
import subprocess
import sys
import threading
import time
from typing import Callable

EXIT_CODE = 75  # EX_TEMPFAIL: relaunching is expected to help
HISTORY = 10
COMPILE_S = 3600.0
GDB_TIMEOUT_S = 120.0


class Watchdog:
  """Per-kind deadlines on the calls made inside :meth:`watch`.

  Args:
    workdir: where ``stall-<step>.txt`` goes.
    factor: deadline as a multiple of the median duration (0 disables).
    min_s: the smallest deadline in seconds (0 disables).
    on_fire: callbacks run (best effort, 10 s each) before the exit.
    exit: ends the process (default :func:`exit_process`).
  """

  def __init__(self, workdir: str, factor: float, min_s: float, *,
               on_fire: list[Callable[[], None]] | None = None,
               exit: Callable[[int], None] | None = None):  # pylint: disable=redefined-builtin
    self.workdir = workdir
    self.factor = float(factor)
    self.min_s = float(min_s)
    self.enabled = self.factor > 0 and self.min_s > 0
    self.on_fire = list(on_fire or [])
    self._exit = exit or (lambda code: exit_process(code))
    self.history: dict[str, collections.deque] = collections.defaultdict(
        lambda: collections.deque(maxlen=HISTORY))
    self._cond = threading.Condition()
    self._armed: tuple | None = None  # (kind, label, step, start, deadline)
    self._stopped = False
    self.fired_path: str | None = None
    self._thread = None
    if self.enabled:
      self._thread = threading.Thread(target=self._loop, name="mrn-watchdog",
                                      daemon=True)
      self._thread.start()

  def deadline(self, kind: str) -> float:
    past = self.history[kind]
    if not past:
      first = self.factor * self.min_s
      return max(first, COMPILE_S) if kind == "compile" else first
    return max(self.min_s, self.factor * statistics.median(past))

  @contextlib.contextmanager
  def watch(self, kind: str, step: int, label: str | None = None):
    """Arms the deadline of ``kind`` for the body; records its duration."""
    if not self.enabled:
      yield
      return
    start = time.monotonic()
    with self._cond:
      self._armed = (kind, label or kind, step, start,
                     start + self.deadline(kind))
      self._cond.notify()
    try:
      yield
    finally:
      with self._cond:
        self._armed = None
        self._cond.notify()
    self.history[kind].append(time.monotonic() - start)

  def stop(self) -> None:
    with self._cond:
      self._stopped = True
      self._cond.notify()
    if self._thread is not None:
      self._thread.join(timeout=5)

  def _loop(self) -> None:
    with self._cond:
      while not self._stopped:
        if self._armed is None:
          self._cond.wait()
          continue
        armed = self._armed
        left = armed[4] - time.monotonic()
        if left > 0:
          self._cond.wait(timeout=left)
          continue
        break
      else:
        return
    self._fire(armed)

  def _fire(self, armed) -> None:
    kind, label, step, start, deadline = armed
    elapsed = time.monotonic() - start
    os.makedirs(self.workdir, exist_ok=True)
    path = os.path.join(self.workdir, f"stall-{step}.txt")
    self.fired_path = path
    head = (f"mrn_jax watchdog: {label} starting at step {step} has run "
            f"{elapsed:.0f} s, past its deadline of {deadline - start:.0f} s "
            f"(max(watchdog_min_s={self.min_s:g}, watchdog_factor="
            f"{self.factor:g} x median of the last {kind} calls "
            f"{_fmt(self.history[kind])})); pid {os.getpid()}\n")
    with open(path, "w") as f:
      f.write(head + "\n== Python stacks (all threads) ==\n")
      f.flush()
      faulthandler.dump_traceback(f, all_threads=True)
      f.write("\n== native stacks (gdb) ==\n")
      f.flush()
    _native_stacks(path)
    for callback in self.on_fire:
      t = threading.Thread(target=_quietly, args=(callback,), daemon=True)
      t.start()
      t.join(timeout=10)
    sys.stderr.write(
        f"error: {head.strip()}\nstacks written to {path}; exiting with "
        f"code {EXIT_CODE} (relaunch to resume from the last checkpoint)\n")
    sys.stderr.flush()
    sys.stdout.flush()
    self._exit(EXIT_CODE)


def exit_process(code: int) -> None:
  """Ends the process now, from any thread (tests replace it)."""
  os._exit(code)


def _fmt(durations) -> str:
  return "[" + ", ".join(f"{d:.1f}" for d in durations) + "] s"


def _quietly(callback) -> None:
  try:
    callback()
  except Exception:  # pylint: disable=broad-except
    pass


def _native_stacks(path: str) -> None:
  """Appends ``gdb``'s backtrace of every thread of this process to ``path``.

  gdb stops the whole process while it attaches, this thread included, so
  nothing here can time it out or read a pipe: a shell child writes gdb's
  output straight to the file, kills gdb after :data:`GDB_TIMEOUT_S` with
  ``timeout`` and sends this process SIGCONT in case gdb died with it
  stopped.
  """
  gdb, timeout = shutil.which("gdb"), shutil.which("timeout")
  if gdb is None or timeout is None:
    with open(path, "a") as f:
      f.write("(gdb not found: native stacks skipped)\n")
    return
  pid = str(os.getpid())
  script = ('"$1" -s KILL "$2" "$3" -p "$4" -batch -nx -ex "set pagination off" '
            '-ex "thread apply all bt" >> "$5" 2>&1 < /dev/null; '
            'kill -CONT "$4" 2>/dev/null; true')
  try:
    subprocess.run(["sh", "-c", script, "sh", timeout, str(int(GDB_TIMEOUT_S)),
                    gdb, pid, path], check=False, stdin=subprocess.DEVNULL,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
  except OSError as e:
    with open(path, "a") as f:
      f.write(f"(gdb failed: {e})\n")

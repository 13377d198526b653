"""Several processes, one run: ``jax.distributed`` and each process's seeds.

``mrn-train --distributed`` calls :func:`jax.distributed.initialize`, JAX's
own multi-controller runtime. With no other flag it reads the coordinator
address, the number of processes and this process's id from the cluster's
environment (Slurm, Open MPI, Cloud TPU); ``--coordinator host:port
--num_processes P --process_id i`` give them by hand (two processes on
127.0.0.1 in the tests).

Process ``i`` of ``P`` then trains its share of the config's ``num_seeds``
seeds (:func:`share`: the seeds split into contiguous, near-equal blocks) as
a run of its own, on its local devices (:mod:`mrn_jax.devices`), in
``<workdir>/process_<i>``. Seeds never exchange anything, so no program
spans processes; the runtime is used for the ids and for the end of the run.

Each process ends by publishing its exit status in the runtime's key-value
store (:func:`finish`) and waiting until every process has published one.
A process whose run is still going polls the store at each chunk boundary
(:func:`failed_peer`): when another process failed (exit 1, 2, 75, 143,
...), it stops there with a checkpoint and a message naming that process,
so no process waits for ever for one that will not come. After every status
is in, the processes shut the runtime down together and process 0 prints
the combined summary.
"""

from __future__ import annotations

import os
import socket
import sys
import time

import jax

STATUS_DIR = "mrn_jax/exit/"  # key-value store: each process's exit status


class HostsError(RuntimeError):
  """The processes could not join (bad ids, coordinator unreachable)."""


def _address(coordinator: str) -> tuple[str, int]:
  host, _, port = coordinator.rpartition(":")
  if not host or not port.isdigit() or not 0 < int(port) < 65536:
    raise HostsError(f"--coordinator={coordinator!r} is not host:port")
  return host.strip("[]"), int(port)


def wait_for_coordinator(coordinator: str, timeout_s: float) -> None:
  """Returns once ``coordinator`` (``host:port``) accepts a connection.

  Raises:
    HostsError: it did not within ``timeout_s`` seconds.
  """
  host, port = _address(coordinator)
  deadline = time.monotonic() + timeout_s
  while True:
    try:
      with socket.create_connection((host, port), timeout=1.0):
        return
    except OSError as e:
      if time.monotonic() >= deadline:
        raise HostsError(
            f"cannot reach the coordinator {coordinator} in {timeout_s:g} s "
            f"({e.strerror or e}); start process 0 there, or check "
            "--coordinator") from None
    time.sleep(0.25)


def initialize(coordinator: str = "", num_processes: int = 0,
               process_id: int = -1, timeout_s: float = 300.0
               ) -> tuple[int, int]:
  """Joins the run's processes; returns ``(process_id, num_processes)``.

  Empty/unset arguments are read from the cluster's environment by
  :func:`jax.distributed.initialize`. On CPU, collectives use gloo
  (``jax_cpu_collectives_implementation``).

  Raises:
    HostsError: bad ids, a coordinator not reached within ``timeout_s``
      seconds, or any other failure to join (one line).
  """
  if num_processes < 0 or (num_processes and process_id >= num_processes):
    raise HostsError(f"--process_id={process_id} is not in "
                     f"0..{num_processes - 1} (--num_processes="
                     f"{num_processes})")
  if coordinator:
    _address(coordinator)
    if process_id > 0:  # jax would abort the process, from C++, on timeout
      wait_for_coordinator(coordinator, timeout_s)
  # Only the CPU backend reads this (before the runtime starts).
  jax.config.update("jax_cpu_collectives_implementation", "gloo")
  kwargs = {"initialization_timeout": max(1, int(timeout_s))}
  if coordinator:
    kwargs["coordinator_address"] = coordinator
  if num_processes:
    kwargs["num_processes"] = num_processes
  if process_id >= 0:
    kwargs["process_id"] = process_id
  try:
    jax.distributed.initialize(**kwargs)
  except Exception as e:  # pylint: disable=broad-except
    cause = " ".join(str(e).split())
    raise HostsError(f"jax.distributed.initialize failed "
                     f"({type(e).__name__}: {cause})") from None
  return jax.process_index(), jax.process_count()


def _client():
  from jax._src import distributed  # pylint: disable=g-import-not-at-top
  return distributed.global_state.client


def _statuses() -> dict[int, str]:
  """The exit statuses published so far: ``{process: "<code> <message>"}``."""
  return {int(key.rsplit("/", 1)[-1]): value
          for key, value in _client().key_value_dir_get(STATUS_DIR)}


def _describe(process: int, status: str) -> str:
  code, _, message = status.partition(" ")
  return (f"process {process} of {jax.process_count()} stopped (exit "
          f"{code}: {message})")


def failed_peer() -> str | None:
  """Which other process failed, and how (one line), or ``None``; always
  ``None`` with one process. Cheap: one look-up in the key-value store."""
  if jax.process_count() == 1:
    return None
  me = jax.process_index()
  try:
    statuses = _statuses()
  except Exception as e:  # pylint: disable=broad-except
    return (f"the coordinator (process 0) is gone "
            f"({' '.join(str(e).split())[:200]})")
  for process, status in sorted(statuses.items()):
    if process != me and not status.startswith("0 "):
      return _describe(process, status)
  return None


def finish(code: int, message: str, timeout_s: float | None = None,
           poll_s: float = 0.5) -> str | None:
  """Publishes this process's exit status and waits for everyone's.

  A process that succeeded (``code`` 0) waits until every other process
  has published a status (the others stop at their next chunk boundary
  when one failed: :func:`failed_peer`); a failed one waits at most
  ``timeout_s`` seconds, and if some process still has not answered, prints
  ``error: <message>`` and exits with ``code`` at once (the runtime's
  shutdown would wait for that process). Then the runtime is shut down
  (all of this is a no-op with one process).

  Returns:
    The first other process's failure (one line), or ``None``.
  """
  if jax.process_count() == 1:
    return None
  client, me, count = _client(), jax.process_index(), jax.process_count()
  one_line = " ".join(str(message).split())
  client.key_value_set(f"{STATUS_DIR}{me}", f"{code} {one_line}")
  deadline = None if timeout_s is None else time.monotonic() + timeout_s
  statuses = {}
  while True:
    try:
      statuses = _statuses()
    except Exception:  # pylint: disable=broad-except
      break  # the coordinator is gone: nobody is left to wait for
    if len(statuses) >= count or (deadline and time.monotonic() > deadline):
      break
    time.sleep(poll_s)
  failures = [_describe(p, s) for p, s in sorted(statuses.items())
              if p != me and not s.startswith("0 ")]
  if len(statuses) < count:  # the runtime's shutdown would wait for them
    print(f"error: {one_line}", file=sys.stderr, flush=True)
    sys.stdout.flush()
    os._exit(code)  # pylint: disable=protected-access
  jax.distributed.shutdown()
  return failures[0] if failures else None


def share(num_seeds: int, process_id: int, num_processes: int
          ) -> tuple[int, int]:
  """``(first, count)``: the offset and number of this process's seeds.

  Raises:
    ValueError: fewer seeds than processes.
  """
  if num_seeds < num_processes:
    raise ValueError(f"num_seeds={num_seeds} is fewer than the "
                     f"{num_processes} processes: each trains at least one")
  base, extra = divmod(num_seeds, num_processes)
  first = process_id * base + min(process_id, extra)
  return first, base + (process_id < extra)


def process_config(config, process_id: int, num_processes: int):
  """A copy of ``config`` for this process's seeds (see :func:`share`)."""
  first, count = share(int(config.get("num_seeds", 1)), process_id,
                       num_processes)
  config = config.copy_and_resolve_references()
  config.seed = config.seed + first
  config.num_seeds = count
  return config


def process_workdir(workdir: str, process_id: int, num_processes: int) -> str:
  """Process ``i``'s run directory: ``workdir`` itself with one process."""
  if num_processes == 1:
    return workdir
  return os.path.join(workdir, f"process_{process_id}")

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
spans processes; the runtime is used for the ids and for one barrier at the
end (:func:`barrier`), after which process 0 prints the combined summary.
"""

from __future__ import annotations

import os

import jax


def initialize(coordinator: str = "", num_processes: int = 0,
               process_id: int = -1) -> tuple[int, int]:
  """Joins the run's processes; returns ``(process_id, num_processes)``.

  Empty/unset arguments are read from the cluster's environment by
  :func:`jax.distributed.initialize`. On CPU, the barrier's collective uses
  gloo (``jax_cpu_collectives_implementation``).
  """
  # Only the CPU backend reads this (before the runtime starts).
  jax.config.update("jax_cpu_collectives_implementation", "gloo")
  kwargs = {}
  if coordinator:
    kwargs["coordinator_address"] = coordinator
  if num_processes:
    kwargs["num_processes"] = num_processes
  if process_id >= 0:
    kwargs["process_id"] = process_id
  jax.distributed.initialize(**kwargs)
  return jax.process_index(), jax.process_count()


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


def barrier(name: str) -> None:
  """Waits for every process (a no-op with one)."""
  if jax.process_count() > 1:
    from jax.experimental import multihost_utils
    multihost_utils.sync_global_devices(name)

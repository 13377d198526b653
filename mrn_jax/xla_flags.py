"""An XLA CPU setting that the entry points apply before JAX runs anything.

On the 2-core machine, ``benchmarks/run.py``'s train part twice hung forever
at 0% CPU: every XLA thread idle, the main thread waiting on a result. The
first time, two Eigen-pool workers sat inside ``jax::ParallelBatchMap``
(batched LAPACK, i.e. MJX's Newton solve); the second time, with this flag
set, inside PEBBLE's first feedback session. A similar Eigen-pool wedge is
reported for other vmapped CPU graphs and cured by
``--xla_cpu_multi_thread_eigen=false``. Here the flag alone did not prevent
the second hang. No hang was seen in any run with
``XLA_FLAGS="--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"``:
ten training runs of 100k steps and that benchmark.
``mrn-train``, ``benchmarks/run.py`` and the tests add the flag unless
``XLA_FLAGS`` already chooses the option; single-threaded ops are also the
fastest on small CPUs. Library imports never touch it.
"""

from __future__ import annotations

import os

FLAG = "--xla_cpu_multi_thread_eigen=false"


def use_single_threaded_eigen() -> bool:
  """Adds :data:`FLAG` to ``XLA_FLAGS`` unless the option is already set.

  Call before the first JAX computation (XLA reads the variable when it
  creates the CPU backend). The option only affects the CPU backend.

  Returns:
    Whether the flag was added.
  """
  flags = os.environ.get("XLA_FLAGS", "")
  if "xla_cpu_multi_thread_eigen" in flags:
    return False
  os.environ["XLA_FLAGS"] = f"{flags} {FLAG}".strip()
  return True

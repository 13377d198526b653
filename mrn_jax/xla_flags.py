"""An XLA CPU setting that the entry points apply before JAX runs anything.

XLA's CPU runtime can deadlock when a batched LAPACK call (MJX's Newton
solver on CPU) runs inside its multi-threaded Eigen pool: every thread waits
on work queued behind itself, and the process sleeps forever at 0% CPU. This
was seen here in ``benchmarks/run.py`` on the 2-core machine, and the same
wedge is reported for other vmapped CPU graphs; ``--xla_cpu_multi_thread_eigen
=false`` removes it. Training runs single-threaded ops fastest on small CPUs
anyway, so ``mrn-train``, ``benchmarks/run.py`` and the tests set it unless
``XLA_FLAGS`` already chooses the option. Library imports never touch it.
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

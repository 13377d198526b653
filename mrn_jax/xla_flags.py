"""No longer used: the project leaves XLA's CPU flags at their defaults.

The hang this once worked around (0% CPU, two XLA pool threads waiting in
``jax::ParallelBatchMap``) is jaxlib 0.10.2's batched LAPACK kernels fanning
their batch out into the XLA intra-op pool they run on and blocking until it
finishes: with as many such calls in flight as the pool has threads, nothing
runs the chunks. Upstream disabled that fan-out after 0.10.2 (jax commit
859992407d, issue #36927). The project's fix is to keep batched LAPACK out of
its programs (:mod:`mrn_jax.rl.orthogonal`, checked by
:mod:`mrn_jax.lapack_check` and ``tests/test_lapack.py``;
``benchmarks/lapack_deadlock.py`` reproduces the hang).

``--xla_cpu_multi_thread_eigen=false`` does not prevent it (the pool keeps its
size), and on the 2-core machine it changed neither a 1024² f32 matmul (8.0 vs
7.7 ms, CPU/wall 1.96 vs 1.95 with idle cores) nor a SAC update at 256×2,
batch 256 (4.7-8.0 ms either way, spread set by other jobs on the cores).
``intra_op_parallelism_threads=1``, which an earlier version recommended, is
not an XLA flag: after a ``--`` flag XLA ignores the word; alone in
``XLA_FLAGS`` it aborts the process (XLA takes it for a flag-file name).

:func:`use_single_threaded_eigen` remains only for ``tests/test_configs.py``;
nothing calls it.
"""

from __future__ import annotations

import os

FLAG = "--xla_cpu_multi_thread_eigen=false"


def use_single_threaded_eigen() -> bool:
  """Adds :data:`FLAG` to ``XLA_FLAGS`` unless the option is already set.

  Returns:
    Whether the flag was added.
  """
  flags = os.environ.get("XLA_FLAGS", "")
  if "xla_cpu_multi_thread_eigen" in flags:
    return False
  os.environ["XLA_FLAGS"] = f"{flags} {FLAG}".strip()
  return True

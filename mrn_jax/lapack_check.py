"""Finds LAPACK calls in a lowered program that can deadlock jaxlib 0.10.2.

In jaxlib 0.10.2 every batched LAPACK FFI kernel (``lapack_sgeqrf_ffi``,
``..._potrf_ffi``, ``..._trsm_ffi``, ...) asks
``GetLapackBatchChunkSize(batch, cost_per_matrix, num_threads)``
(``jaxlib/cpu/lapack_kernels.cc``) how to split its batch. With more than one
thread and ``batch * cost >= 2e5`` FLOP the chunk is
``max(ceil(batch / threads), ceil(2e5 / cost))``; when that is smaller than
the batch, the kernel schedules the chunks into XLA's intra-op pool, the very
pool it runs on, and blocks until they finish. When as many such calls run at
once as the pool has threads (XLA runs independent thunks concurrently), no
thread is left to run the chunks and the program hangs at 0% CPU. Upstream
stopped parallelizing these kernels in open-source builds (jax commit
859992407d, issue #36927), after 0.10.2.

:func:`fanout_calls` reads the StableHLO text of
``jax.jit(f).lower(*args).as_text()`` (lowering compiles nothing, so this is
cheap) and reports every LAPACK call whose batch would be split. Batch and
cost follow ``lapack_kernels.cc`` for the kernels listed in ``_COSTS``; any
other ``lapack_*`` call counts as a risk whenever its batch exceeds 1.
"""

from __future__ import annotations

import dataclasses
import math
import re
from typing import Callable

MIN_WORK_PER_TASK = 200_000  # kMinWorkPerTask in lapack_kernels.cc

_CALL = re.compile(r"stablehlo\.custom_call @(lapack_[A-Za-z0-9_]+)\(")
_TENSOR = re.compile(r"tensor<([^>]*)>")


@dataclasses.dataclass(frozen=True)
class LapackCall:
  """One LAPACK custom call found in lowered text.

  Attributes:
    target: the custom-call target, e.g. ``lapack_sgeqrf_ffi``.
    operands: operand shapes (batch dims first, matrix dims last).
    batch: number of matrices (product of all but the last two dims of the
      operand the kernel splits).
    cost: the kernel's FLOP estimate per matrix, or ``None`` if unknown.
    fans_out: whether jaxlib 0.10.2 would split the batch across threads.
    line: the StableHLO line (truncated).
  """

  target: str
  operands: tuple[tuple[int, ...], ...]
  batch: int
  cost: int | None
  fans_out: bool
  line: str


def _dims(tensor: str) -> tuple[int, ...]:
  parts = tensor.split("x")[:-1]  # the last part is the element type
  return tuple(int(p) if p.isdigit() else -1 for p in parts)


def _split(shape):
  if len(shape) < 2:
    return 1, 1, shape[-1] if shape else 1
  return math.prod(shape[:-2]), shape[-2], shape[-1]


def _cost_geqrf(ops, attrs):  # QrFactorization, PivotingQrFactorization
  _, m, n = _split(ops[0])
  k = min(m, n)
  return 0, 2 * m * n * k - (2 * k * k * k) // 3, True


def _cost_orgqr(ops, attrs):  # OrthogonalQr
  _, m, n = _split(ops[0])
  k = ops[1][-1]
  return 0, 4 * m * n * k - 2 * k * k * (m + n) + (4 * k * k * k) // 3, True


def _cost_ormqr(ops, attrs):  # OrthogonalQrMultiply: splits c (operand 2)
  _, m, n = _split(ops[2])
  k = ops[1][-1]
  left = "left = false" not in attrs
  return 2, 4 * k * m * n - 2 * k * k * (n if left else m), True


def _cost_potrf(ops, attrs):  # CholeskyFactorization
  _, m, _ = _split(ops[0])
  return 0, (m * m * m) // 3, True


def _cost_trsm(ops, attrs):  # TriMatrixEquationSolver: splits y (operand 1)
  _, m, n = _split(ops[1])
  right = "side = 82" in attrs  # 'R'; 'L' is 76
  return 1, m * n * (n if right else m), True


def _cost_getrf(ops, attrs):  # LuDecomposition
  _, m, n = _split(ops[0])
  return 0, m * n * min(m, n), True


def _cost_gesdd(ops, attrs):  # SvdKernel: no complex factor
  _, m, n = _split(ops[0])
  return 0, 10 * m * n * min(m, n), False


def _cost_gesvd(ops, attrs):  # SvdQRKernel
  _, m, n = _split(ops[0])
  return 0, 10 * m * n * min(m, n), True


def _cube(factor_num, factor_den=1, complex_factor=True):
  def cost(ops, attrs):
    n = ops[0][-1]
    return 0, (factor_num * n * n * n) // factor_den, complex_factor
  return cost


def _cost_gtsv(ops, attrs):  # TridiagonalSolver: splits b (operand 3)
  _, m, n = _split(ops[3])
  return 3, m * n * 5, True


def _cost_geev(ops, attrs, complex_dtype):
  n = ops[0][-1]
  return 0, (n * n * n) if complex_dtype else 10 * n * n * n, False


# Kernel name without the dtype letter -> (operand split, cost, ×3 if complex).
_COSTS: dict[str, Callable] = {
    "geqrf": _cost_geqrf,
    "geqp3": _cost_geqrf,
    "orgqr": _cost_orgqr,
    "ungqr": _cost_orgqr,
    "ormqr": _cost_ormqr,
    "unmqr": _cost_ormqr,
    "potrf": _cost_potrf,
    "trsm": _cost_trsm,
    "getrf": _cost_getrf,
    "gesdd": _cost_gesdd,
    "gesvd": _cost_gesvd,
    "syevd": _cube(5, complex_factor=False),
    "heevd": _cube(4),
    "gees": _cube(5),
    "gehrd": _cube(2),
    "sytrd": _cube(4, 3),
    "hetrd": _cube(4, 3),
    "gtsv": _cost_gtsv,
}


def chunk_size(batch: int, cost: int, num_threads: int) -> int:
  """``GetLapackBatchChunkSize`` of jaxlib 0.10.2."""
  if num_threads <= 1 or batch * cost < MIN_WORK_PER_TASK:
    return batch
  even = -(-batch // num_threads)
  min_work = -(-MIN_WORK_PER_TASK // max(cost, 1))
  return max(even, min_work)


def max_unsplit_batch(cost: int) -> int:
  """The largest batch of matrices of ``cost`` FLOP each that jaxlib 0.10.2
  never splits, whatever the thread count (``ceil(2e5 / cost)``)."""
  return max(1, -(-MIN_WORK_PER_TASK // max(cost, 1)))


def cholesky_cost(n: int) -> int:
  """``CholeskyFactorization``'s cost estimate for an n×n matrix."""
  return n * n * n // 3


def _operand_types(line: str) -> list[str]:
  # The op's type signature ends the line: `... : (tensor<...>, ...) -> ...`.
  sig = line.rfind(" : (")
  if sig < 0:
    return []
  end = line.find(") -> ", sig)
  return _TENSOR.findall(line[sig:end if end > 0 else None])


def lapack_calls(lowered_text: str, num_threads: int = 2) -> list[LapackCall]:
  """Every LAPACK custom call in StableHLO text, with batch and cost.

  Args:
    lowered_text: ``jax.jit(f).lower(*args).as_text()``.
    num_threads: size of XLA's intra-op pool (the number of usable cores).

  Returns:
    One :class:`LapackCall` per call site, in text order.
  """
  calls = []
  for line in lowered_text.splitlines():
    match = _CALL.search(line)
    if not match:
      continue
    target = match.group(1)
    ops = [_dims(t) for t in _operand_types(line)]
    name = re.sub(r"^lapack_|_ffi$", "", target)
    kernel, letter = name[1:], name[:1]
    is_complex = letter in ("c", "z")
    cost = None
    split = 0
    try:
      if kernel == "geev":
        split, cost, _ = _cost_geev(ops, line, is_complex)
      elif kernel in _COSTS:
        split, cost, triple = _COSTS[kernel](ops, line)
        if triple and is_complex:
          cost *= 3
    except (IndexError, ValueError):
      cost = None
    batch = _split(ops[split])[0] if len(ops) > split else 1
    if any(d < 0 for op in ops for d in op):  # dynamic shape: assume the worst
      batch, cost = max(batch, 2), None
    if cost is None:
      fans_out = batch > 1
    else:
      fans_out = chunk_size(batch, cost, num_threads) < batch
    calls.append(LapackCall(target, tuple(map(tuple, ops)), batch, cost,
                            fans_out, line.strip()[:200]))
  return calls


def fanout_calls(lowered_text: str, num_threads: int = 2) -> list[str]:
  """LAPACK calls in ``lowered_text`` that jaxlib 0.10.2 would fan out.

  Args:
    lowered_text: ``jax.jit(f).lower(*args).as_text()``.
    num_threads: size of XLA's intra-op pool (2 on the project's CPU box).

  Returns:
    ``"target operands batch=B cost=C"`` for each risky call; empty if none.
  """
  return [f"{c.target} {list(c.operands)} batch={c.batch} cost={c.cost}"
          for c in lapack_calls(lowered_text, num_threads) if c.fans_out]

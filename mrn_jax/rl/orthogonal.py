"""An orthogonal weight initializer that calls no LAPACK kernel.

``flax.linen.initializers.orthogonal`` draws a standard-normal matrix and takes
its QR factorization with ``jnp.linalg.qr``, which on CPU is LAPACK's
``geqrf``/``orgqr``. Under ``nn.vmap`` (the critic's Q heads) that is a
*batched* LAPACK call, and jaxlib 0.10.2's batched LAPACK kernels can deadlock
XLA's CPU thread pool (see :mod:`mrn_jax.lapack_check`). This module computes
the same matrix with a blocked Householder QR written in ``jnp``: a
``lax.fori_loop`` over column panels, masks instead of shrinking slices, and
matrix products for the block reflectors (compact WY form, as LAPACK's
``geqrf``/``orgqr`` do). The QR of a full-rank matrix with a positive diagonal
of R is unique, so with the same key and shape the result equals flax's up to
rounding.
"""

from __future__ import annotations

import functools
import math
from typing import Any, Sequence

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

_HIGHEST = lax.Precision.HIGHEST  # no TF32/bf16 passes on GPUs


def _mm(a, b):
  return jnp.matmul(a, b, precision=_HIGHEST)


def _panel(panel, j0: jax.Array, num_cols: int):
  """Householder-factors one ``(M, b)`` column panel that starts at ``j0``.

  Args:
    panel: ``(M, b)`` columns ``j0 .. j0 + b - 1`` of the partly reduced matrix.
    j0: index of the panel's first column (and pivot row).
    num_cols: the matrix's true column count; padded columns beyond it get
      the identity reflector.

  Returns:
    ``(v, t, beta)``: the reflectors' vectors ``v`` ``(M, b)`` (unit pivot,
    zero above it), the upper-triangular ``t`` ``(b, b)`` with
    ``H_1 ... H_b = I - v t vᵀ``, and the diagonal of R ``beta`` ``(b,)``.
  """
  m, b = panel.shape
  rows = jnp.arange(m)
  cols = jnp.arange(b)

  def reflect(i, carry):
    panel, v_all, tau_all, beta_all = carry
    j = j0 + i
    x = jnp.where(rows >= j, lax.dynamic_index_in_dim(panel, i, 1, False), 0)
    alpha = lax.dynamic_index_in_dim(x, j, 0, False)
    norm = jnp.sqrt(jnp.sum(x * x))
    active = (norm > 0) & (j < num_cols)
    beta = jnp.where(active, -jnp.where(alpha >= 0, 1.0, -1.0) * norm, alpha)
    denom = jnp.where(active, alpha - beta, 1.0)
    tau = jnp.where(active, (beta - alpha) / jnp.where(active, beta, 1.0), 0.0)
    v = jnp.where(rows == j, 1.0, jnp.where(active, x / denom, 0.0))
    panel = panel - tau * jnp.outer(v, _mm(v, panel))
    return (panel, v_all.at[:, i].set(v), tau_all.at[i].set(tau),
            beta_all.at[i].set(beta))

  zeros = jnp.zeros((b,), panel.dtype)
  _, v, tau, beta = lax.fori_loop(
      0, b, reflect, (panel, jnp.zeros_like(panel), zeros, zeros))

  # LAPACK's larft (forward, columnwise): T[:i, i] = -tau_i T[:i, :i] V[:, :i]ᵀ v_i.
  gram = _mm(v.T, v)

  def t_column(i, t):
    g = jnp.where(cols < i, gram[:, i], 0)
    col = jnp.where(cols < i, -tau[i] * _mm(t, g), 0) + jnp.where(
        cols == i, tau[i], 0)
    return t.at[:, i].set(col)

  t = lax.fori_loop(0, b, t_column, jnp.zeros((b, b), panel.dtype))
  return v, t, beta


def householder_q(a: jax.Array, block_size: int = 64) -> jax.Array:
  """Q of the thin QR ``a = Q R`` with ``diag(R) > 0``, without LAPACK.

  Args:
    a: ``(M, K)`` matrix with ``M >= K``, floating point.
    block_size: columns per Householder panel.

  Returns:
    ``(M, K)`` matrix with orthonormal columns, signs fixed so that the
    diagonal of R is non-negative (as ``jax.random.orthogonal`` does).
  """
  m, k = a.shape
  if m < k:
    raise ValueError(f"householder_q needs rows >= cols, got {a.shape}")
  b = min(block_size, k)
  num_blocks = -(-k // b)
  a = jnp.pad(a, ((0, 0), (0, num_blocks * b - k)))

  def factor_block(blk, carry):
    a, v_all, t_all, beta_all = carry
    j0 = blk * b
    panel = lax.dynamic_slice_in_dim(a, j0, b, axis=1)
    v, t, beta = _panel(panel, j0, k)
    # a <- (I - v t vᵀ)ᵀ a. Columns before the panel are untouched (v is zero
    # above row j0, they are zero below it up to rounding that is never read).
    a = a - _mm(v, _mm(t.T, _mm(v.T, a)))
    return (a, v_all.at[blk].set(v), t_all.at[blk].set(t),
            lax.dynamic_update_slice_in_dim(beta_all, beta, j0, 0))

  carry = (a, jnp.zeros((num_blocks, m, b), a.dtype),
           jnp.zeros((num_blocks, b, b), a.dtype),
           jnp.zeros((num_blocks * b,), a.dtype))
  _, v_all, t_all, beta = lax.fori_loop(0, num_blocks, factor_block, carry)

  # Q = Q_1 ... Q_nb I[:, :K], applied from the last block (LAPACK's orgqr).
  def apply_block(i, q):
    blk = num_blocks - 1 - i
    v, t = v_all[blk], t_all[blk]
    return q - _mm(v, _mm(t, _mm(v.T, q)))

  q = lax.fori_loop(0, num_blocks, apply_block, jnp.eye(m, k, dtype=a.dtype))
  return q * jnp.sign(beta[:k])


def orthogonal(scale: float = 1.0, column_axis: int = -1,
               dtype: Any = None):
  """Flax-style orthogonal initializer that uses no LAPACK.

  A drop-in for ``flax.linen.initializers.orthogonal``: same arguments, same
  random draw (``jax.random.normal`` of the ``(max(r, c), min(r, c))``
  matrix), same sign convention, so for the same key and shape the result
  matches to rounding.

  Args:
    scale: multiplies the orthogonal matrix.
    column_axis: the axis that holds the columns that are made orthonormal.
    dtype: default dtype of the weights (float32 unless x64 is enabled).

  Returns:
    An initializer ``init(key, shape, dtype) -> jax.Array``.
  """

  def init(key: jax.Array, shape: Sequence[int], dtype: Any = dtype):
    dtype = jnp.dtype(float) if dtype is None else dtype
    dtype = jax.dtypes.canonicalize_dtype(dtype)
    if len(shape) < 2:
      raise ValueError("orthogonal initializer requires at least a 2D shape")
    if any(d == 0 for d in shape):
      return jnp.zeros(shape, dtype)
    return _orthogonal(key, tuple(shape), dtype, scale, column_axis)

  return init


@functools.partial(jax.jit, static_argnums=(1, 2, 3, 4))
def _orthogonal(key, shape, dtype, scale, column_axis):
  """The initializer's draw. Jitted, so it is traced once per shape: flax's
  ``Module.apply`` evaluates every parameter's initializer again (under
  ``jax.eval_shape``, to check the parameter's shape), and without the jit's
  trace cache each dense layer of every traced program would trace the QR's
  loops again."""
  n_cols = shape[column_axis]
  n_rows = math.prod(shape) // n_cols
  z = jax.random.normal(key, (max(n_rows, n_cols), min(n_rows, n_cols)),
                        dtype)
  work = jnp.promote_types(dtype, jnp.float32)
  q = householder_q(z.astype(work)).astype(dtype)
  if n_rows < n_cols:
    q = q.T
  q = jnp.reshape(q, tuple(np.delete(shape, column_axis)) + (n_cols,))
  q = jnp.moveaxis(q, -1, column_axis)
  return jnp.asarray(scale, dtype) * q

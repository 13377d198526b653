"""SAC networks: a tanh-squashed Gaussian actor and a stack of Q heads.

As in B-Pref's SAC: ReLU MLPs with orthogonal weights and zero biases, the
actor's log-std squashed into ``[log_std_min, log_std_max]`` by a tanh. The
orthogonal init is :func:`mrn_jax.rl.orthogonal.orthogonal` (same values as
flax's, no LAPACK: the critic's init is batched over heads, and batched LAPACK
can deadlock jaxlib 0.10.2's CPU thread pool).
"""

from __future__ import annotations

import functools
from typing import Any, Callable, Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp

from mrn_jax.rl import orthogonal

_ORTHOGONAL = orthogonal.orthogonal()


def low_precision_dot_general(matmul_dtype: Any) -> Callable:
  """A ``dot_general`` for ``nn.Dense`` with ``matmul_dtype`` matmuls that
  accumulate and return float32.

  Forward ``y = x·W`` and the input gradient ``dx = g·Wᵀ`` read ``x``, ``W``
  and the cotangent ``g`` rounded to ``matmul_dtype``; the weight gradient
  ``dW = xᵀ·g`` is float32. Written as a ``custom_vjp`` because JAX's own
  transpose of a bf16 dot with f32 output multiplies the f32 cotangent by
  the weights upcast to f32, so ``dx`` would stay an f32 matmul. Parameters
  and their gradients stay float32.
  """

  @functools.partial(jax.custom_vjp, nondiff_argnums=(2,))
  def dot(x, w, dimension_numbers):
    return jax.lax.dot_general(x.astype(matmul_dtype), w.astype(matmul_dtype),
                               dimension_numbers,
                               preferred_element_type=jnp.float32)

  def forward(x, w, dimension_numbers):
    return dot(x, w, dimension_numbers), (x, w)

  def backward(dimension_numbers, residuals, g):
    x, w = residuals
    dx = jax.lax.dot_general(g.astype(matmul_dtype), w.astype(matmul_dtype),
                             (((g.ndim - 1,), (1,)), ((), ())),
                             preferred_element_type=jnp.float32)
    # The weight gradient contracts the batch (leading) dims of both
    # operands; XLA's CPU backend upcasts that form to f32 anyway (and fails
    # on one it misses: "DotThunk ... BF16 x BF16 = F32"), so it is f32 here.
    batch = tuple(range(x.ndim - 1))
    dw = jax.lax.dot_general(x, g.astype(x.dtype), ((batch, batch), ((), ())),
                             preferred_element_type=jnp.float32)
    return dx.astype(x.dtype), dw.astype(w.dtype)

  dot.defvjp(forward, backward)

  def dot_general(lhs, rhs, dimension_numbers, precision=None,
                  preferred_element_type=None):
    del precision, preferred_element_type  # f32 accumulation and output
    expected = (((lhs.ndim - 1,), (0,)), ((), ()))
    (contract, batch) = dimension_numbers
    if (tuple(map(tuple, contract)), tuple(map(tuple, batch))) != expected:
      raise ValueError(f"expected nn.Dense's dimension numbers {expected}, "
                       f"got {dimension_numbers}")
    return dot(lhs, rhs, expected)

  return dot_general


MATMUL_DTYPES = ("auto", "float32", "bfloat16")


def cpu_has_native_bf16() -> bool:
  """Whether this (Linux x86) CPU has bf16 matmul instructions (AMX-BF16 or
  AVX512-BF16), the ones XLA's CPU dots use for bf16 inputs."""
  try:
    with open("/proc/cpuinfo") as f:
      flags = set(f.read().split())
  except OSError:
    return False
  return bool(flags & {"amx_bf16", "avx512_bf16"})


def matmul_dtype_name(name: str) -> str:
  """``sac.matmul_dtype`` as this machine resolves it: 'float32' or
  'bfloat16'.

  ``'auto'`` is bfloat16 on a CPU backend whose CPU has native bf16 matmuls
  (:func:`cpu_has_native_bf16`), where the SAC update runs about 2× faster
  (``benchmarks/README.md``), and float32 everywhere else (GPUs, and CPUs
  that would emulate bf16).
  """
  if name not in MATMUL_DTYPES:
    raise ValueError(f"unknown matmul dtype {name!r}; valid: "
                     f"{', '.join(MATMUL_DTYPES)}")
  if name == "auto":
    fast = jax.default_backend() == "cpu" and cpu_has_native_bf16()
    name = "bfloat16" if fast else "float32"
  return name


def resolve_matmul_dtype(name: str) -> Any:
  """The matmul input dtype for ``sac.matmul_dtype`` (None means float32;
  ``'auto'``: :func:`matmul_dtype_name`)."""
  return {"float32": None, "bfloat16": jnp.bfloat16}[matmul_dtype_name(name)]


def dense(size: int, kernel_init: Callable, matmul_dtype: Any = None):
  """A float32 dense layer; with ``matmul_dtype`` (e.g. ``jnp.bfloat16``) its
  forward and backward matmuls read inputs in that dtype and accumulate in
  float32 (:func:`low_precision_dot_general`)."""
  if matmul_dtype is None:
    return nn.Dense(size, kernel_init=kernel_init)
  return nn.Dense(size, kernel_init=kernel_init,
                  dot_general=low_precision_dot_general(matmul_dtype))


class MLP(nn.Module):
  """ReLU MLP with orthogonal weights; the last layer is linear."""

  hidden_sizes: Sequence[int]
  output_size: int
  kernel_init: Callable = _ORTHOGONAL
  matmul_dtype: Any = None  # see :func:`dense`

  @nn.compact
  def __call__(self, x):
    for size in self.hidden_sizes:
      x = nn.relu(dense(size, self.kernel_init, self.matmul_dtype)(x))
    return dense(self.output_size, self.kernel_init, self.matmul_dtype)(x)


class Actor(nn.Module):
  """Diagonal Gaussian policy head: returns (mean, log_std) before the tanh."""

  hidden_sizes: Sequence[int]
  action_size: int
  log_std_min: float = -5.0
  log_std_max: float = 2.0
  matmul_dtype: Any = None  # see :func:`dense`

  @nn.compact
  def __call__(self, obs):
    out = MLP(self.hidden_sizes, 2 * self.action_size,
              matmul_dtype=self.matmul_dtype)(obs)
    mean, log_std = jnp.split(out, 2, axis=-1)
    log_std = jnp.tanh(log_std)
    log_std = self.log_std_min + 0.5 * (self.log_std_max - self.log_std_min) * (
        log_std + 1.0)
    return mean, log_std


class Critic(nn.Module):
  """``num_critics`` independent Q heads; returns ``(num_critics, ...)``."""

  hidden_sizes: Sequence[int]
  num_critics: int = 2
  kernel_init: Callable = _ORTHOGONAL
  matmul_dtype: Any = None  # see :func:`dense`

  @nn.compact
  def __call__(self, obs, action):
    heads = nn.vmap(
        MLP, variable_axes={"params": 0}, split_rngs={"params": True},
        in_axes=None, out_axes=0, axis_size=self.num_critics)
    x = jnp.concatenate([obs, action], axis=-1)
    return heads(self.hidden_sizes, 1, self.kernel_init,
                 self.matmul_dtype)(x)[..., 0]


def min_over_heads(q):
  """The smallest Q head, ``q.min(axis=0)``, with its gradient sent to that
  head alone (the lowest index at a tie).

  Not ``jnp.min``: its gradient divides by the number of heads equal to the
  minimum, and inside a large jitted program XLA may compute the heads and
  their minimum in different fusions that round differently, so no head
  equals it, the count is 0 and the gradient 0/0 = NaN (seen in the actor's
  update of a 2-seed MRN run).
  """
  index = jnp.argmin(q, axis=0)
  return jnp.take_along_axis(q, index[None], axis=0)[0]


def sample_tanh_gaussian(key, mean, log_std):
  """Reparameterised sample of tanh(N(mean, std)) and its log-probability.

  Returns:
    ``(action, log_prob)`` with ``log_prob`` summed over action dimensions and
    corrected for the tanh change of variables.
  """
  noise = jax.random.normal(key, mean.shape, mean.dtype)
  pre_tanh = mean + jnp.exp(log_std) * noise
  action = jnp.tanh(pre_tanh)
  log_prob = (-0.5 * noise**2 - log_std - 0.5 * jnp.log(2.0 * jnp.pi)).sum(-1)
  # log(1 - tanh(x)^2) = 2 (log 2 - x - softplus(-2x)), stable for large |x|.
  log_det = 2.0 * (jnp.log(2.0) - pre_tanh - jax.nn.softplus(-2.0 * pre_tanh))
  return action, log_prob - log_det.sum(-1)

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


def dense(size: int, kernel_init: Callable, matmul_dtype: Any = None):
  """A float32 dense layer; with ``matmul_dtype`` (e.g. ``jnp.bfloat16``) its
  matmul reads inputs and weights in that dtype and accumulates and returns
  float32 (the parameters stay float32)."""
  if matmul_dtype is None:
    return nn.Dense(size, kernel_init=kernel_init)
  return nn.Dense(size, kernel_init=kernel_init, dtype=matmul_dtype,
                  dot_general=functools.partial(
                      jax.lax.dot_general, preferred_element_type=jnp.float32))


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

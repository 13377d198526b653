"""PPO networks: a diagonal Gaussian policy, a value network, and the
running observation statistics.

As in stable-baselines3's ``MlpPolicy`` (which B-Pref's PrefPPO uses):
separate policy and value MLPs, tanh activations, orthogonal weights with
gain √2 in the hidden layers, 0.01 on the policy mean and 1 on the value
output, zero biases, and a state-independent learnable log-std (initialised
to ``init_log_std``). The orthogonal init is
:func:`mrn_jax.rl.orthogonal.orthogonal` (no LAPACK, see that module).
Actions are sampled unsquashed and clipped to [−1, 1] only when sent to
the env, so log-probabilities and the entropy are those of a plain Gaussian.
"""

from __future__ import annotations

import math
from typing import Callable, Sequence

import flax
import flax.linen as nn
import jax
import jax.numpy as jnp

from mrn_jax.rl import orthogonal

ACTIVATIONS: dict[str, Callable] = {"tanh": jnp.tanh, "relu": nn.relu}
HIDDEN_GAIN = math.sqrt(2.0)  # orthogonal gain of the hidden layers
POLICY_GAIN = 0.01  # of the policy mean's output layer (near-zero mean at init)
VALUE_GAIN = 1.0  # of the value output layer


class MLP(nn.Module):
  """MLP with orthogonal weights (``HIDDEN_GAIN``, ``output_gain`` last)."""

  hidden_sizes: Sequence[int]
  output_size: int
  output_gain: float
  activation: str = "tanh"

  @nn.compact
  def __call__(self, x):
    act = ACTIVATIONS[self.activation]
    for size in self.hidden_sizes:
      x = act(nn.Dense(size, kernel_init=orthogonal.orthogonal(HIDDEN_GAIN))(x))
    return nn.Dense(self.output_size,
                    kernel_init=orthogonal.orthogonal(self.output_gain))(x)


class GaussianPolicy(nn.Module):
  """Returns ``(mean, log_std)`` of a diagonal Gaussian over actions."""

  hidden_sizes: Sequence[int]
  action_size: int
  activation: str = "tanh"
  init_log_std: float = 0.0

  @nn.compact
  def __call__(self, obs):
    mean = MLP(self.hidden_sizes, self.action_size, POLICY_GAIN,
               self.activation)(obs)
    log_std = self.param("log_std", nn.initializers.constant(
        self.init_log_std), (self.action_size,))
    return mean, jnp.broadcast_to(log_std, mean.shape)


class ValueNetwork(nn.Module):
  """Returns the state value ``V(obs)`` with the batch shape of ``obs``."""

  hidden_sizes: Sequence[int]
  activation: str = "tanh"

  @nn.compact
  def __call__(self, obs):
    return MLP(self.hidden_sizes, 1, VALUE_GAIN, self.activation)(obs)[..., 0]


@flax.struct.dataclass
class RunningStats:
  """Running mean and variance of observations (population variance).

  Attributes:
    count: observations seen so far (float32; 0 at init).
    mean: (obs_size,) their mean (0 at init).
    var: (obs_size,) their variance (1 at init, so normalising before any
      update is the identity).
  """

  count: jax.Array
  mean: jax.Array
  var: jax.Array


def init_stats(obs_size: int) -> RunningStats:
  return RunningStats(count=jnp.zeros(()), mean=jnp.zeros((obs_size,)),
                      var=jnp.ones((obs_size,)))


def update_stats(stats: RunningStats, obs: jax.Array) -> RunningStats:
  """Merges a batch ``obs`` (..., obs_size) into ``stats``.

  Chan et al.'s parallel update: with n = batch size, δ = mean_b − mean,
  N = count + n: mean' = mean + δ·n/N and
  var' = (var·count + var_b·n + δ²·count·n/N) / N.
  """
  obs = obs.reshape((-1, obs.shape[-1]))
  n = jnp.asarray(obs.shape[0], jnp.float32)
  batch_mean, batch_var = obs.mean(0), obs.var(0)
  total = stats.count + n
  delta = batch_mean - stats.mean
  mean = stats.mean + delta * n / total
  m2 = (stats.var * stats.count + batch_var * n
        + delta**2 * stats.count * n / total)
  return RunningStats(count=total, mean=mean, var=m2 / total)


def normalize(stats: RunningStats, obs: jax.Array, clip: float,
              eps: float = 1e-8) -> jax.Array:
  """``clip((obs − mean) / √(var + eps), −clip, clip)`` (SB3's
  ``VecNormalize``)."""
  return jnp.clip((obs - stats.mean) / jnp.sqrt(stats.var + eps), -clip, clip)

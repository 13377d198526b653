"""Reward ensemble: members stacked on a leading parameter axis.

Each member is an MLP on concat(obs, action) with ``depth`` hidden layers of
``hidden_size`` LeakyReLU units, one linear output and a tanh (B-Pref's
``gen_net(..., activation='tanh')``). The parameters are plain arrays
(``{"dense_i": {"w": (M, in, out), "b": (M, out)}}``), so the apply functions
need no module object: the shapes in ``params`` define the network, and
``mean_reward(params, obs, action)`` can be handed to ``meta_update`` as
``reward_apply`` as is.
"""

from __future__ import annotations

from typing import Any

import flax
import jax
import jax.numpy as jnp
import optax

LEAKY_SLOPE = 0.01  # torch.nn.LeakyReLU default, as in B-Pref.


@flax.struct.dataclass
class RewardLearnerState:
  """Reward ensemble parameters and the state of its one Adam.

  Attributes:
    params: ensemble parameters, every leaf with leading axis n_members.
    opt_state: state of the optimizer shared by all members (the supervised
      loss and MRN's outer loss both step it).
    rime: RIME's trust-filter statistics and epoch count
      (:class:`mrn_jax.reward.rime.RimeState`); None for the other rows.
  """

  params: dict
  opt_state: optax.OptState
  rime: Any = None


def init_ensemble(key: jax.Array, obs_size: int, action_size: int, *,
                  n_members: int = 3, hidden_size: int = 256,
                  depth: int = 3) -> dict:
  """Fresh ensemble parameters.

  Each layer is initialised like ``torch.nn.Linear`` (weights and biases
  uniform in ±1/sqrt(fan_in)), which is what B-Pref's reward model uses.

  Args:
    key: PRNG key.
    obs_size, action_size: input sizes; the member input is their concat.
    n_members: ensemble size (3 in the paper).
    hidden_size: units per hidden layer (256).
    depth: number of hidden layers (3).

  Returns:
    ``{"dense_0": {"w": (M, in, hidden), "b": (M, hidden)}, ...,
    "dense_depth": {"w": (M, hidden, 1), "b": (M, 1)}}``.
  """
  sizes = [obs_size + action_size] + [hidden_size] * depth + [1]
  keys = jax.random.split(key, len(sizes) - 1)
  params = {}
  for i, (fan_in, fan_out) in enumerate(zip(sizes[:-1], sizes[1:])):
    w_key, b_key = jax.random.split(keys[i])
    bound = 1.0 / jnp.sqrt(fan_in)
    params[f"dense_{i}"] = {
        "w": jax.random.uniform(w_key, (n_members, fan_in, fan_out),
                                minval=-bound, maxval=bound),
        "b": jax.random.uniform(b_key, (n_members, fan_out),
                                minval=-bound, maxval=bound),
    }
  return params


def ensemble_size(params: dict) -> int:
  """Ensemble size of ``params``."""
  return params["dense_0"]["w"].shape[0]


def member_apply(member_params: dict, obs: jax.Array,
                 action: jax.Array) -> jax.Array:
  """One member's reward in (−1, 1).

  Args:
    member_params: one member's parameters (no leading member axis).
    obs: (..., obs_size).
    action: (..., action_size).

  Returns:
    (...) rewards.
  """
  x = jnp.concatenate([obs, action], axis=-1)
  n_layers = len(member_params)
  for i in range(n_layers):
    layer = member_params[f"dense_{i}"]
    x = x @ layer["w"] + layer["b"]
    if i < n_layers - 1:
      x = jax.nn.leaky_relu(x, LEAKY_SLOPE)
  return jnp.tanh(x[..., 0])


def ensemble_apply(params: dict, obs: jax.Array,
                   action: jax.Array) -> jax.Array:
  """Every member's reward for the same inputs: (..., ·) -> (n_members, ...)."""
  return jax.vmap(member_apply, in_axes=(0, None, None))(params, obs, action)


def mean_reward(params: dict, obs: jax.Array, action: jax.Array) -> jax.Array:
  """The reward RL trains on: the ensemble mean, (..., ·) -> (...).

  This is the ``reward_apply`` of ``meta_update`` (obs (B, d) -> (B,)).
  """
  return jnp.mean(ensemble_apply(params, obs, action), axis=0)


def reward_std(params: dict, obs: jax.Array, action: jax.Array) -> jax.Array:
  """Ensemble standard deviation of r̂ (RUNE's bonus uses it), (...)."""
  return jnp.std(ensemble_apply(params, obs, action), axis=0)


def make_reward_optimizer(learning_rate: float = 3e-4
                          ) -> optax.GradientTransformation:
  """The one Adam over all members (lr 3e-4, betas 0.9/0.999, as B-Pref's)."""
  return optax.adam(learning_rate, b1=0.9, b2=0.999)


def init_reward_learner(key: jax.Array, obs_size: int, action_size: int,
                        optimizer: optax.GradientTransformation, *,
                        n_members: int = 3, hidden_size: int = 256,
                        depth: int = 3) -> RewardLearnerState:
  """Fresh ensemble and optimizer state."""
  params = init_ensemble(key, obs_size, action_size, n_members=n_members,
                         hidden_size=hidden_size, depth=depth)
  return RewardLearnerState(params=params, opt_state=optimizer.init(params))

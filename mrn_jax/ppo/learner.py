"""The PPO learner: networks, the combined loss, and the epochs of
minibatch updates on one rollout, as pure functions.

The loss is stable-baselines3's (B-Pref's PrefPPO): clipped surrogate with
per-minibatch advantage normalisation, plus ``value_coef`` × the value MSE,
minus ``entropy_coef`` × the entropy; one Adam (eps 1e-5) over the policy
and value parameters after clipping the gradient's global norm.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import optax

from mrn_jax import gradients
from mrn_jax.ppo import losses, networks
from mrn_jax.rl import orthogonal

ADAM_EPS = 1e-5  # SB3's Adam epsilon for PPO


@dataclasses.dataclass(frozen=True)
class PPOConfig:
  """Static PPO settings (hashable; closed over by jitted functions)."""

  obs_size: int
  action_size: int
  hidden_sizes: tuple[int, ...] = (256, 256, 256)
  activation: str = "tanh"
  init_log_std: float = 0.0
  lr: float = 3e-4
  max_grad_norm: float = 0.5
  value_coef: float = 0.5
  entropy_coef: float = 0.0
  num_epochs: int = 10
  minibatch_size: int = 64
  normalize_advantages: bool = True


class Batch(NamedTuple):
  """Transitions of one rollout as the update reads them (leading (N,)).

  Attributes:
    obs: normalised observations the actions were taken at.
    action: the sampled (unclipped) actions.
    log_prob: their log-probability under the behaviour policy.
    advantage: GAE advantages.
    target: value targets.
  """

  obs: jax.Array
  action: jax.Array
  log_prob: jax.Array
  advantage: jax.Array
  target: jax.Array


class PPO:
  """Pure PPO functions over ``params = {"policy": ..., "value": ...}``."""

  def __init__(self, config: PPOConfig):
    self.config = config
    self.policy_net = networks.GaussianPolicy(
        config.hidden_sizes, config.action_size, config.activation,
        config.init_log_std)
    self.value_net = networks.ValueNetwork(config.hidden_sizes,
                                           config.activation)
    self.optimizer = optax.chain(
        optax.clip_by_global_norm(config.max_grad_norm),
        optax.adam(config.lr, eps=ADAM_EPS))

  def init(self, key) -> tuple[Any, Any]:
    """Fresh ``(params, opt_state)``."""
    policy_key, value_key = jax.random.split(key)
    obs = jnp.zeros((1, self.config.obs_size))
    params = {"policy": self.policy_net.init(policy_key, obs),
              "value": self.value_net.init(value_key, obs)}
    return params, self.optimizer.init(params)

  def sample_action(self, policy_params, obs, key):
    """``(action, log_prob)``: a Gaussian sample (unclipped)."""
    mean, log_std = self.policy_net.apply(policy_params, obs)
    action = mean + jnp.exp(log_std) * jax.random.normal(key, mean.shape)
    return action, losses.gaussian_log_prob(mean, log_std, action)

  def deterministic_action(self, policy_params, obs):
    """The Gaussian's mean, clipped to the action range [−1, 1]."""
    mean, _ = self.policy_net.apply(policy_params, obs)
    return jnp.clip(mean, -1.0, 1.0)

  def value(self, value_params, obs):
    return self.value_net.apply(value_params, obs)

  def loss(self, params, batch: Batch, clip):
    """The combined loss of one minibatch and its metrics."""
    cfg = self.config
    mean, log_std = self.policy_net.apply(params["policy"], batch.obs)
    log_prob = losses.gaussian_log_prob(mean, log_std, batch.action)
    advantage = batch.advantage
    if cfg.normalize_advantages:
      advantage = (advantage - advantage.mean()) / (advantage.std() + 1e-8)
    policy_loss = losses.clipped_surrogate_loss(log_prob, batch.log_prob,
                                                advantage, clip)
    value_loss = losses.value_loss(
        self.value_net.apply(params["value"], batch.obs), batch.target)
    entropy = losses.gaussian_entropy(log_std).mean()
    total = (policy_loss + cfg.value_coef * value_loss
             - cfg.entropy_coef * entropy)
    new = jax.lax.stop_gradient(log_prob)
    return total, {
        "training/policy_loss": policy_loss,
        "training/value_loss": value_loss,
        "training/entropy": entropy,
        "training/approx_kl": losses.approx_kl(new, batch.log_prob),
        "training/clip_fraction": losses.clip_fraction(new, batch.log_prob,
                                                       clip)}

  def reset_value_head(self, params, key):
    """``params`` with a fresh output layer of the value network
    (orthogonal, gain ``VALUE_GAIN``, zero bias); the hidden layers and the
    Adam state are kept. B-Pref's PrefPPO does this after its first reward
    update (SB3 ``reset_value`` re-initialises ``value_net``, the value
    head)."""
    layers = params["value"]["params"]["MLP_0"]
    head = f"Dense_{len(self.config.hidden_sizes)}"
    shape = layers[head]["kernel"].shape
    fresh = {"kernel": orthogonal.orthogonal(networks.VALUE_GAIN)(key, shape),
             "bias": jnp.zeros_like(layers[head]["bias"])}
    value = {"params": {"MLP_0": {**layers, head: fresh}}}
    return {**params, "value": value}

  def update(self, params, opt_state, batch: Batch, key, clip,
             num_epochs=None):
    """``num_epochs`` epochs of Adam steps on shuffled minibatches.

    Each epoch reshuffles the N transitions and takes ⌊N / minibatch⌋
    steps; the remaining N mod minibatch transitions of that shuffle sit
    the epoch out (SB3 would take one smaller step on them instead).

    Args:
      params, opt_state: the learner's parameters and Adam state.
      batch: the rollout's N transitions.
      key: PRNG key of the shuffles.
      clip: the surrogate's ε (may be traced: a schedule).
      num_epochs: epochs to run (traced, at most the config's
        ``num_epochs``; the later epochs' ``lax.cond`` skips them); None:
        the config's ``num_epochs``. PrefPPO runs more in its unsupervised
        phase (B-Pref's ``unsuper_n_epochs``).

    Returns:
      ``(params, opt_state, metrics)``, metrics averaged over all steps.
    """
    cfg = self.config
    n = batch.obs.shape[0]
    num_minibatches = n // cfg.minibatch_size

    def step(carry, minibatch):
      params, opt_state = carry
      (_, metrics), params, opt_state, grad_norm = gradients.gradient_update(
          self.loss, self.optimizer, has_aux=True, of_grads=optax.tree.norm)(
              params, opt_state, minibatch, clip)
      metrics["training/grad_norm"] = grad_norm
      return (params, opt_state), metrics

    def epoch(carry, epoch_key):
      order = jax.random.permutation(epoch_key, n)[:num_minibatches
                                                    * cfg.minibatch_size]
      shuffled = jax.tree.map(
          lambda x: x[order].reshape((num_minibatches, cfg.minibatch_size)
                                     + x.shape[1:]), batch)
      return jax.lax.scan(step, carry, shuffled)

    keys = jax.random.split(key, cfg.num_epochs)
    if num_epochs is None:
      (params, opt_state), metrics = jax.lax.scan(epoch, (params, opt_state),
                                                  keys)
      return params, opt_state, jax.tree.map(jnp.mean, metrics)

    def maybe_epoch(carry, xs):
      epoch_key, index = xs
      shapes = jax.eval_shape(epoch, carry, epoch_key)[1]
      skip = lambda c, k: (c, jax.tree.map(
          lambda s: jnp.zeros(s.shape, s.dtype), shapes))
      return jax.lax.cond(index < num_epochs, epoch, skip, carry, epoch_key)

    (params, opt_state), metrics = jax.lax.scan(
        maybe_epoch, (params, opt_state), (keys, jnp.arange(cfg.num_epochs)))
    ran = jnp.maximum(jnp.minimum(num_epochs, cfg.num_epochs), 1)
    return params, opt_state, jax.tree.map(
        lambda x: x.sum() / (ran * num_minibatches), metrics)


@functools.lru_cache(maxsize=None)
def jitted_init(config: PPOConfig):
  """``jax.jit(PPO(config).init)``, one per distinct config, so trainers of
  equal configs in one process (a relaunch, the tests) share its compile
  (the orthogonal initializer's QR loops take seconds to compile)."""
  return jax.jit(PPO(config).init)

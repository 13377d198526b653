"""Soft actor-critic as pure functions over one state pytree.

Follows B-Pref's SAC: twin critics, tanh-Gaussian actor,
learnable temperature (target entropy −|A|), soft target updates every
``target_update_period`` updates, actor and α updated after the critic.

The TD target takes the reward as an argument, so a learned reward plugs in;
only the bootstrap value V̄(s′) is held constant (``stop_gradient``), never the
reward. ``discount`` in a batch is γ·(1 − terminal): time-limit truncation
bootstraps, true termination does not.
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

import flax
import jax
import jax.numpy as jnp
import optax

from mrn_jax import gradients
from mrn_jax.rl import networks


class Transition(NamedTuple):
  """A batch of transitions as SAC consumes it.

  Attributes:
    obs: (B, obs_size) observations.
    action: (B, action_size) actions in [−1, 1].
    next_obs: (B, obs_size) next observations.
    reward: (B,) reward to learn from (true, learned or intrinsic).
    discount: (B,) γ·(1 − terminal).
  """

  obs: jax.Array
  action: jax.Array
  next_obs: jax.Array
  reward: jax.Array
  discount: jax.Array


@dataclasses.dataclass(frozen=True)
class SACConfig:
  """Static SAC settings (hashable, closed over by jitted functions)."""

  obs_size: int
  action_size: int
  hidden_sizes: tuple[int, ...] = (1024, 1024)
  num_critics: int = 2
  actor_lr: float = 5e-4
  critic_lr: float = 5e-4
  alpha_lr: float = 1e-4
  init_temperature: float = 0.1
  discount: float = 0.99
  tau: float = 0.005
  target_update_period: int = 2
  actor_update_period: int = 1
  log_std_min: float = -5.0
  log_std_max: float = 2.0
  betas: tuple[float, float] = (0.9, 0.999)
  matmul_dtype: str = "float32"  # or 'bfloat16' / 'auto': networks.resolve_matmul_dtype


@flax.struct.dataclass
class SACState:
  """Everything SAC updates: params, optimizer states and the update count."""

  actor_params: Any
  critic_params: Any
  target_critic_params: Any
  log_alpha: jax.Array
  actor_opt_state: Any
  critic_opt_state: Any
  alpha_opt_state: Any
  num_updates: jax.Array


class SAC:
  """Builds SAC's networks, optimizers and pure update functions."""

  def __init__(self, config: SACConfig):
    self.config = config
    matmul_dtype = networks.resolve_matmul_dtype(config.matmul_dtype)
    self.actor = networks.Actor(config.hidden_sizes, config.action_size,
                                config.log_std_min, config.log_std_max,
                                matmul_dtype)
    self.critic = networks.Critic(config.hidden_sizes, config.num_critics,
                                  matmul_dtype=matmul_dtype)
    b1, b2 = config.betas
    self.actor_optimizer = optax.adam(config.actor_lr, b1=b1, b2=b2)
    self.critic_optimizer = optax.adam(config.critic_lr, b1=b1, b2=b2)
    self.alpha_optimizer = optax.adam(config.alpha_lr, b1=b1, b2=b2)
    self.target_entropy = -float(config.action_size)

  # -- construction -------------------------------------------------------
  def init_critic(self, key):
    obs = jnp.zeros((1, self.config.obs_size))
    act = jnp.zeros((1, self.config.action_size))
    return self.critic.init(key, obs, act)

  def init(self, key) -> SACState:
    actor_key, critic_key = jax.random.split(key)
    actor_params = self.actor.init(actor_key,
                                   jnp.zeros((1, self.config.obs_size)))
    critic_params = self.init_critic(critic_key)
    log_alpha = jnp.log(jnp.asarray(self.config.init_temperature, jnp.float32))
    return SACState(
        actor_params=actor_params,
        critic_params=critic_params,
        target_critic_params=critic_params,
        log_alpha=log_alpha,
        actor_opt_state=self.actor_optimizer.init(actor_params),
        critic_opt_state=self.critic_optimizer.init(critic_params),
        alpha_opt_state=self.alpha_optimizer.init(log_alpha),
        num_updates=jnp.zeros((), jnp.int32))

  def reset_critic(self, state: SACState, key) -> SACState:
    """Fresh critic, target and critic optimizer (PEBBLE's critic reset)."""
    critic_params = self.init_critic(key)
    return state.replace(
        critic_params=critic_params, target_critic_params=critic_params,
        critic_opt_state=self.critic_optimizer.init(critic_params))

  # -- acting --------------------------------------------------------------
  def critic_apply(self, critic_params, obs, action):
    """All Q heads: ``(num_critics, B)`` (the ``meta_update`` contract)."""
    return self.critic.apply(critic_params, obs, action)

  def sample_action(self, actor_params, obs, key):
    mean, log_std = self.actor.apply(actor_params, obs)
    return networks.sample_tanh_gaussian(key, mean, log_std)

  def deterministic_action(self, actor_params, obs):
    mean, _ = self.actor.apply(actor_params, obs)
    return jnp.tanh(mean)

  # -- losses --------------------------------------------------------------
  def bootstrap(self, state: SACState, next_obs, discount, key):
    """γ·(1 − terminal)·V̄(s′), V̄ = min_heads Q̄(s′, a′) − α log π(a′|s′).

    Held constant: this is the only ``stop_gradient`` in the TD target.
    """
    next_action, next_log_prob = self.sample_action(state.actor_params,
                                                    next_obs, key)
    target_q = self.critic_apply(state.target_critic_params, next_obs,
                                 next_action).min(axis=0)
    alpha = jnp.exp(state.log_alpha)
    # ``where``, not a product: a non-finite next state at a termination
    # (discount 0) must give 0, not NaN × 0.
    value = jnp.where(discount > 0, discount * (target_q - alpha * next_log_prob),
                      0.0)
    return jax.lax.stop_gradient(value)

  def critic_loss(self, critic_params, obs, action, reward, bootstrap):
    """Σ_heads mean_B (Q_head(s,a) − reward − bootstrap)² (B-Pref's loss)."""
    q = self.critic_apply(critic_params, obs, action)
    return ((q - (reward + bootstrap)) ** 2).mean(axis=-1).sum()

  def actor_loss(self, actor_params, critic_params, log_alpha, obs, key):
    action, log_prob = self.sample_action(actor_params, obs, key)
    q = networks.min_over_heads(self.critic_apply(critic_params, obs, action))
    alpha = jax.lax.stop_gradient(jnp.exp(log_alpha))
    return (alpha * log_prob - q).mean(), log_prob

  def alpha_loss(self, log_alpha, log_prob):
    entropy_gap = jax.lax.stop_gradient(-log_prob - self.target_entropy)
    return (jnp.exp(log_alpha) * entropy_gap).mean()

  # -- updates -------------------------------------------------------------
  def critic_step(self, state: SACState, batch: Transition, key):
    """One Adam step of the critic on the TD loss; returns (state, metrics)."""
    bootstrap = self.bootstrap(state, batch.next_obs, batch.discount, key)
    loss, params, opt_state, _ = gradients.gradient_update(
        self.critic_loss, self.critic_optimizer)(
            state.critic_params, state.critic_opt_state, batch.obs,
            batch.action, batch.reward, bootstrap)
    state = state.replace(critic_params=params, critic_opt_state=opt_state)
    return state, {"training/critic_loss": loss}

  def actor_and_alpha_step(self, state: SACState, obs, key):
    """One Adam step of the actor, then of log α (B-Pref's order)."""
    (loss, log_prob), actor_params, actor_opt_state, _ = (
        gradients.gradient_update(self.actor_loss, self.actor_optimizer,
                                  has_aux=True)(
            state.actor_params, state.actor_opt_state, state.critic_params,
            state.log_alpha, obs, key))
    a_loss, log_alpha, alpha_opt_state, _ = gradients.gradient_update(
        self.alpha_loss, self.alpha_optimizer)(
            state.log_alpha, state.alpha_opt_state, log_prob)
    state = state.replace(
        actor_params=actor_params, actor_opt_state=actor_opt_state,
        log_alpha=log_alpha, alpha_opt_state=alpha_opt_state)
    metrics = {"training/actor_loss": loss, "training/alpha_loss": a_loss,
               "training/alpha": jnp.exp(state.log_alpha),
               "training/entropy": -log_prob.mean()}
    return state, metrics

  def update(self, state: SACState, batch: Transition, key):
    """One full SAC update: critic, actor and α, then the target network.

    Returns:
      ``(new_state, metrics)``; metric names are ``training/...``.
    """
    critic_key, actor_key = jax.random.split(key)
    state, metrics = self.critic_step(state, batch, critic_key)
    return self.finish_update(state, batch.obs, actor_key, metrics)

  def finish_update(self, state: SACState, obs, key, metrics):
    """Actor/α step (every ``actor_update_period``) and target update."""
    cfg = self.config

    def do_actor(s):
      return self.actor_and_alpha_step(s, obs, key)

    def skip_actor(s):
      zero = jnp.zeros(())
      return s, {"training/actor_loss": zero, "training/alpha_loss": zero,
                 "training/alpha": jnp.exp(s.log_alpha),
                 "training/entropy": zero}

    if cfg.actor_update_period == 1:
      state, actor_metrics = do_actor(state)
    else:
      state, actor_metrics = jax.lax.cond(
          state.num_updates % cfg.actor_update_period == 0, do_actor,
          skip_actor, state)
    num_updates = state.num_updates + 1
    do_target = (num_updates % cfg.target_update_period) == 0
    tau = jnp.where(do_target, cfg.tau, 0.0)
    target = jax.tree.map(lambda t, p: (1.0 - tau) * t + tau * p,
                          state.target_critic_params, state.critic_params)
    state = state.replace(target_critic_params=target, num_updates=num_updates)
    return state, {**metrics, **actor_metrics}


def make_sac(obs_size: int, action_size: int, **overrides) -> SAC:
  """Convenience: ``SAC(SACConfig(obs_size, action_size, **overrides))``."""
  return SAC(SACConfig(obs_size=obs_size, action_size=action_size, **overrides))


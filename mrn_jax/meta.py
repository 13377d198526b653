"""Meta-Reward-Net's bilevel step as pure functions (the public ``meta_update``).

The learned reward r̂ψ is scored by how well a critic trained on it explains
the teacher's preferences (Liu et al., NeurIPS 2022):

* **Inner (pseudo) step, eq. 9–10.** One plain SGD step of the critic on the
  TD loss under r̂ψ, with the bootstrap value held constant::

      J_Q(θ, ψ) = Σ_heads mean_B (Q_head(s, a) − r̂ψ(s, a) − bootstrap)²
      θ̂(ψ)     = θ − α ∇θ J_Q(θ, ψ)

  θ̂ is a differentiable function of ψ: nothing but the bootstrap is stopped.
* **Outer loss, eq. 6–7.** The pseudo-updated critic scores each labelled
  pair by the first state-action of each segment, P[σ1 ≻ σ0] =
  softmax([Q̂(s0, a0), Q̂(s1, a1)])₁, and is trained with cross-entropy::

      J_outer(ψ) = w · Σ_heads mean_P −[(1−y) log P₀ + y log P₁]

* **Meta-gradient, eq. 11–12.** ∇ψ J_outer(θ̂(ψ)) is the implicit derivative
  through the inner step; ``jax.grad`` of :func:`meta_loss` computes it
  exactly (a grad of a grad), and :func:`meta_update` applies one step of the
  reward model's optimizer.

Example (runs as is)::

    import jax, jax.numpy as jnp, optax
    from mrn_jax import meta_update, MetaBatch, PreferenceBatch
    reward_apply = lambda w, s, a: jnp.tanh(jnp.concatenate([s, a], -1) @ w)
    critic_apply = lambda th, s, a: jnp.stack(
        [jnp.concatenate([s, a], -1) @ t for t in th])   # 2 linear Q heads
    k = jax.random.split(jax.random.PRNGKey(0), 8)
    w, th = jax.random.normal(k[0], (3,)), [jax.random.normal(k[1], (3,))] * 2
    batch = MetaBatch(jax.random.normal(k[2], (8, 2)),
                      jax.random.normal(k[3], (8, 1)), jnp.zeros(8))
    prefs = PreferenceBatch(jax.random.normal(k[4], (4, 2)),
                            jax.random.normal(k[5], (4, 1)),
                            jax.random.normal(k[6], (4, 2)),
                            jax.random.normal(k[7], (4, 1)), jnp.ones(4))
    opt = optax.adam(3e-4)
    w, opt_state, metrics = meta_update(
        w, opt.init(w), th, batch, prefs, reward_apply=reward_apply,
        critic_apply=critic_apply, reward_optimizer=opt, inner_lr=5e-4)
"""

from __future__ import annotations

import functools
from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from mrn_jax import gradients


class MetaBatch(NamedTuple):
  """A replay batch for the inner step.

  Attributes:
    obs: (B, obs_size).
    action: (B, action_size).
    bootstrap: (B,) γ·(1 − terminal)·V̄(s′), computed by the caller from the
      target critic, the actor and α, and held constant.
  """

  obs: jax.Array
  action: jax.Array
  bootstrap: jax.Array


class PreferenceBatch(NamedTuple):
  """Labelled pairs for the outer loss: the first state-action of each segment.

  Attributes:
    obs0, action0: (P, ·) first state-action of segment 0.
    obs1, action1: (P, ·) first state-action of segment 1.
    label: (P,) probability that segment 1 is preferred (0, 1 or 0.5).
    weight: optional (P,) weight of each pair (e.g. 0 for padding when
      fewer than P pairs exist); the mean over P becomes Σ w·CE / Σ w.
  """

  obs0: jax.Array
  action0: jax.Array
  obs1: jax.Array
  action1: jax.Array
  label: jax.Array
  weight: Any = None


def check_labels(label) -> None:
  """Raises ``ValueError`` unless every preference label lies in [0, 1].

  :func:`meta_update` runs under ``jit`` and cannot raise on values, so
  callers check host-side labels with this first (the trainer does after
  every feedback session).

  Args:
    label: array-like of labels, the probability that segment 1 is preferred.
  """
  label = np.asarray(label, dtype=np.float64)
  bad = ~((label >= 0.0) & (label <= 1.0))  # also catches NaN
  if bad.any():
    index = np.flatnonzero(bad)
    raise ValueError(
        f"PreferenceBatch.label must lie in [0, 1]; {index.size} of "
        f"{label.size} do not, e.g. label[{index[0]}] = {label[index[0]]}")


def td_loss(critic_params, reward_params, batch: MetaBatch, *,
            reward_apply: Callable, critic_apply: Callable) -> jax.Array:
  """J_Q(θ, ψ) = Σ_heads mean_B (Q_head − r̂ψ − bootstrap)² (eq. 9)."""
  q = critic_apply(critic_params, batch.obs, batch.action)
  target = reward_apply(reward_params, batch.obs, batch.action) + batch.bootstrap
  return ((q - target) ** 2).mean(axis=-1).sum()


def pseudo_critic_params(reward_params, critic_params, batch: MetaBatch, *,
                         reward_apply: Callable, critic_apply: Callable,
                         inner_lr: float):
  """θ̂ = θ − inner_lr · ∇θ J_Q(θ, ψ): one plain SGD step (eq. 10).

  Differentiable in ``reward_params``.
  """
  grads = jax.grad(td_loss)(critic_params, reward_params, batch,
                            reward_apply=reward_apply,
                            critic_apply=critic_apply)
  return jax.tree.map(lambda p, g: p - inner_lr * g, critic_params, grads)


def preference_loss(critic_params, prefs: PreferenceBatch, *,
                    critic_apply: Callable) -> jax.Array:
  """Σ_heads mean_P cross-entropy of softmax([Q(s0,a0), Q(s1,a1)]) (eq. 6–7)."""
  q0 = critic_apply(critic_params, prefs.obs0, prefs.action0)
  q1 = critic_apply(critic_params, prefs.obs1, prefs.action1)
  log_p = jax.nn.log_softmax(jnp.stack([q0, q1], axis=-1), axis=-1)
  label = prefs.label
  cross_entropy = -((1.0 - label) * log_p[..., 0] + label * log_p[..., 1])
  if prefs.weight is None:
    return cross_entropy.mean(axis=-1).sum()
  weight = prefs.weight.astype(cross_entropy.dtype)
  per_head = (cross_entropy * weight).sum(-1) / jnp.maximum(weight.sum(), 1e-8)
  return per_head.sum()


def meta_loss(reward_params, critic_params, batch: MetaBatch,
              prefs: PreferenceBatch, *, reward_apply: Callable,
              critic_apply: Callable, inner_lr: float,
              outer_weight: float = 0.1) -> jax.Array:
  """The outer loss of the pseudo-updated critic, as a function of ψ.

  Args:
    reward_params: ψ, the reward model's parameters.
    critic_params: θ, the current critic's parameters.
    batch: the replay batch of the inner step.
    prefs: labelled pairs scored by the pseudo-updated critic.
    reward_apply: ``(ψ, obs, action) -> (B,)``, the learned reward (for an
      ensemble, its mean).
    critic_apply: ``(θ, obs, action) -> (n_critics, B)``, every Q head.
    inner_lr: α, the pseudo-step's SGD step size (the critic's lr).
    outer_weight: w, the weight of the outer loss.

  Returns:
    w · Σ_heads mean_P CE(softmax(Q̂θ̂(ψ)), label), a scalar (eq. 6–7, 10).
  """
  pseudo = pseudo_critic_params(reward_params, critic_params, batch,
                                reward_apply=reward_apply,
                                critic_apply=critic_apply, inner_lr=inner_lr)
  return outer_weight * preference_loss(pseudo, prefs,
                                        critic_apply=critic_apply)


def meta_update(reward_params, reward_opt_state, critic_params,
                batch: MetaBatch, prefs: PreferenceBatch, *,
                reward_apply: Callable, critic_apply: Callable,
                reward_optimizer: optax.GradientTransformation,
                inner_lr: float, outer_weight: float = 0.1
                ) -> tuple[Any, Any, dict]:
  """One step of ψ along the implicit meta-gradient (eq. 11–12).

  Takes ``jax.grad`` of :func:`meta_loss` with respect to ``reward_params``
  and applies one update of ``reward_optimizer``. Pure: jittable and
  vmappable; no globals.

  Returns:
    ``(reward_params, reward_opt_state, metrics)`` with metrics
    ``meta/outer_loss`` (before the step) and ``meta/grad_norm``.
  """
  loss_fn = functools.partial(
      meta_loss, reward_apply=reward_apply, critic_apply=critic_apply,
      inner_lr=inner_lr, outer_weight=outer_weight)
  loss, reward_params, reward_opt_state, grads = gradients.gradient_update(
      loss_fn, reward_optimizer)(reward_params, reward_opt_state,
                                 critic_params, batch, prefs)
  metrics = {"meta/outer_loss": loss, "meta/grad_norm": optax.tree.norm(grads)}
  return reward_params, reward_opt_state, metrics

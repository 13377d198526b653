"""The one optimiser step every learner takes: gradients of a loss, the
optimiser's update, the new parameters (in the spirit of brax's
``gradient_update_fn``)."""

from __future__ import annotations

from typing import Callable

import jax
import optax


def gradient_update(loss_fn: Callable, optimizer: optax.GradientTransformation,
                    *, has_aux: bool = False) -> Callable:
  """``update(params, opt_state, *args) -> (value, params, opt_state,
  grads)``: one step of ``optimizer`` on ``loss_fn(params, *args)``.

  Args:
    loss_fn: the loss, differentiated in its first argument; with
      ``has_aux`` it returns ``(loss, aux)`` and ``value`` is that pair.
    optimizer: an optax transformation (its ``update`` gets the params, for
      weight decay and the like).
    has_aux: whether ``loss_fn`` returns auxiliary outputs.

  Returns:
    The update function. ``grads`` are returned for metrics such as their
    norm; the step itself is :func:`apply_gradients`.
  """
  value_and_grad = jax.value_and_grad(loss_fn, has_aux=has_aux)

  def update(params, opt_state, *args):
    value, grads = value_and_grad(params, *args)
    params, opt_state = apply_gradients(optimizer, grads, opt_state, params)
    return value, params, opt_state, grads

  return update


def apply_gradients(optimizer: optax.GradientTransformation, grads,
                    opt_state, params):
  """``optimizer``'s step of ``params`` along ``grads``: the new
  ``(params, opt_state)``."""
  updates, opt_state = optimizer.update(grads, opt_state, params)
  return optax.apply_updates(params, updates), opt_state

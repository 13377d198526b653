"""The one optimiser step every learner takes: gradients of a loss, the
optimiser's update, the new parameters (in the spirit of brax's
``gradient_update_fn``)."""

from __future__ import annotations

from typing import Callable

import jax
import optax


def gradient_update(loss_fn: Callable, optimizer: optax.GradientTransformation,
                    *, has_aux: bool = False,
                    of_grads: Callable = lambda grads: grads) -> Callable:
  """``update(params, opt_state, *args) -> (value, params, opt_state,
  of_grads(grads))``: one step of ``optimizer`` on ``loss_fn(params, *args)``.

  Args:
    loss_fn: the loss, differentiated in its first argument; with
      ``has_aux`` it returns ``(loss, aux)`` and ``value`` is that pair.
    optimizer: an optax transformation (its ``update`` gets the params, for
      weight decay and the like).
    has_aux: whether ``loss_fn`` returns auxiliary outputs.
    of_grads: what of the gradients to return (e.g. ``optax.tree.norm``),
      computed after the optimiser's update and before the new parameters;
      by default the gradients themselves.

  Returns:
    The update function.
  """
  value_and_grad = jax.value_and_grad(loss_fn, has_aux=has_aux)

  def update(params, opt_state, *args):
    value, grads = value_and_grad(params, *args)
    updates, opt_state = optimizer.update(grads, opt_state, params)
    grad_info = of_grads(grads)
    return value, optax.apply_updates(params, updates), opt_state, grad_info

  return update

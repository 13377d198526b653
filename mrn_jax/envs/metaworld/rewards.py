"""Meta-world's shared reward helpers (``metaworld/utils/reward_utils.py``).

Both follow dm_control's ``rewards.tolerance`` as Meta-world uses it: the
long-tail sigmoid with ``value_at_margin = 0.1`` and the Hamacher product
(t-norm) that combines two rewards in [0, 1].
"""

import jax.numpy as jnp

VALUE_AT_MARGIN = 0.1
# long_tail scale = sqrt(1 / value_at_margin - 1) = 3 (dm_control rewards.py).
_LONG_TAIL_SCALE = (1.0 / VALUE_AT_MARGIN - 1.0) ** 0.5


def tolerance(x, bounds, margin):
  """Long-tail tolerance reward, ``reward_utils.tolerance(..., 'long_tail')``.

  1 if ``lo <= x <= hi``; otherwise, with ``d`` the distance to the nearest
  bound divided by ``margin``, ``1 / ((3 d)^2 + 1)``, which is 0.1 at one
  margin away. With ``margin == 0`` it is 0 outside the bounds.

  Args:
    x: value(s).
    bounds: ``(lo, hi)``.
    margin: non-negative scalar (may be a traced array).

  Returns:
    Reward in [0, 1], same shape as ``x``.
  """
  lo, hi = bounds
  x = jnp.asarray(x)
  margin = jnp.asarray(margin, x.dtype)
  in_bounds = (lo <= x) & (x <= hi)
  distance = jnp.where(x < lo, lo - x, x - hi)
  safe_margin = jnp.where(margin > 0, margin, 1.0)
  d = distance / safe_margin
  outside = jnp.where(margin > 0, 1.0 / ((d * _LONG_TAIL_SCALE) ** 2 + 1.0),
                      0.0)
  return jnp.where(in_bounds, 1.0, outside)


def hamacher_product(a, b):
  """Hamacher t-norm ``ab / (a + b - ab)``, 0 where the denominator is 0."""
  denominator = a + b - a * b
  safe = jnp.where(denominator > 0, denominator, 1.0)
  return jnp.where(denominator > 0, a * b / safe, 0.0)

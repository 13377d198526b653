"""Significance of a difference between two groups of runs."""

from __future__ import annotations

import math
from typing import NamedTuple, Sequence

import numpy as np
from scipy import special


class Welch(NamedTuple):
  """Welch's unequal-variance t-test of ``mean(a) - mean(b)``."""
  t: float  # the statistic, positive where a's mean is higher
  dof: float  # the Welch–Satterthwaite degrees of freedom
  p: float  # the two-sided p-value


def welch(a: Sequence[float], b: Sequence[float]) -> Welch:
  """Welch's t-test of two independent samples (variances not assumed
  equal).

  t = (mean a − mean b) / sqrt(s_a²/n_a + s_b²/n_b), with the sample
  variances s² (ddof 1); its degrees of freedom are
  (s_a²/n_a + s_b²/n_b)² / ((s_a²/n_a)²/(n_a − 1) + (s_b²/n_b)²/(n_b − 1)),
  and p = 2 P[T > |t|] for Student's T with that many.

  Returns:
    NaNs where either side has fewer than 2 values or both have zero
    variance (nothing to test).
  """
  a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
  nan = Welch(math.nan, math.nan, math.nan)
  if a.size < 2 or b.size < 2:
    return nan
  va, vb = a.var(ddof=1) / a.size, b.var(ddof=1) / b.size
  if va + vb == 0:
    return nan
  t = (a.mean() - b.mean()) / math.sqrt(va + vb)
  dof = (va + vb) ** 2 / (va ** 2 / (a.size - 1) + vb ** 2 / (b.size - 1))
  return Welch(float(t), float(dof), float(2 * special.stdtr(dof, -abs(t))))

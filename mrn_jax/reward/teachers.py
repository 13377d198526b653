"""Scripted B-Pref teachers, as pure labelling functions.

A teacher maps the true per-step rewards of P segment pairs to labels
(P,) in {0, 1, 0.5} (probability that segment 1 is preferred) and a validity
mask (P,) (False: the pair is skipped, no label, no budget charged).

Order of operations, as in B-Pref's ``get_label``: skip and "equal" test the
undiscounted sums; the label uses the γ-weighted return
R = Σ_t γ^(H−1−t) r_t; with finite β it is drawn from
Bernoulli(softmax(β·[R0, R1])_1), otherwise label = 1 iff R1 > R0; then a
mistake flips it with probability ε_mistake; then "equal" pairs get 0.5.
"""

from __future__ import annotations

import dataclasses
import math

import flax
import jax
import jax.numpy as jnp


@dataclasses.dataclass(frozen=True)
class TeacherSpec:
  """B-Pref teacher parameters (β = inf: deterministic, higher return wins)."""

  beta: float = math.inf
  gamma: float = 1.0
  eps_mistake: float = 0.0
  eps_skip: float = 0.0
  eps_equal: float = 0.0


TEACHERS = {
    "oracle": TeacherSpec(),
    "mistake": TeacherSpec(eps_mistake=0.1),
    "noisy": TeacherSpec(beta=1.0),
    "skip": TeacherSpec(eps_skip=0.1),
    "myopic": TeacherSpec(gamma=0.9),
    "equal": TeacherSpec(eps_equal=0.1),
}


@flax.struct.dataclass
class TeacherThresholds:
  """thres_skip and thres_equal (already multiplied by ε)."""

  skip: jax.Array
  equal: jax.Array


def segment_margin(mean_episode_return, segment_length: int,
                   episode_length: int):
  """margin = mean of the last 10 training episode returns × H / T."""
  return mean_episode_return * (segment_length / episode_length)


def discounted_return(rewards: jax.Array, gamma: float) -> jax.Array:
  """Σ_t γ^(H−1−t) r_t over the last axis (later steps weigh more)."""
  horizon = rewards.shape[-1]
  weights = gamma ** jnp.arange(horizon - 1, -1, -1, dtype=jnp.float32)
  return jnp.sum(rewards * weights, axis=-1)


def label_pairs(spec: TeacherSpec, reward0: jax.Array, reward1: jax.Array,
                key: jax.Array, thresholds: TeacherThresholds):
  """Labels P pairs.

  Args:
    spec: teacher parameters (static).
    reward0, reward1: (P, H) true per-step rewards of the two segments.
    key: PRNG key (β sampling, mistakes).
    thresholds: from :meth:`Teacher.thresholds`.

  Returns:
    (label (P,) float32, valid (P,) bool).
  """
  sum0, sum1 = reward0.sum(-1), reward1.sum(-1)
  valid = jnp.ones(sum0.shape, bool)
  if spec.eps_skip > 0:
    valid = jnp.maximum(sum0, sum1) >= thresholds.skip
  ret0 = discounted_return(reward0, spec.gamma)
  ret1 = discounted_return(reward1, spec.gamma)
  beta_key, mistake_key = jax.random.split(key)
  if math.isinf(spec.beta):
    label = (ret1 > ret0).astype(jnp.float32)
  else:
    p1 = jax.nn.sigmoid(spec.beta * (ret1 - ret0))  # softmax(β[R0,R1])_1
    label = jax.random.bernoulli(beta_key, p1).astype(jnp.float32)
  if spec.eps_mistake > 0:
    flip = jax.random.uniform(mistake_key, label.shape) <= spec.eps_mistake
    label = jnp.where(flip, 1.0 - label, label)
  if spec.eps_equal > 0:
    label = jnp.where(jnp.abs(sum0 - sum1) < thresholds.equal, 0.5, label)
  return label, valid


@dataclasses.dataclass(frozen=True)
class Teacher:
  """A named scripted teacher; hashable, so it can be a static jit argument.

  Call it as ``teacher(reward0, reward1, key, thresholds) -> (label, valid)``.
  """

  name: str
  spec: TeacherSpec

  def thresholds(self, margin) -> TeacherThresholds:
    """thres = ε × margin (applied once, unlike B-Pref after session 1)."""
    margin = jnp.asarray(margin, jnp.float32)
    return TeacherThresholds(skip=self.spec.eps_skip * margin,
                             equal=self.spec.eps_equal * margin)

  def __call__(self, reward0, reward1, key, thresholds):
    return label_pairs(self.spec, reward0, reward1, key, thresholds)


def make_teacher(name: str, eps_mistake: float | None = None) -> Teacher:
  """The B-Pref teacher ``name``; unknown names fail with the valid ones.

  ``eps_mistake`` (the config's ``reward.teacher_eps_mistake``), if given,
  is the flip probability of the ``mistake`` teacher (B-Pref's default:
  0.1); the other teachers make no mistakes and ignore it.
  """
  if name not in TEACHERS:
    raise ValueError(f"unknown teacher {name!r}; valid teachers: "
                     f"{', '.join(TEACHERS)}")
  spec = TEACHERS[name]
  if eps_mistake is not None and name == "mistake":
    spec = dataclasses.replace(spec, eps_mistake=float(eps_mistake))
  return Teacher(name=name, spec=spec)

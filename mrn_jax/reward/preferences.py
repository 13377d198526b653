"""Preference dataset: fixed-capacity ring of labelled segment pairs + count.

The paper's capacity is 500,000 pairs; at 50 steps × (obs + action) floats per
segment that is gigabytes, so pick a capacity ≥ the label budget
(``max_feedback``) instead: only pairs below ``count`` are ever read.
"""

from __future__ import annotations

import flax
import jax
import jax.numpy as jnp


@flax.struct.dataclass
class PreferenceDataset:
  """Labelled pairs; entries at index ≥ ``count`` are unused.

  Attributes:
    obs0, obs1: (capacity, H, obs_size) segments.
    action0, action1: (capacity, H, action_size).
    label: (capacity,) probability that segment 1 is preferred (0, 1, 0.5).
    count: () int32, stored pairs (≤ capacity).
    total: () int32, pairs ever stored; the next one goes to total % capacity.
  """

  obs0: jax.Array
  action0: jax.Array
  obs1: jax.Array
  action1: jax.Array
  label: jax.Array
  count: jax.Array
  total: jax.Array

  @property
  def capacity(self) -> int:
    return self.label.shape[0]


@flax.struct.dataclass
class FirstStepPreferences:
  """The first state-action of each segment of P pairs (MRN's outer loss).

  Same fields, in the same order, as ``mrn_jax.meta.PreferenceBatch``:
  obs0 (P, d), action0 (P, a), obs1 (P, d), action1 (P, a), label (P,),
  weight (P,) (1 for a stored pair, 0 for padding when fewer exist).
  """

  obs0: jax.Array
  action0: jax.Array
  obs1: jax.Array
  action1: jax.Array
  label: jax.Array
  weight: jax.Array


def init_preferences(capacity: int, segment_length: int, obs_size: int,
                     action_size: int) -> PreferenceDataset:
  """An empty dataset."""
  if capacity < 1:
    raise ValueError("capacity must be >= 1")
  seg = lambda size: jnp.zeros((capacity, segment_length, size))
  return PreferenceDataset(
      obs0=seg(obs_size), action0=seg(action_size),
      obs1=seg(obs_size), action1=seg(action_size),
      label=jnp.zeros((capacity,)),
      count=jnp.zeros((), jnp.int32), total=jnp.zeros((), jnp.int32))


def append(dataset: PreferenceDataset, obs0: jax.Array, action0: jax.Array,
           obs1: jax.Array, action1: jax.Array, label: jax.Array,
           valid: jax.Array) -> PreferenceDataset:
  """Appends the valid pairs of a batch, in order; invalid (skipped) ones are
  not stored and use no space.

  Args:
    dataset: the dataset.
    obs0, obs1: (P, H, obs_size); action0, action1: (P, H, action_size).
    label: (P,).
    valid: (P,) bool, False for pairs the teacher skipped.
      P must be ≤ capacity.

  Returns:
    The dataset with ``count`` and ``total`` advanced by ``valid.sum()``.
  """
  cap = dataset.capacity
  valid = valid.astype(bool)
  rank = jnp.cumsum(valid) - 1
  index = jnp.where(valid, (dataset.total + rank) % cap, cap)  # cap: dropped.
  put = lambda store, x: store.at[index].set(x, mode="drop")
  n_new = valid.sum().astype(jnp.int32)
  return dataset.replace(
      obs0=put(dataset.obs0, obs0), action0=put(dataset.action0, action0),
      obs1=put(dataset.obs1, obs1), action1=put(dataset.action1, action1),
      label=put(dataset.label, label),
      count=jnp.minimum(dataset.count + n_new, cap),
      total=dataset.total + n_new)


def recent_indices(dataset: PreferenceDataset, n: int,
                   key: jax.Array | None = None):
  """Indices of the ``n`` most recently stored pairs (oldest first).

  Args:
    dataset: the dataset.
    n: how many (static).
    key: if given, the n indices are shuffled (MRN shuffles its outer batch).

  Returns:
    (index (n,), valid (n,) bool); valid is False where fewer than n pairs
    exist (those indices repeat the newest pair, never an unused slot).
  """
  age = jnp.arange(n - 1, -1, -1)  # n−1 … 0, 0 is the newest.
  if key is not None:
    age = jax.random.permutation(key, age)
  valid = age < dataset.count
  age = jnp.where(valid, age, 0)
  return (dataset.total - 1 - age) % dataset.capacity, valid


def first_steps(dataset: PreferenceDataset, index: jax.Array,
                valid: jax.Array | None = None,
                offset: int = 0) -> FirstStepPreferences:
  """First state-action of both segments of the pairs at ``index`` (the
  step at ``offset`` of the stored segment: SURF stores ``offset`` extra
  steps before the labelled ones); ``valid`` (default all) becomes the
  pairs' weight."""
  weight = (jnp.ones(index.shape) if valid is None
            else valid.astype(jnp.float32))
  return FirstStepPreferences(
      obs0=dataset.obs0[index, offset],
      action0=dataset.action0[index, offset],
      obs1=dataset.obs1[index, offset],
      action1=dataset.action1[index, offset],
      label=dataset.label[index], weight=weight)


def recent_first_steps(dataset: PreferenceDataset, n: int,
                       key: jax.Array | None = None,
                       offset: int = 0) -> FirstStepPreferences:
  """MRN's outer-loss preferences: the most recent ``n`` pairs, shuffled if a
  key is given (the official bilevel step's), at step ``offset`` of the
  stored segments (:func:`first_steps`). With fewer than ``n`` stored pairs
  the missing ones have weight 0. Requires count ≥ 1."""
  index, valid = recent_indices(dataset, n, key)
  return first_steps(dataset, index, valid, offset)

"""Seeds, or one seed's envs, over devices with ``jax.sharding``.

A seeded train state (:mod:`mrn_jax.seeds`) has a leading seed axis on
every leaf but ``env_steps``; with ``num_seeds`` > 1 that axis is split over
a one-axis :class:`jax.sharding.Mesh` of the local devices, and every
program that takes and returns the state (the train chunk, the feedback
session) pins its input and output to that :class:`NamedSharding`, so XLA's
SPMD partitioner gives each device its seeds and the programs' results keep
the placement their next call was compiled for. Seeds never talk to each
other, so the partitioned programs need no collective on that axis.

With one seed the env axis (``num_envs`` envs stepped in one batch) is split
instead: the env state and per-env episode returns are sharded, everything
else (SAC, buffer, reward model) is replicated, and XLA gathers the envs'
transitions for the buffer insert.

A leaf with no elements (an MJX env state of a model without equality
constraints, tendons, mocap bodies, ... holds several) is replicated
whatever its axes: there is nothing to split, and XLA returns such an
output replicated whatever constraint it is given, so a program compiled
for a split input would refuse its own output on the next call.

The sharded axis is split over as many devices as divide it evenly (``gcd``
of the axis and the device count); :meth:`Placement.idle_warning` says when
that leaves devices idle.

Several processes (``jax.distributed``, :mod:`mrn_jax.hosts`) each place
their own share of the seeds on their own local devices: nothing crosses a
process boundary inside a program.
"""

from __future__ import annotations

import math
from typing import Callable

import jax
from jax.sharding import Mesh, NamedSharding, PartitionSpec

AXIS = "devices"  # the mesh's one axis: seeds, or envs with one seed


class Placement:
  """Where each leaf of a train state lives on a mesh of local devices.

  Args:
    num_seeds: the state's seed axis (1: no seed axis).
    num_envs: envs per seed.
    devices: the devices to use (default ``jax.local_devices()``). Only as
      many as divide the sharded axis are used: with 3 seeds on 2 devices,
      one device.
  """

  def __init__(self, num_seeds: int, num_envs: int, devices=None):
    devices = list(jax.local_devices() if devices is None else devices)
    self.kind = "seed" if num_seeds > 1 else "env"
    self.axis_size = num_seeds if num_seeds > 1 else num_envs
    self.available = len(devices)
    self.num_devices = math.gcd(self.axis_size, self.available)
    self.num_envs = num_envs
    self.mesh = Mesh(devices[:self.num_devices], (AXIS,))
    self._split = NamedSharding(self.mesh, PartitionSpec(AXIS))
    self._whole = NamedSharding(self.mesh, PartitionSpec())

  @property
  def active(self) -> bool:
    """Whether more than one device is used."""
    return self.num_devices > 1

  def describe(self) -> str:
    """E.g. ``2 seeds over 2 of 2 devices (cpu)``: the run header's line."""
    return (f"{_count(self.axis_size, self.kind)} over {self.num_devices} of "
            f"{_count(self.available, 'device')} "
            f"({self.mesh.devices.flat[0].platform})")

  def idle_warning(self) -> str | None:
    """A line saying how many devices the placement leaves idle, or None
    when it uses them all."""
    idle = self.available - self.num_devices
    if not idle:
      return None
    field = "num_seeds" if self.kind == "seed" else "num_envs"
    return (f"{idle} of {self.available} devices idle: "
            f"{_count(self.axis_size, self.kind)} split evenly over "
            f"gcd({self.axis_size}, {self.available}) = "
            f"{_count(self.num_devices, 'device')}; make {field} a multiple "
            f"of {self.available} to use every device")

  def shardings(self, ts):
    """A :class:`NamedSharding` per leaf of the train state ``ts``."""
    whole = jax.tree.map(lambda _: self._whole, ts)
    if self.kind == "seed":
      return jax.tree.map(
          lambda x: self._whole if x.size == 0 else self._split,
          ts).replace(env_steps=self._whole)

    def per_env(x):
      return (self._split if getattr(x, "ndim", 0) >= 1 and x.size > 0 and
              x.shape[0] == self.num_envs else self._whole)

    return whole.replace(env_state=jax.tree.map(per_env, ts.env_state),
                         episode_return=self._split)

  def put(self, ts):
    """``ts`` placed on the mesh (a no-op with one device)."""
    return jax.device_put(ts, self.shardings(ts)) if self.active else ts

  def constrain(self, ts):
    """Inside a traced program: ``ts`` pinned to :meth:`shardings`."""
    if not self.active:
      return ts
    return jax.lax.with_sharding_constraint(ts, self.shardings(ts))

  def wrap(self, fn: Callable) -> Callable:
    """``fn(ts, *rest) -> (ts, *outputs)`` with its state input and output
    pinned to the placement (``fn`` itself when one device is used)."""
    if not self.active:
      return fn

    def placed(ts, *rest):
      ts, *outputs = fn(self.constrain(ts), *rest)
      return (self.constrain(ts), *outputs)

    return placed


def _count(n: int, noun: str) -> str:
  return f"{n} {noun}{'s' if n != 1 else ''}"


def local_devices(num_devices: int = 0) -> list:
  """The first ``num_devices`` local devices (0: all of them)."""
  devices = jax.local_devices()
  if num_devices < 0 or num_devices > len(devices):
    raise ValueError(f"num_devices={num_devices}: this process has "
                     f"{len(devices)} local device(s)")
  return devices[:num_devices] if num_devices else devices

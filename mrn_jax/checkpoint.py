"""Checkpoints of the whole train state (orbax), for crash-safe resumption.

Each checkpoint is one orbax step directory, written to a temporary directory
and renamed when complete, so a process killed mid-save leaves the previous
checkpoints untouched. Its custom metadata records a format number, the path,
shape, dtype and CRC-32 of every leaf: a restore checks the structure against
the run's own state first (a checkpoint of another config or version fails
with a message naming the leaves that differ) and the checksums after.

Only damage counts as corruption: a checksum mismatch, a leaf missing from
the data, or files that do not parse (:class:`CorruptCheckpoint`). A damaged
checkpoint is moved aside to ``corrupt-<step>`` and the previous one is used,
with a warning. Any other failure of a read (an I/O error, an out-of-memory,
a bug) stops the restore with its cause and moves nothing.

:meth:`Checkpointer.restore` is the one way a checkpoint is read, by a
relaunch and by ``mrn-render`` (``read_only=True``) alike.
"""

from __future__ import annotations

import json
import os
import sys
import zlib
from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np
import orbax.checkpoint as ocp

FORMAT = 1  # bump when the layout of the saved tree changes
MAX_TO_KEEP = 2  # checkpoints kept when the config has no checkpoints_kept


class CheckpointError(RuntimeError):
  """A checkpoint that cannot be used: of another config or version, one
  that failed to read for a reason other than damage, or a directory with
  no readable checkpoint left."""


class CorruptCheckpoint(CheckpointError):
  """A damaged checkpoint: a checksum, structure or format mismatch of its
  own files (truncated, bit-flipped, a leaf missing, metadata that do not
  parse)."""


# What orbax and TensorStore say of stored bytes that are not what was
# written: a failed CRC (DATA_LOSS, "checksum"), compressed data that do not
# decode ("Data corruption", "Error decoding"), a file cut short
# (OUT_OF_RANGE), a data file gone (NOT_FOUND), metadata that do not parse
# (INVALID_ARGUMENT), a stored tree without a leaf ("do not match").
_DAMAGE_MARKS = ("DATA_LOSS", "OUT_OF_RANGE", "NOT_FOUND", "INVALID_ARGUMENT",
                 "checksum", "Data corruption", "Error decoding",
                 "do not match")


def _first_line(error: BaseException) -> str:
  lines = str(error).strip().splitlines()
  return (lines[0] if lines else type(error).__name__)[:300]


def _is_damage(error: ValueError) -> bool:
  """Whether an orbax/TensorStore ``ValueError`` reports damaged files."""
  return any(mark in str(error) for mark in _DAMAGE_MARKS)


def _flat(state) -> dict:
  """Non-empty leaves by index (orbax refuses zero-size arrays)."""
  return {f"leaf_{i:05d}": x for i, x in enumerate(jax.tree.leaves(state))
          if x.size > 0}


def _crc(x) -> int:
  a = np.ascontiguousarray(np.asarray(x))
  return zlib.crc32(a.view(np.uint8).reshape(-1).data) & 0xFFFFFFFF


def describe(state) -> list:
  """``[path, shape, dtype]`` of every leaf, as stored in the metadata."""
  return [[jax.tree_util.keystr(path), list(x.shape), str(np.dtype(x.dtype))]
          for path, x in jax.tree_util.tree_flatten_with_path(state)[0]]


def _warn(message: str) -> None:
  print(f"warning: {message}", file=sys.stderr, flush=True)


def _placed_like(restored, leaf):
  """``restored`` as ``leaf`` (the template's) is typed and placed. Orbax
  returns arrays with an empty-mesh sharding; lowered with those, a resumed
  run's programs differ from a new run's and miss the compilation cache. An
  abstract leaf (``jax.ShapeDtypeStruct``) gives a default-placed array."""
  sharding = getattr(leaf, "sharding", None)
  if sharding is None or isinstance(sharding, jax.sharding.SingleDeviceSharding):
    return jnp.asarray(np.asarray(restored), dtype=leaf.dtype)
  return jax.device_put(jnp.asarray(restored, dtype=leaf.dtype), sharding)


class Checkpointer:
  """Saves ``TrainState`` pytrees under ``directory/<step>``, keeps the latest.

  ``restore_latest(template)`` returns ``None`` when nothing was saved, so a
  relaunch with the same workdir resumes where the last checkpoint left off.
  The template (a freshly initialised state, or its ``jax.eval_shape``) gives
  the tree structure and the zero-size leaves. ``restored_step`` is the step
  of the checkpoint it used.

  Args:
    directory: where the step directories are.
    max_to_keep: checkpoints kept by :meth:`save`.
    warn: called with the line saying a damaged checkpoint was moved aside.
    read_only: read a directory another process may be writing to (saves
      nothing, removes nothing, leaves its temporary directories alone).
  """

  def __init__(self, directory: str, max_to_keep: int = MAX_TO_KEEP,
               warn: Callable[[str], None] = _warn, read_only: bool = False):
    self.directory = os.path.abspath(directory)
    self.warn = warn
    self.restored_step: int | None = None
    # Under jax.distributed each process checkpoints its own seeds in its
    # own directory (mrn_jax.hosts): orbax must not wait for the others, and
    # is given host numpy arrays (it refuses host-local jax.Arrays there).
    self._local = jax.process_count() > 1
    me = jax.process_index()
    multiprocessing = (ocp.options.MultiprocessingOptions(
        primary_host=me, active_processes={me}) if self._local else
                       ocp.options.MultiprocessingOptions())
    self.manager = ocp.CheckpointManager(
        self.directory,
        options=ocp.CheckpointManagerOptions(
            max_to_keep=max_to_keep, create=not read_only,
            read_only=read_only, enable_async_checkpointing=False,
            cleanup_tmp_directories=not read_only,
            multiprocessing_options=multiprocessing))

  def steps(self) -> list[int]:
    return sorted(self.manager.all_steps())

  def save(self, step: int, state) -> None:
    if self.manager.latest_step() == step:
      return
    flat = _flat(jax.device_get(state) if self._local else state)
    meta = {"mrn_jax_format": FORMAT, "leaves": describe(state),
            "crc32": {k: _crc(v) for k, v in flat.items()}}
    self.manager.save(step, args=ocp.args.StandardSave(flat),
                      custom_metadata=meta)
    self.manager.wait_until_finished()

  def restore_flat(self, step: int | None = None) -> dict:
    """The saved leaves of ``step`` (default: the latest) as numpy arrays by
    name, without a template (for comparing runs)."""
    step = self.manager.latest_step() if step is None else step
    flat = self.manager.restore(step, args=ocp.args.StandardRestore())
    return {k: np.asarray(v) for k, v in flat.items()}

  def _check_structure(self, step: int, meta: dict, template) -> None:
    fmt = meta.get("mrn_jax_format")
    if fmt is None:
      return  # written before the format was recorded: checked by orbax
    where = f"the checkpoint {self.directory}/{step}"
    if not isinstance(fmt, int) or fmt > FORMAT:
      raise CheckpointError(
          f"{where} has format {fmt!r}, newer than this mrn_jax's ({FORMAT}); "
          "resume it with the version that wrote it, or use a new workdir")
    saved, ours = meta["leaves"], describe(template)
    if saved == ours:
      return
    diffs = [f"{s[0]} {tuple(s[1])} {s[2]} there, {tuple(o[1])} {o[2]} here"
             for s, o in zip(saved, ours) if s != o][:3]
    if len(saved) != len(ours):
      diffs.insert(0, f"{len(saved)} leaves there, {len(ours)} here")
    raise CheckpointError(
        f"{where} does not match this run's state (another config, e.g. "
        "replay_capacity or network sizes, or another mrn_jax version): "
        + "; ".join(diffs) + ". Use a new workdir.")

  def restore(self, step: int, template):
    """The state of checkpoint ``step`` in ``template``'s structure, every
    leaf checked against the metadata's shape, dtype and checksum.

    Args:
      step: a step of :meth:`steps`.
      template: a state of the run (arrays, or ``jax.ShapeDtypeStruct``
        leaves); arrays give the restored leaves' placement.

    Returns:
      The restored state (``jax.Array`` leaves).

    Raises:
      CorruptCheckpoint: the checkpoint is damaged.
      CheckpointError: it belongs to another config or a newer version.
      Exception: any other failure of the read, as raised (an ``OSError``,
        a ``MemoryError``, ...).
    """
    where = f"the checkpoint {self.directory}/{step}"
    # Read directly: orbax only logs an unparseable file and carries on.
    try:
      with open(os.path.join(self.directory, str(step),
                             "_CHECKPOINT_METADATA"), encoding="utf-8") as f:
        meta = json.load(f).get("custom_metadata") or {}
    except FileNotFoundError:
      raise CorruptCheckpoint(f"{where} has no _CHECKPOINT_METADATA") from None
    except (ValueError, AttributeError) as e:  # not JSON, or not an object
      raise CorruptCheckpoint(f"{where}: _CHECKPOINT_METADATA does not "
                              f"parse ({_first_line(e)})") from None
    self._check_structure(step, meta, template)
    leaves, treedef = jax.tree.flatten(template)
    names = {f"leaf_{i:05d}": path for i, path in enumerate(
        jax.tree_util.keystr(p) for p, _ in
        jax.tree_util.tree_flatten_with_path(template)[0])}
    flat_template = _flat(template)
    crcs = meta.get("crc32")
    missing = [k for k in flat_template if crcs is not None and k not in crcs]
    if missing:
      raise CorruptCheckpoint(
          f"{where} lacks {len(missing)} of the leaves its metadata list "
          f"({missing[0]}, {names[missing[0]]}{', ...' if len(missing) > 1 else ''})")
    abstract = (jax.device_get(flat_template) if self._local else
                jax.tree.map(ocp.utils.to_shape_dtype_struct, flat_template))
    try:
      flat = self.manager.restore(step, args=ocp.args.StandardRestore(abstract))
    except ValueError as e:
      if "mrn_jax_format" not in meta and "do not match" in str(e):
        raise CheckpointError(
            f"{where} does not match this run's state (a changed config, e.g. "
            "replay_capacity or network sizes?); use a new workdir. Details: "
            f"{_first_line(e)}") from None
      if _is_damage(e):
        raise CorruptCheckpoint(f"{where}: {_first_line(e)}") from None
      raise
    absent = [k for k in flat_template if k not in flat]
    if absent:
      raise CorruptCheckpoint(f"{where} lacks the leaf {absent[0]} "
                              f"({names[absent[0]]})")
    if crcs is not None:
      bad = [k for k, v in flat.items() if _crc(v) != crcs.get(k)]
      if bad:
        raise CorruptCheckpoint(
            f"{where}: checksum mismatch in {len(bad)} arrays ({bad[0]}, "
            f"{names.get(bad[0], '?')}{', ...' if len(bad) > 1 else ''})")
    restored = [flat[f"leaf_{i:05d}"] if x.size > 0 else
                np.zeros(x.shape, x.dtype) for i, x in enumerate(leaves)]
    return jax.tree.unflatten(
        treedef, [_placed_like(r, x) for r, x in zip(restored, leaves)])

  def read_failure(self, step: int, error: Exception) -> CheckpointError:
    """The error that stops a restore of ``step`` which failed with
    ``error``, not damage (an I/O error, an out-of-memory, ...)."""
    return CheckpointError(
        f"reading the checkpoint {self.directory}/{step} failed "
        f"({type(error).__name__}: {_first_line(error)}); that is not damage "
        "(checksum, structure or format), so nothing was moved aside: fix "
        "the cause and relaunch")

  def _move_aside(self, step: int) -> str:
    src = os.path.join(self.directory, str(step))
    dst = os.path.join(self.directory, f"corrupt-{step}")
    n = 1
    while os.path.exists(dst):
      n += 1
      dst = os.path.join(self.directory, f"corrupt-{step}-{n}")
    os.rename(src, dst)
    self.manager.reload()
    return dst

  def restore_latest(self, template):
    """The newest undamaged checkpoint restored into ``template``'s
    structure, or ``None`` when there is none.

    Damaged ones (:class:`CorruptCheckpoint`) are moved aside, with a
    warning, and the previous one is tried.

    Raises:
      CheckpointError: a checkpoint of another config or version; any other
        failure of a read (its cause in the message), with nothing moved;
        no undamaged checkpoint left.
    """
    moved = []
    for step in sorted(self.manager.all_steps(), reverse=True):
      try:
        state = self.restore(step, template)
      except CorruptCheckpoint as e:
        dst = self._move_aside(step)
        moved.append(dst)
        self.warn(f"checkpoint {self.directory}/{step} is unreadable ({e}); "
                  f"moved to {dst}, trying the previous one")
        continue
      except CheckpointError:
        raise
      except Exception as e:  # pylint: disable=broad-except
        raise self.read_failure(step, e) from e
      self.restored_step = step
      return state
    if moved:
      raise CheckpointError(
          f"no readable checkpoint left in {self.directory} (moved aside: "
          f"{', '.join(moved)}); use a new workdir to start over")
    return None

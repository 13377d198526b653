"""The task registry: the only way to build an environment.

Every task follows MuJoCo Playground's ``MjxEnv`` interface. A task family
module calls :func:`register` at import time; :func:`make` builds the env from
its ``default_config()`` plus validated overrides and wraps it for training
(episode limit, truncation flag, vmap over ``num_envs``, auto-reset).

Ground truth is part of ``State``: ``state.reward`` is the true reward and
``state.metrics["success"]`` (where a task has one) the true success flag.
"""

from __future__ import annotations

import dataclasses
import importlib
from typing import Any, Callable, Optional

from ml_collections import config_dict

# Modules that register task families. A family added later (quadruped,
# Meta-world) appends its module here.
_FAMILY_MODULES = (
    "mrn_jax.envs.dmc",
    "mrn_jax.envs.probe",
    "mrn_jax.envs.quadruped",
    "mrn_jax.envs.metaworld",
)


@dataclasses.dataclass(frozen=True)
class TaskSpec:
  """How to build one registered task.

  Attributes:
    name: registry name, e.g. ``"walker_walk"``.
    env_class: callable ``(config) -> MjxEnv``.
    default_config: callable returning the task's ``ConfigDict``; it must
      hold ``episode_length`` and ``action_repeat``.
    family: ``"dmc"`` or ``"metaworld"``; selects per-family defaults.
  """

  name: str
  env_class: Callable[[config_dict.ConfigDict], Any]
  default_config: Callable[[], config_dict.ConfigDict]
  family: str


_TASKS: dict[str, TaskSpec] = {}
_ALIASES: dict[str, str] = {}
_loaded = False


def register(name: str, env_class, default_config, family: str,
             aliases: tuple[str, ...] = ()) -> None:
  """Adds a task to the registry (called by task family modules)."""
  if name in _TASKS and _TASKS[name].env_class is not env_class:
    raise ValueError(f"task {name!r} is already registered")
  _TASKS[name] = TaskSpec(name, env_class, default_config, family)
  for alias in aliases:
    _ALIASES[alias] = name


class MissingFamilyError(ImportError):
  """A task family module of :data:`_FAMILY_MODULES` is not installed."""


def _load_families() -> None:
  """Imports every task family module (each registers its tasks).

  Raises:
    MissingFamilyError: a family module is missing (an incomplete install),
      named in the message; its tasks would otherwise be "unknown".
  """
  global _loaded
  if _loaded:
    return
  for module in _FAMILY_MODULES:
    try:
      importlib.import_module(module)
    except ModuleNotFoundError as e:
      if e.name != module:  # a real missing dependency: its own message
        raise
      raise MissingFamilyError(
          f"the task family module {module} is missing, so its tasks are "
          "not registered; reinstall mrn_jax (pip install -e .)") from None
  _loaded = True


def list_tasks() -> list[str]:
  """Names of every registered task, sorted."""
  _load_families()
  return sorted(_TASKS)


def resolve_name(name: str) -> str:
  """Maps an alias (e.g. ``button-press-v2``) to its registry name."""
  _load_families()
  name = _ALIASES.get(name, name)
  if name not in _TASKS:
    raise ValueError(
        f"unknown task {name!r}; registered tasks: {', '.join(list_tasks())}")
  return name


def get_spec(name: str) -> TaskSpec:
  """The :class:`TaskSpec` of a registered task (aliases accepted)."""
  return _TASKS[resolve_name(name)]


def default_impl() -> str:
  """MJX implementation for the current backend.

  MJX's JAX implementation everywhere: it is the one that runs on CPU, and on
  GPU MuJoCo Warp may be absent. Override with ``make(..., impl="warp")``.
  """
  return "jax"


def task_config(name: str, **overrides) -> config_dict.ConfigDict:
  """The task's default config with ``overrides`` applied and checked."""
  spec = get_spec(name)
  config = spec.default_config()
  if "impl" in config and "impl" not in overrides:
    overrides = dict(overrides, impl=default_impl())
  unknown = sorted(set(overrides) - set(config.keys()))
  if unknown:
    raise ValueError(
        f"unknown override(s) {unknown} for task {spec.name!r}; valid keys: "
        f"{', '.join(sorted(config.keys()))}")
  with config.unlocked():
    for key, value in overrides.items():
      config[key] = value
  config.lock()
  return config


def lapack_safe_group_size(env, num_envs: int) -> int:
  """The largest divisor of ``num_envs`` whose batched MJX Cholesky (nv×nv,
  of the mass matrix and of Newton's Hessian) jaxlib 0.10.2 runs unsplit on
  CPU; ``num_envs`` on other backends and for envs without an MJX model."""
  import jax  # pylint: disable=import-outside-toplevel
  from mrn_jax import lapack_check  # pylint: disable=import-outside-toplevel

  if jax.default_backend() != "cpu":
    return num_envs
  try:
    nv = int(env.mj_model.nv)
  except NotImplementedError:  # pure-JAX tasks (the probe)
    return num_envs
  limit = lapack_check.max_unsplit_batch(lapack_check.cholesky_cost(nv))
  return max(d for d in range(1, num_envs + 1)
             if num_envs % d == 0 and d <= limit)


def make(name: str, num_envs: Optional[int] = None, *, auto_reset: bool = True,
         reset_shared_axes: tuple[str, ...] = (), **overrides):
  """Builds a registered task.

  Args:
    name: a name from :func:`list_tasks` (or an alias).
    num_envs: number of environments stepped in one ``vmap``; ``None`` returns
      a single (unbatched) env with the episode wrapper only.
    auto_reset: reset finished episodes inside ``step`` (batched envs only).
    reset_shared_axes: names of enclosing ``vmap`` axes (the trainer's seed
      axis) the auto-reset decision is shared over, so its ``cond`` stays a
      ``cond`` under that vmap (``wrappers.AutoResetWrapper``).
    **overrides: values replacing fields of the task's ``default_config()``.

  Returns:
    An ``MjxEnv``. Batched: ``reset(rng)`` takes one key and returns states
    with a leading ``num_envs`` axis; ``step(state, action)`` takes actions of
    shape ``(num_envs, action_size)``. ``state.info["truncation"]`` is 1 where
    the episode hit its time limit; ``state.info["terminal_obs"]`` is the last
    observation of an episode that was just auto-reset.
  """
  # Imported here: wrappers import nothing from the registry.
  from mrn_jax.envs import wrappers

  if num_envs is not None and (not isinstance(num_envs, int) or num_envs < 1):
    raise ValueError(f"num_envs must be a positive int, got {num_envs!r}")
  spec = get_spec(name)
  config = task_config(spec.name, **overrides)
  env = spec.env_class(config)
  env = wrappers.EpisodeWrapper(env, int(config.episode_length),
                                int(config.action_repeat))
  if num_envs is None:
    return env
  env = wrappers.VmapWrapper(env, num_envs, lapack_safe_group_size(env,
                                                                   num_envs))
  if auto_reset:
    env = wrappers.AutoResetWrapper(env, reset_shared_axes)
  return env


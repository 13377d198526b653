"""One persistent XLA compilation cache for the whole test run, and XLA's
LLVM back end without its optimisations.

Most of the suite's time is XLA compiling MJX programs, and many tests (in
several files, in both xdist workers, and a run relaunched within a test)
compile the same ones. The controller makes one temporary cache directory
and the workers inherit it through ``MRN_TEST_XLA_CACHE``; a program that
took at least half a second to compile is compiled once per run. Cached
executables are the ones XLA built, so results do not change (the
bit-identity tests still compare runs bit for bit).

The suite's programs are compiled with ``--xla_backend_optimization_level=0``
(unless ``XLA_FLAGS`` sets the level): nearly all of them run for a few
steps, and LLVM's optimisation passes took about half of their compile
time (a tiny trainer's test: 92 s of CPU at the default level, 41 s
without). The flag goes into ``XLA_FLAGS`` before any JAX backend starts,
so the workers and every subprocess a test starts compile the same way. A
program that runs long enough to pay for the passes asks for them with
``OPTIMIZED`` (``jax.jit(..., compiler_options=OPTIMIZED)``).
"""

import os
import shutil
import tempfile

import jax
import jax.extend
import pytest

from mrn_jax import xla_flags

OPTIMIZED = {"xla_backend_optimization_level": 2}  # XLA's default level
xla_flags.apply(os.environ, {"--xla_backend_optimization_level": "0"})


def xla_flags_with_devices(count: int) -> str:
  """This run's ``XLA_FLAGS`` (its optimisation level) and ``count`` host
  devices, for a subprocess."""
  return " ".join(filter(None, [
      os.environ.get("XLA_FLAGS"),
      f"--xla_force_host_platform_device_count={count}"]))


def equations(jaxpr):
  """Every equation of a jaxpr (open or closed), those of its sub-jaxprs
  (scan, cond, pjit bodies...) included."""
  for eqn in getattr(jaxpr, "jaxpr", jaxpr).eqns:
    yield eqn
    for sub in jax.extend.core.jaxprs_in_params(eqn.params):
      yield from equations(sub)


def primitive_names(jaxpr) -> set[str]:
  """The names of the primitives anywhere in a jaxpr (:func:`equations`)."""
  return {eqn.primitive.name for eqn in equations(jaxpr)}


CACHE_ENV = "MRN_TEST_XLA_CACHE"
CACHE_PREFIX = "mrn_jax_test_xla_cache_"
_made_here = []  # the cache this process made, removed when the run ends


def pytest_configure(config):
  del config
  cache = os.environ.get(CACHE_ENV)
  if not cache:  # the controller (or a run without xdist): a fresh cache
    cache = tempfile.mkdtemp(prefix=CACHE_PREFIX)
    os.environ[CACHE_ENV] = cache  # the xdist workers inherit it
    _made_here.append(cache)
  jax.config.update("jax_compilation_cache_dir", cache)
  jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)


def pytest_unconfigure(config):
  del config
  if _made_here:  # tens of MB of executables per run
    shutil.rmtree(_made_here.pop(), ignore_errors=True)
    os.environ.pop(CACHE_ENV, None)


@pytest.fixture(scope="session")
def seeds_runs():
  """tests/test_seeds.py's two MRN probe runs (2 seeds in one program, and
  the second seed alone), shared with tests/test_devices.py (the same
  xdist group, so one worker builds them once)."""
  import test_seeds  # pylint: disable=import-outside-toplevel
  return test_seeds.make_runs()

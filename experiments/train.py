"""Command-line entry: ``mrn-train --config <file>:<arg> --workdir <dir>``.

With no arguments it runs the demo: a short MRN run with the oracle teacher on
a small cheetah_run config (``mrn.py:demo``), written to ``runs/demo``.

Examples::

  mrn-train
  mrn-train --config experiments/configs/sac.py:cheetah_run \
      --config.num_train_steps=20000 --workdir runs/x
  mrn-train --config experiments/configs/mrn.py:walker_walk \
      --config.reward.teacher=mistake --config.reward.feed_type=2

Exit codes: 0 done; 1 a NaN/Inf stopped the run (the last good checkpoint is
kept); 2 bad input or a machine that cannot run it (config, flags, workdir,
checkpoint, label file, a taken ``human.port``, an unreachable coordinator,
no off-screen renderer), in one line and before compiling, or a person's
pairs that could not be rendered (after a checkpoint; the labels given are
kept); 3 (``--distributed``) another process stopped, named in the message,
and this one stopped with a checkpoint at its next chunk boundary; 75 the
watchdog found a stalled call (stacks in ``<workdir>/stall-<step>.txt``;
relaunch to resume); 130/143 SIGINT/SIGTERM, after a checkpoint at the next
chunk boundary (relaunch to resume). ``--verbosity=0`` shows the INFO logs
of orbax/absl/JAX that are hidden by default.
"""

import os
import sys

from absl import app, flags, logging
from ml_collections import config_flags

_CONFIGS = os.path.join(os.path.dirname(os.path.abspath(__file__)), "configs")
DEMO_CONFIG = os.path.join(_CONFIGS, "mrn.py") + ":demo"

_CONFIG = config_flags.DEFINE_config_file(
    "config", DEMO_CONFIG, "experiment config file (path:arg)",
    lock_config=True)
_WORKDIR = flags.DEFINE_string("workdir", "runs/demo",
                               "run directory (resumed if it has checkpoints)")
_DISTRIBUTED = flags.DEFINE_bool(
    "distributed", False, "join a multi-process run with "
    "jax.distributed.initialize (coordinator, process count and id from the "
    "cluster's environment, e.g. Slurm, unless given below); process i "
    "trains its share of num_seeds in <workdir>/process_<i>")
_COORDINATOR = flags.DEFINE_string(
    "coordinator", "", "host:port of process 0 (implies --distributed)")
_NUM_PROCESSES = flags.DEFINE_integer("num_processes", 0,
                                      "processes in the run (0: from the "
                                      "environment)")
_PROCESS_ID = flags.DEFINE_integer("process_id", -1, "this process's id "
                                   "(-1: from the environment)")
_COORDINATOR_TIMEOUT = flags.DEFINE_float(
    "coordinator_timeout", 300.0, "seconds to wait for the coordinator and "
    "the other processes to join; also how long a failed process waits for "
    "the others to stop")
_CACHE = flags.DEFINE_string(
    "compilation_cache", os.path.expanduser("~/.cache/mrn_jax/xla"),
    "persistent XLA compilation cache directory ('' disables it)")


def _parse_flags(argv):
  """absl's flag parsing, with bad flags reported in one line (exit 2)."""
  try:
    rest = flags.FLAGS(argv)
    _ = _CONFIG.value.algo  # a config file that failed to load raises here
  except flags.Error as e:
    lines = [line.strip() for line in str(e).splitlines() if line.strip()]
    _fail(" ".join(lines[:1] + lines[-1:] if len(lines) > 1 else lines), 2)
  except (OSError, ValueError, TypeError) as e:
    lines = [line.strip() for line in str(e).splitlines() if line.strip()]
    _fail(f"--config: {' '.join(lines[-3:])}", 2)
  except (KeyError, AttributeError) as e:  # an override of a missing field
    name = str(e).strip("'\"")
    bad = [a for a in argv if a.startswith("--config.") and
           a.split("=", 1)[0].split(".")[-1] == name]
    _fail(f"unknown config field {name!r} in {bad[0] if bad else '--config'}"
          " (a --config.<field> flag can only set fields the config file "
          "defines)", 2)
  if len(rest) > 1:
    _fail(f"unexpected arguments: {rest[1:]}", 2)
  return rest


def _run(argv):
  del argv  # checked by _parse_flags
  if not flags.FLAGS["verbosity"].present:
    # absl turns its default (warning) into info after parsing; keep the
    # console to our own lines unless --verbosity=0 (or 1) asks for more.
    logging.set_verbosity(logging.WARNING)
  import jax
  if _CACHE.value:
    jax.config.update("jax_compilation_cache_dir", _CACHE.value)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)
  from mrn_jax import config as config_lib, hosts
  config, workdir = _CONFIG.value, _WORKDIR.value
  if not (_DISTRIBUTED.value or _COORDINATOR.value):
    code, message, final = _train(config, workdir)  # train() validates
    _exit(code, message, config, final, workdir)
    return
  try:  # before connecting, so a bad config fails at once in every process
    config_lib.validate(config)
  except config_lib.ConfigError as e:
    _fail(e, 2)
  try:
    process, num_processes = hosts.initialize(
        _COORDINATOR.value, _NUM_PROCESSES.value, _PROCESS_ID.value,
        _COORDINATOR_TIMEOUT.value)
  except hosts.HostsError as e:
    _fail(e, 2)
  code, message, final = 2, None, None
  try:
    config = hosts.process_config(config, process, num_processes)
  except ValueError as e:
    message = str(e)
  else:
    workdir = hosts.process_workdir(workdir, process, num_processes)
    print(f"mrn_jax: process {process} of {num_processes}: seeds "
          f"{config.seed}-{config.seed + config.num_seeds - 1}", flush=True)
    code, message, final = _train(config, workdir, hosts.failed_peer,
                                  catch_all=True)
  failure = hosts.finish(code, message or "done",
                         None if code == 0 else _COORDINATOR_TIMEOUT.value)
  if code == 0 and failure:
    code, message = 3, (f"{failure}; this process's seeds are done, in "
                        f"{workdir}")
  _exit(code, message, config, final, workdir)
  if process == 0 and num_processes > 1:
    print(f"mrn_jax: all {num_processes} processes are done; runs in "
          f"{_WORKDIR.value}/process_*", flush=True)


def _train(config, workdir, stop_when=None, catch_all=False):
  """Runs ``train.train``; returns ``(exit code, message, final metrics)``,
  the message (one line) being ``None`` when the run is done.

  With ``catch_all`` any other exception is exit 1 with its traceback on
  stderr (the other processes of a distributed run must hear of it)."""
  import jax
  from mrn_jax import checkpoint, config as config_lib, logger, render, train
  from mrn_jax.rl import networks
  try:  # a bad dtype is reported by train() below, in one line
    dtype = networks.resolve_matmul_dtype(config.sac.matmul_dtype)
    dtype = "float32" if dtype is None else jax.numpy.dtype(dtype).name
  except (KeyError, ValueError, TypeError):
    dtype = repr(config.sac.matmul_dtype)
  try:  # a bad algo is reported by train() below, in one line
    on_policy = config_lib.algorithm(config).on_policy
  except (KeyError, AttributeError):
    on_policy = True
  ratio = ("" if on_policy else
           f", update-to-data ratio {config.get('update_to_data')}")
  print(f"mrn_jax: {config.algo} on {config.task}, {config.num_train_steps} "
        f"steps, {dtype} matmuls (sac.matmul_dtype={config.sac.matmul_dtype})"
        f"{ratio}, workdir {workdir}", flush=True)
  try:
    return 0, None, train.train(config, workdir, stop_when=stop_when)
  except (config_lib.ConfigError, logger.RunDirError,
          checkpoint.CheckpointError, render.RenderError,
          train.LabellingFailed) as e:
    return 2, str(e), None  # bad input, found before compiling
  except train.NonFiniteError as e:
    return 1, str(e), None
  except train.Interrupted as e:
    return 128 + e.signum, str(e), None  # 130 SIGINT, 143 SIGTERM
  except train.Stopped as e:
    return 3, str(e), None
  except Exception as e:  # pylint: disable=broad-except
    if not catch_all:
      raise
    import traceback
    traceback.print_exc()
    return 1, f"{type(e).__name__}: {e}", None


def _exit(code: int, message, config, final, workdir) -> None:
  """Prints the summary (code 0) or the one line of a failure, and exits
  with ``code`` unless it is 0."""
  from mrn_jax import summary
  if code == 0:
    print(summary.format_summary(config, final, workdir), flush=True)
    return
  if code in (130, 143):  # a requested stop, not an error
    print(f"mrn_jax: {message}", file=sys.stderr, flush=True)
    sys.exit(code)
  _fail(message, code)


def _fail(error, code: int):
  print(f"error: {error}", file=sys.stderr, flush=True)
  sys.exit(code)


def main():
  app.run(_run, flags_parser=_parse_flags)


if __name__ == "__main__":
  main()

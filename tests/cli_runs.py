"""``mrn-train`` run in the test's own process (no new interpreter, and the
test's compiled programs stay warm)."""

import contextlib
import io
import os
import sys


def run_cli(*args):
  """``mrn-train args`` in this process: ``(exit code, stdout, stderr)``.

  The console script is ``experiments.train.main``; absl's flags are reset
  first (and the ``--config.<field>`` flags that loading a config file
  defines are removed), so each call parses its arguments as a fresh launch.
  """
  from absl import flags
  from experiments import train as cli
  for name in [n for n in flags.FLAGS if n.startswith("config.")]:
    delattr(flags.FLAGS, name)
  flags.FLAGS.unparse_flags()
  out, err = io.StringIO(), io.StringIO()
  argv, sys.argv = sys.argv, ["mrn-train", *args]
  try:
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
      cli.main()
    code = 0
  except SystemExit as e:
    code = 0 if e.code is None else e.code  # sys.exit() is success
  finally:
    sys.argv = argv
  return code, out.getvalue(), err.getvalue()


def cache_flag() -> str:
  """``--compilation_cache=`` the test run's shared XLA cache
  (tests/conftest.py), for runs in this process or in subprocesses."""
  return "--compilation_cache=" + os.environ.get("MRN_TEST_XLA_CACHE", "")

"""The suite's own layout: what keeps it within its time."""

import glob
import os
import subprocess
import sys

import conftest

HERE = os.path.dirname(os.path.abspath(__file__))


def test_every_file_with_module_fixtures_stays_on_one_worker():
  """``--dist loadgroup`` hands a file's tests to both xdist workers unless
  the file has an ``xdist_group`` mark; then each worker builds the file's
  module-scoped fixtures (a trainer, a compiled rollout) once more."""
  unmarked = []
  for path in sorted(glob.glob(os.path.join(HERE, "test_*.py"))):
    with open(path) as f:
      text = f.read()
    if 'scope="module"' in text and "xdist_group" not in text:
      unmarked.append(os.path.basename(path))
  assert not unmarked, f"module-scoped fixtures but no xdist_group: {unmarked}"


def test_the_run_removes_its_compilation_cache(tmp_path):
  """The run's persistent XLA cache (conftest.py) is a temporary directory
  of tens of MB; the process that made it removes it when the run ends."""
  env = {k: v for k, v in os.environ.items() if k != conftest.CACHE_ENV}
  env["TMPDIR"] = str(tmp_path)
  out = subprocess.run(
      [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
       os.path.join(HERE, "test_suite_layout.py"),
       "-k", "stays_on_one_worker"],
      cwd=os.path.dirname(HERE), env=env, capture_output=True, text=True,
      timeout=300)
  assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
  assert "1 passed" in out.stdout, out.stdout[-2000:]
  assert not glob.glob(str(tmp_path / f"{conftest.CACHE_PREFIX}*"))

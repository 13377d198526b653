"""The suite's own layout: what keeps it within its time."""

import glob
import os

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

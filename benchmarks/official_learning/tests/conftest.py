"""The adapter's tests run with ``shims/`` first on the path, as the harness
runs the official scripts (``harness.py test`` sets PYTHONPATH; this makes a
bare ``pytest`` in the venv work too)."""

import os
import sys

SHIMS = os.path.join(os.path.dirname(os.path.dirname(
    os.path.abspath(__file__))), "shims")
if SHIMS not in sys.path:
  sys.path.insert(0, SHIMS)
os.environ["MUJOCO_GL"] = "disable"
import sitecustomize  # noqa: E402,F401  the metaworld.envs.mujoco finder

#!/usr/bin/env bash
# The official MRN scripts' venv, in one command: torch, dm-control 1.0.28,
# metaworld 3.1.1 (mujoco 3.3.0), hydra 0.11 and the scripts' other imports
# (requirements.txt), then the adapter's tests in it.
# Usage: bash benchmarks/official_learning/setup.sh [VENV]   (default .venv-official)
# PYTHON picks the interpreter (default python3; tested with 3.11).
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
venv="${1:-$(cd "$here/../.." && pwd)/.venv-official}"
"${PYTHON:-python3}" -m venv "$venv"
"$venv/bin/pip" install --quiet -r "$here/requirements.txt"
"$venv/bin/python" -W ignore -c "import torch, mujoco, dm_control, metaworld, hydra; print('official venv ready:', '$venv', 'torch', torch.__version__, 'mujoco', mujoco.__version__)"
"$venv/bin/python" "$here/harness.py" test --venv "$venv"

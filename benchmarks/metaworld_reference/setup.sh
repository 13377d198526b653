#!/usr/bin/env bash
# The reference venv: Farama metaworld 3.1.1 (which pins mujoco 3.3.0) in a
# venv of its own, beside the project's environment (mujoco 4.x with MJX).
# Usage: bash benchmarks/metaworld_reference/setup.sh [VENV]   (default .venv-metaworld)
set -euo pipefail
venv="${1:-$(cd "$(dirname "$0")/../.." && pwd)/.venv-metaworld}"
python3 -m venv "$venv"
"$venv/bin/pip" install --quiet "metaworld==3.1.1" packaging
"$venv/bin/python" -c "import metaworld, mujoco; print('reference venv ready:', '$venv', 'mujoco', mujoco.__version__)"

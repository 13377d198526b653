#!/usr/bin/env bash
# The accelerator benchmark (benchmarks/gpu.py) under an 8-minute limit:
#   bash benchmarks/gpu.sh [OUT.json]
# from the repository root, after installing as the README says.
set -euo pipefail
cd "$(dirname "$0")/.."
out="${1:-gpu.json}"
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader 2>/dev/null || true
timeout 480 python benchmarks/gpu.py --out "$out"
echo "results in $out"

#!/usr/bin/env bash
# The prepared GPU check: gradient updates/s of a state and an image task and whole-loop env steps/s on CUDA,
# in about 3 minutes (at most 5). Writes gpu_check.json to $OUT (the device tool's folder) or benchmarks/results.
set -euo pipefail
cd "$(dirname "$0")/.."
python -c "import sb3_contrastive" 2>/dev/null || pip install -q -e ".[benchmarks]"
nvidia-smi --query-gpu=name,memory.total --format=csv || true
timeout 290 python -m benchmarks.gpu_check --device cuda --seconds 20 --out "${OUT:-benchmarks/results}/gpu_check.json"

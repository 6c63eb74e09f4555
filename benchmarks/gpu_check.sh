#!/usr/bin/env bash
# GPU check (docs/benchmarks.md, "Speed paths"): trains each image agent for a few hundred updates on one device and
# prints updates/s and env steps/s per agent (one JSON line each), then the before/after pairs of the speed paths
# on the corridor. A few minutes on a GPU; `--device cpu --updates 20` is the dry run of the same commands.
# Usage: benchmarks/gpu_check.sh [--device cuda|cuda:N|cpu] [--updates N] [--threads N]
set -euo pipefail
device=cuda
updates=300
threads=1
while [[ $# -gt 0 ]]; do
  case $1 in
    --device) device=$2; shift 2 ;;
    --updates) updates=$2; shift 2 ;;
    --threads) threads=$2; shift 2 ;;
    -h|--help) sed -n '2,5p' "$0"; exit 0 ;;
    *) echo "unknown argument: $1" >&2; exit 2 ;;
  esac
done
py=${PYTHON:-.venv/bin/python}
cd "$(dirname "$0")/.."
if [[ $device == cuda* ]]; then
  $py -c "import sys, torch; sys.exit(0 if torch.cuda.is_available() else 1)" \
    || { echo "torch sees no CUDA device: run with --device cpu for a dry run" >&2; exit 1; }
  $py -c "import torch; print('# device:', torch.cuda.get_device_name(0), 'torch', torch.__version__)"
fi
common=(--device "$device" --threads "$threads" --steps "$updates")
echo "# every image agent, $updates timed env steps each (after learning_starts = 100 random steps)"
$py benchmarks/bench_speedups.py --case agents "${common[@]}"
echo "# speed paths before/after on the corridor"
$py benchmarks/bench_speedups.py --case corridor-train "${common[@]}"
$py benchmarks/bench_speedups.py --case corridor-eval --device "$device" --threads "$threads" \
  --steps $((updates * 2))

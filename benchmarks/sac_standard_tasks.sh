#!/usr/bin/env bash
# SAC correctness check on standard tasks: Pendulum-v1 (20k steps) and CartPole-v1 (discrete SAC), 3 seeds.
# Usage: benchmarks/sac_standard_tasks.sh [OUT_DIR]   (results summarised by benchmarks/summarize_runs.py)
set -euo pipefail
out=${1:-runs/bench-sac}
ssoc=${SSOC:-.venv/bin/ssoc}
for seed in 0 1 2; do
  $ssoc train --preset pendulum --seed $seed --out "$out/pendulum-s$seed" --set threads=1 --no-progress
done
for seed in 0 1 2; do
  $ssoc train --preset cartpole --seed $seed --out "$out/cartpole-s$seed" --set threads=1 --no-progress
done

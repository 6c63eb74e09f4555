#!/usr/bin/env bash
# SAC correctness check on standard tasks (docs/benchmarks.md): Pendulum-v1 (20k steps, evaluated on 50 fixed
# test episodes) and CartPole-v1 (discrete SAC, 50k steps), 3 seeds each, one torch thread per run.
# Usage: benchmarks/sac_standard_tasks.sh [OUT_DIR]
# Reference for Pendulum: .venv/bin/python benchmarks/sb3_pendulum_reference.py --seeds 0 1 2 --episodes 50
set -euo pipefail
out=${1:-runs/bench-sac}
ssoc=${SSOC:-.venv/bin/ssoc}
for seed in 0 1 2; do
  $ssoc train --preset pendulum --seed $seed --out "$out/pendulum-s$seed" --set threads=1 --no-progress
  $ssoc eval "$out/pendulum-s$seed" --episodes 50
done
for seed in 0 1 2; do
  $ssoc train --preset cartpole --seed $seed --out "$out/cartpole-s$seed" --set threads=1 --no-progress
done

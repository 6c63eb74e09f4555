#!/usr/bin/env bash
# gamma_beta on fresh rays-corridor seeds (docs/results.md, "Rays, eight fresh seeds" and its replication): train
# `corridor-rays-random-anchored` per seed and gamma_beta, one torch thread each, then the option-prefix table
# (20 starts, policy mean) of every run, and one summary table over them. Finished runs are skipped, so an
# interrupted call continues where it stopped. 4-10 min per run on one core here.
# Usage: benchmarks/research/rays_gamma_beta_seeds.sh [OUT_DIR] [SEEDS] [GAMMA_BETAS]
#   e.g. benchmarks/research/rays_gamma_beta_seeds.sh runs/comp/replicate-gb "23 24 25 26 27 28" "0.95 0.97"
set -euo pipefail
out=${1:-runs/comp/replicate-gb}
seeds=${2:-"23 24 25 26 27 28"}
gammas=${3:-"0.95 0.97"}
ssoc=${SSOC:-.venv/bin/ssoc}
py=${PYTHON:-.venv/bin/python}
files=()
for seed in $seeds; do
  for gb in $gammas; do
    tag=gb${gb/./}
    run="$out/$tag/seed$seed"
    [ -f "$run/summary.json" ] || $ssoc train --preset corridor-rays-random-anchored --seed "$seed" --set threads=1 \
      --set gamma_beta="$gb" --out "$run" --no-progress
    json="$out/$tag-seed$seed-prefixes.json"
    [ -f "$json" ] || $py benchmarks/ssoc_option_prefixes.py "$run" --episodes 20 --actions mean --json "$json"
    files+=("$json")
  done
done
$py benchmarks/research/option_prefix_summary.py "${files[@]}" --actions mean

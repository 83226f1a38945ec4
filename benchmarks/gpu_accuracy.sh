#!/usr/bin/env bash
# GPU points of the speed-accuracy chart (issue 3): the accuracy sweep at GPU resolutions, and the DFSPH
# hydrostatic validation. Results go to $OUT/gpu; merge them into docs/ with
#   python benchmarks/merge_accuracy.py $OUT/gpu/accuracy.json
set -uo pipefail
OUT=${OUT:-/tmp/out}
mkdir -p "$OUT/gpu"
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv | tee "$OUT/gpu/gpu.txt"
python3 -m sphere_newton.cli validate hydrostatic --method dfsph --device cuda:0 --particles 8192 --json \
  > "$OUT/gpu/validate_hydrostatic_dfsph.txt" 2>&1
tail -c 400 "$OUT/gpu/validate_hydrostatic_dfsph.txt"
python3 -m sphere_newton.cli bench accuracy --device cuda:0 --out "$OUT/gpu" ${BENCH_ARGS:-} 2>&1 | tail -40

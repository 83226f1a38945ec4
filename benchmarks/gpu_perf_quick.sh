#!/usr/bin/env bash
# GPU machine, after .gpu/b/install.sh: the Cube at 125k, WCSPH, the committed solver against the working
# copy in perfpkg/ (striped reductions, the 'sorted' neighbour search), same call, same card.
set -u
OUT=${OUT:-/tmp/out}
nvidia-smi --query-gpu=name --format=csv,noheader | tee "$OUT/card.txt"
timeout 170 python3 benchmarks/bench_cube.py --device cuda:0 --methods wcsph --frames 30 --out "$OUT/perf_base" \
  > "$OUT/perf_base.txt" 2>&1; tail -4 "$OUT/perf_base.txt"
timeout 250 python3 perfpkg/benchmarks/bench_cube.py --device cuda:0 --methods wcsph,dfsph --variants hashgrid,sorted \
  --captures 1 --frames 30 --out "$OUT/perf_new" > "$OUT/perf_new.txt" 2>&1; tail -6 "$OUT/perf_new.txt"

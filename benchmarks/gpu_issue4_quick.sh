#!/usr/bin/env bash
# GPU machine (after .gpu/b/install.sh): the committed solver's Cube baseline and the perfpkg/ working copy's
# variants, kernel profile and BVH comparison, in one call on one card.
set -u
OUT=${OUT:-/tmp/out}
nvidia-smi --query-gpu=name --format=csv,noheader | tee "$OUT/card.txt"
timeout 200 python3 benchmarks/bench_cube.py --device cuda:0 --methods wcsph --frames 30 --out "$OUT/base" \
  > "$OUT/base.txt" 2>&1; grep -i "steps/s" "$OUT/base.txt"
timeout 240 python3 perfpkg/benchmarks/gpu_perf.py --device cuda:0 --out "$OUT/perf.json" --methods wcsph \
  --variants hashgrid sorted --profile > "$OUT/perf.txt" 2>&1; cat "$OUT/perf.txt" | grep -v Module | tail -24
timeout 90 python3 perfpkg/benchmarks/bench_bvh.py --device cuda:0 --out "$OUT/bvh.json" 2>&1 | grep -v Module | tail -4

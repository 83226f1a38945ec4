#!/usr/bin/env bash
# GPU machine (after .gpu/b/install.sh): the Cube at 125k, WCSPH, both neighbour-search variants graph-captured,
# with a kernel profile, and the BVH-versus-hash comparison, in one call on one card.
set -u
OUT=${OUT:-/tmp/out}
nvidia-smi --query-gpu=name --format=csv,noheader | tee "$OUT/card.txt"
timeout 300 python3 -m sphere_newton.cli bench performance --device cuda:0 --out "$OUT" --methods wcsph dfsph \
  --variants hashgrid sorted --profile > "$OUT/perf.txt" 2>&1; grep -v Module "$OUT/perf.txt" | tail -30
timeout 90 python3 benchmarks/bench_bvh.py --device cuda:0 --out "$OUT/bvh.json" 2>&1 | grep -v Module | tail -4

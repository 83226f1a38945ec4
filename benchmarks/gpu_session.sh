#!/usr/bin/env bash
# One GPU-machine session (see ../shared/gpu/README.md): throughput of the Cube scene and the validation
# cases at GPU resolutions. Results go to $OUT (copied into docs/ by hand, with the card named).
set -euo pipefail
OUT=${OUT:-docs}
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv | tee "$OUT/gpu.txt"
python3 benchmarks/bench_cube.py --device cuda:0 --particles 125000 --frames 60 --out "$OUT"
python3 benchmarks/validate_resolutions.py --device cuda:0 --out "$OUT/validation_runs_gpu.json" \
  --runs "${RUNS:-dambreak:wcsph:8000,dambreak:wcsph:32768,dambreak:pcisph:32768,hydrostatic:wcsph:8192,hydrostatic:pcisph:8192,dambreak:wcsph:131072}"

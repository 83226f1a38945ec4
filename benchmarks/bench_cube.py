# SPDX-License-Identifier: Apache-2.0
"""Cube scene throughput (steps/s), graph-captured and not, beside the seed's 691.

Run on the GPU machine:  python benchmarks/bench_cube.py --device cuda:0 --particles 125000 --out docs
Writes ``performance_cube.csv`` and appends records to ``performance.json`` in ``--out``. A "step" is one
solver substep (one CFL time step), as in the seed's figure; frames are 1/60 s of simulated time. The timing
itself is :func:`sphere_newton.bench.performance.bench_scene` (also behind ``sphere-newton bench performance``);
this script adds the uncaptured baseline beside each captured run.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

import warp as wp

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sphere_newton.bench.performance import SEED_STEPS_PER_SECOND, bench_scene  # noqa: E402


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--device", default=None)
    p.add_argument("--particles", type=int, default=125_000)
    p.add_argument("--frames", type=int, default=60)
    p.add_argument("--warmup", type=int, default=5)
    p.add_argument("--methods", default="wcsph,pcisph")
    p.add_argument("--variants", default="hashgrid", help="neighbour searches (SPHConfig.neighbor_search)")
    p.add_argument("--captures", default="0,1", help="1: graph-captured, 0: not")
    p.add_argument("--out", default="docs")
    args = p.parse_args(argv)
    device = args.device or str(wp.get_device())
    rows = []
    for method, variant, capture in [(m, v, c == "1") for m in args.methods.split(",")
                                     for v in args.variants.split(",") for c in args.captures.split(",")]:
        try:
            r = bench_scene("cube", method, args.particles, device, variant, capture, args.frames, args.warmup)
        except Exception as e:  # noqa: BLE001 - report and go on with the other variants
            print(f"{method} {variant} capture={capture}: failed: {type(e).__name__}: {e}", flush=True)
            continue
        r.pop("_scene")
        r["command"] = "python benchmarks/bench_cube.py " + " ".join(sys.argv[1:])
        rows.append(r)
        print(f"{r['card']:>24} {method:>7} {r['variant']:>15} {r['particles']:>8} particles "
              f"{r['steps_per_second']:10.1f} steps/s {r['particle_steps_per_second'] / 1e9:7.3f} G p-steps/s "
              f"({r['substeps_per_frame']:.1f} steps/frame, {r['neighbours_mean']:.1f} neighbours)", flush=True)
    print(f"{'seed SPHere (RX 7900 GRE)':>24} {'wcsph':>7} {'published':>15} {125000:>8} particles "
          f"{SEED_STEPS_PER_SECOND['cube']:10.1f} steps/s")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if not rows:
        return 1
    with open(out / "performance_cube.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    perf = out / "performance.json"
    records = json.loads(perf.read_text()) if perf.exists() else []
    perf.write_text(json.dumps(records + rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())

# SPDX-License-Identifier: Apache-2.0
"""Cube scene throughput (steps/s) for WCSPH and PCISPH, graph-captured and not, beside the seed's 691.

Run on the GPU machine:  python benchmarks/bench_cube.py --device cuda:0 --particles 125000 --out docs
Writes ``performance_cube.csv`` and appends records to ``performance.json`` in ``--out``. A "step" is one
solver substep (one CFL time step), as in the seed's figure; frames are 1/60 s of simulated time.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from pathlib import Path

import numpy as np
import warp as wp

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sphere_newton.scene import make_scene  # noqa: E402

SEED_STEPS_PER_SECOND = 691.0  # SPHere (LuisaCompute), Cube 125k, WCSPH, RX 7900 GRE


def card_name(device: str) -> str:
    d = wp.get_device(device)
    return d.name if d.is_cuda else "CPU"


def neighbours_mean(scene) -> float:
    x = scene.state.particle_q.numpy()
    h = scene.fluid.support_radius
    sample = x[:: max(1, len(x) // 2000)]
    counts = [int((np.linalg.norm(x - p, axis=1) < h).sum()) - 1 for p in sample]
    return float(np.mean(counts))


def bench(method: str, particles: int, device: str, capture: bool, frames: int, warmup: int,
          variant: str = "hashgrid") -> dict:
    scene = make_scene("cube", particles=particles, method=method, device=device, capture=capture,
                       neighbor_search=variant)
    fluid = scene.fluid
    for _ in range(warmup):
        scene.stepper.step()
    wp.synchronize_device(device)
    s0 = fluid.diagnostics()["substeps_total"]
    t0 = time.perf_counter()
    for _ in range(frames):
        scene.stepper.step()
    wp.synchronize_device(device)
    wall = time.perf_counter() - t0
    d = fluid.diagnostics()
    substeps = d["substeps_total"] - s0
    n = fluid.fluid_count
    sps = substeps / wall
    return {
        "card": card_name(device),
        "scene": "cube",
        "method": method,
        "variant": variant + ("+graph" if capture else ""),
        "particles": n,
        "neighbours_mean": neighbours_mean(scene),
        "frames": frames,
        "substeps": substeps,
        "substeps_per_frame": substeps / frames,
        "pressure_iterations_last_step": d["iterations_step"],
        "wall_seconds": wall,
        "steps_per_second": sps,
        "frames_per_second": frames / wall,
        "particle_steps_per_second": sps * n,
        "particles_lost": d["particles_lost"],
        "command": "python benchmarks/bench_cube.py " + " ".join(sys.argv[1:]),
    }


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
        if True:
            try:
                r = bench(method, args.particles, device, capture, args.frames, args.warmup, variant)
            except Exception as e:  # report and go on with the other variants
                print(f"{method} capture={capture}: failed: {type(e).__name__}: {e}", flush=True)
                continue
            rows.append(r)
            print(f"{r['card']:>24} {method:>7} {r['variant']:>15} {r['particles']:>8} particles "
                  f"{r['steps_per_second']:10.1f} steps/s {r['particle_steps_per_second'] / 1e9:7.3f} G p-steps/s "
                  f"({r['substeps_per_frame']:.1f} steps/frame, {r['neighbours_mean']:.1f} neighbours)", flush=True)
    print(f"{'seed SPHere (RX 7900 GRE)':>24} {'wcsph':>7} {'published':>15} {125000:>8} particles "
          f"{SEED_STEPS_PER_SECOND:10.1f} steps/s")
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
    records += rows
    perf.write_text(json.dumps(records, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())

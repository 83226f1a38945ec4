# SPDX-License-Identifier: Apache-2.0
"""GPU machine: Cube throughput per neighbour-search variant, time per kernel, memory, roofline -> JSON.

    python benchmarks/gpu_perf.py --device cuda:0 --out $OUT/perf.json [--particles 125000] [--methods wcsph]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sphere_newton.bench.performance import bench_scene, kernel_profile, roofline  # noqa: E402


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--device", default="cuda:0")
    p.add_argument("--out", required=True)
    p.add_argument("--scene", default="cube")
    p.add_argument("--particles", type=int, nargs="+", default=[125_000])
    p.add_argument("--methods", nargs="+", default=["wcsph"])
    p.add_argument("--variants", nargs="+", default=["hashgrid", "sorted"])
    p.add_argument("--frames", type=int, default=30)
    p.add_argument("--profile", action="store_true")
    args = p.parse_args()
    out = Path(args.out)
    records = json.loads(out.read_text()) if out.exists() else []
    cmd = "python benchmarks/gpu_perf.py " + " ".join(sys.argv[1:])
    for n in args.particles:
        for method in args.methods:
            for variant in args.variants:
                try:
                    r = bench_scene(args.scene, method, n, args.device, variant, True, args.frames)
                except Exception as e:  # noqa: BLE001 - report and go on
                    print(f"{args.scene} {method} {variant} {n}: {type(e).__name__}: {e}", flush=True)
                    continue
                scene = r.pop("_scene")
                r["command"] = cmd
                r["roofline"] = roofline(r["card"], r["particles"], method)
                if args.profile:
                    r["kernels"] = kernel_profile(scene)
                records.append(r)
                out.write_text(json.dumps(records, indent=1))
                print(f"{r['card']} {args.scene} {method} {r['variant']} {r['particles']}: "
                      f"{r['steps_per_second']:.1f} steps/s, {r['particle_steps_per_second'] / 1e9:.3f} G p-steps/s, "
                      f"{r['substeps_per_frame']:.0f} steps/frame, {r['neighbours_mean']:.0f} nbrs, "
                      f"{r['bytes_per_particle']:.0f} B/particle", flush=True)
                for k in r.get("kernels", [])[:8]:
                    print(f"    {k['kernel'][:60]:<60} {k['ms_per_substep']:.4f} ms x{k['launches_per_substep']:.1f}")
                del scene
    return 0


if __name__ == "__main__":
    sys.exit(main())

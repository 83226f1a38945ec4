# SPDX-License-Identifier: Apache-2.0
"""A long run of a scene: as many solver substeps as fit (up to ``--steps``), graph-captured, checking that the
fluid particle count never changes and that the run never diverges.

    python benchmarks/bench_long.py --device cuda:0 --scene cube --particles 125000 --steps 100000 \\
        --seconds 100 --out OUT/long.json

Frames of 1/60 s are stepped until ``--steps`` substeps are done or ``--seconds`` of wall time have passed
(the record says which). After every ``--check-every`` frames the record is rewritten with the substeps so
far, the fluid particle count (active fluid particles counted on the host), the solver's lost-particle
counter, the largest speed and density ratio, and steps/s, so a run stopped from outside keeps its progress.
A ``SimulationDivergedError`` (or any other error) ends the run and is recorded as ``failure``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import warp as wp

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sphere_newton.bench.accuracy import card_name  # noqa: E402
from sphere_newton.scene.scenes import make_scene  # noqa: E402


def finite_count(scene) -> int:
    """Particles with finite positions (counted on the host)."""
    return int(np.isfinite(scene.state.particle_q.numpy()).all(axis=1).sum())


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--device", default=None)
    p.add_argument("--scene", default="cube")
    p.add_argument("--particles", type=int, default=125_000)
    p.add_argument("--method", default="wcsph")
    p.add_argument("--variant", default="hashgrid", help="SPHConfig.neighbor_search")
    p.add_argument("--steps", type=int, default=100_000, help="substeps to run at most")
    p.add_argument("--seconds", type=float, default=100.0, help="wall time to run at most (after warm-up)")
    p.add_argument("--check-every", type=int, default=20, help="frames between checks / record rewrites")
    p.add_argument("--no-capture", action="store_true")
    p.add_argument("--out", default="long.json")
    args = p.parse_args(argv)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    device = args.device or str(wp.get_device())
    rec = {"card": card_name(device), "scene": args.scene, "method": args.method, "variant": args.variant,
           "captured": not args.no_capture, "steps_asked": args.steps, "seconds_asked": args.seconds,
           "command": "python benchmarks/bench_long.py " + " ".join(sys.argv[1:] if argv is None else argv)}

    def write(**kw):
        rec.update(kw)
        out.write_text(json.dumps(rec, indent=1, default=str) + "\n")

    t_build = time.perf_counter()
    scene = make_scene(args.scene, particles=args.particles, method=args.method, device=device,
                       capture=not args.no_capture, neighbor_search=args.variant)
    fluid = scene.fluid
    n0, f0 = fluid.fluid_count, finite_count(scene)
    write(particles=n0, build_seconds=time.perf_counter() - t_build)
    try:
        for _ in range(3):  # warm-up: compilation, the first uncaptured frame, the capture
            scene.stepper.step()
        d = fluid.diagnostics()
        s0 = d["substeps_total"]
        wp.synchronize_device(device)
        t0 = time.perf_counter()
        frames, done, vmax, rho_max = 0, 0, 0.0, 0.0
        while done < args.steps and time.perf_counter() - t0 < args.seconds:
            scene.stepper.step()
            frames += 1
            d = fluid.diagnostics()  # the stepper has synchronised already: a small host read
            done = d["substeps_total"] - s0
            if frames % args.check_every == 0:
                vmax, rho_max = max(vmax, d["max_speed"]), max(rho_max, d["max_density_ratio"])
                wall = time.perf_counter() - t0
                write(frames=frames, substeps=done, wall_seconds=wall, steps_per_second=done / wall,
                      sim_time=d["sim_time"], particles_lost=d["particles_lost"], max_speed=vmax,
                      max_density_ratio=rho_max, stopped="running")
        wp.synchronize_device(device)
        wall = time.perf_counter() - t0
        d = fluid.diagnostics()
        done = d["substeps_total"] - s0
        f1 = finite_count(scene)
        write(frames=frames, substeps=done, wall_seconds=wall, steps_per_second=done / max(wall, 1e-9),
              particle_steps_per_second=done * n0 / max(wall, 1e-9), sim_time=d["sim_time"],
              particles_lost=d["particles_lost"], finite_particles_start=f0, finite_particles_end=f1,
              particle_count_unchanged=(f1 == f0 and d["particles_lost"] == 0), max_speed=max(vmax, d["max_speed"]),
              max_density_ratio=max(rho_max, d["max_density_ratio"]), diverged=False,
              stopped="steps" if done >= args.steps else "seconds")
    except Exception as e:  # noqa: BLE001 - the failure is the result
        write(failure=f"{type(e).__name__}: {e}", diverged="Diverged" in type(e).__name__, stopped="failure")
    print(json.dumps({k: v for k, v in rec.items() if k != "command"}, default=str))
    return 0 if "failure" not in rec else 1


if __name__ == "__main__":
    sys.exit(main())

# SPDX-License-Identifier: Apache-2.0
"""The buoyancy sweep's water without the box (issue 17): is its pressure hydrostatic at each spacing?

The tank of :func:`sphere_newton.validation.buoyancy.build_buoyancy` (0.2 m square, 0.1 m of water, WCSPH,
artificial viscosity 0.1) with no box, settled for ``--duration`` seconds. On vertical lines at the tank's centre
and at the sweep's probe lines (midway between the box's place and the walls) the fluid's Shepard-interpolated
pressure is fitted by a straight line between two spacings above the floor and one support radius below the
kernel-sum surface (:func:`~sphere_newton.validation.water_level.pressure_level`): the slope over ``rho0 g`` and
where the line reaches zero, against the level the fluid's volume gives (docs/validation.md, Buoyancy).

    python benchmarks/buoyancy_tank_pressure.py --device cpu
    python benchmarks/buoyancy_tank_pressure.py --device cpu --spacings 0.02 --depth 0.2
    python benchmarks/buoyancy_tank_pressure.py --device cpu --spacings 0.01 --average 0.5 --out ...

``--average T`` fits every frame of the last ``T`` seconds and averages the fits (one frame's fit follows the
water's pressure oscillation, a few percent in slope from frame to frame).

Prints a table and writes ``--out`` (CSV, a row as soon as its run ends).
"""

from __future__ import annotations

import argparse
import csv
import sys
import time
from pathlib import Path

import numpy as np
import warp as wp

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sphere_newton.validation.buoyancy import TANK, build_water, fluid_volume, probes, tank_height  # noqa: E402
from sphere_newton.validation.water_level import pressure_level, volume_level  # noqa: E402

FIELDS = ["spacing", "layers", "particles", "level", "centre_slope", "centre_zero", "centre_zero_spacings",
          "probes_slope", "probes_zero", "probes_zero_spacings", "wall_seconds"]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--device", default=None)
    p.add_argument("--spacings", type=float, nargs="+", default=[0.02, 0.016, 0.013333333333333334, 0.01])
    p.add_argument("--depth", type=float, default=0.1)
    p.add_argument("--duration", type=float, default=2.0)
    p.add_argument("--average", type=float, default=0.0, help="seconds of frames whose fits are averaged (0: the "
                   "last frame's)")
    p.add_argument("--out", default="docs/buoyancy_tank_pressure.csv")
    args = p.parse_args(argv)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    print("| spacing [mm] | layers | centre: slope / rho0 g | zero - level [spacings] | probes: slope | zero - level |")
    print("| --- | --- | --- | --- | --- | --- |")
    with out.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=FIELDS)
        writer.writeheader()
        for s in args.spacings:
            t0 = time.perf_counter()
            _, fluid, stepper = build_water(s, args.device, depth=args.depth)
            frames = int(round(args.duration / stepper.frame_dt))
            keep = max(1, int(round(args.average / stepper.frame_dt)))
            level = volume_level(fluid_volume(fluid, s), TANK * TANK)
            top = tank_height(args.depth)
            samples = {"centre": [], "probes": []}
            for frame in range(frames):
                stepper.step()
                if frame < frames - keep:
                    continue
                for name, xy in (("centre", ((0.0, 0.0),)), ("probes", probes())):
                    zero, slope = pressure_level(fluid, stepper.state, xy, top, bottom=2.0 * s,
                                                 margin=fluid.support_radius)
                    samples[name].append((slope, zero))
            fits = {name: tuple(np.mean(v, axis=0)) for name, v in samples.items()}
            row = {"spacing": s, "layers": round(args.depth / s), "particles": fluid.fluid_count, "level": level,
                   "wall_seconds": time.perf_counter() - t0}
            for name, (slope, zero) in fits.items():
                row.update({f"{name}_slope": slope, f"{name}_zero": zero,
                            f"{name}_zero_spacings": (zero - level) / s})
            writer.writerow(row)
            f.flush()
            print(f"| {s * 1e3:.2f} | {row['layers']} | {row['centre_slope']:.3f} | {row['centre_zero_spacings']:+.3f} "
                  f"| {row['probes_slope']:.3f} | {row['probes_zero_spacings']:+.3f} |", flush=True)
    wp.synchronize()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

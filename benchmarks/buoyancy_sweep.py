# SPDX-License-Identifier: Apache-2.0
"""Buoyancy as a sweep (issue 17): the ruler on the hydrostatic column, then boxes of several densities at
several spacings, one after the other (the data behind docs/validation.md, Buoyancy).

    python benchmarks/buoyancy_sweep.py --device cpu                      # rulers, then the full sweep
    python benchmarks/buoyancy_sweep.py --skip-rulers --densities 150 950 --spacings 0.02
    python benchmarks/buoyancy_sweep.py --skip-rulers --densities 470 --starts -0.5 0 0.5 surface  # where it starts

Each row is appended to ``--out`` (CSV) as soon as its run ends, so a long sweep keeps what it has done.
"""

from __future__ import annotations

import argparse
import csv
import sys
import time
from pathlib import Path

import warp as wp

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sphere_newton.sph.diagnostics import SimulationDivergedError  # noqa: E402
from sphere_newton.sph.methods import all_methods  # noqa: E402
from sphere_newton.validation.buoyancy import DEPTH, DENSITIES, SPACINGS, TANK, UnreachableStart, run_box  # noqa: E402
from sphere_newton.validation.water_level import check_rulers  # noqa: E402

BOX_FIELDS = ["method", "body_force", "start", "tank", "depth", "box_density", "spacing", "box_particles_tall",
              "particles", "draft_exact", "draft", "draft_error_signed", "level", "level_pressure", "draft_pressure",
              "level_kernel", "bottom", "bottom_spread", "tilt_deg", "tilt_deg_max", "drift", "speed", "particles_lost",
              "wall_seconds", "reaction_weight", "surface_weight"]
RULER_FIELDS = ["particles", "spacing", "known_level", "volume_error", "pressure_error", "pressure_error_spacings",
                "pressure_near_error", "pressure_near_error_spacings", "kernel_error", "kernel_error_spacings",
                "pressure_slope", "density_mean", "wall_seconds"]


def _append(path: Path, fields: list[str], row: dict) -> None:
    new = not path.exists()
    if not new:
        header = path.read_text().splitlines()[0].split(",")
        if header != fields:
            raise SystemExit(f"{path} has other columns ({','.join(header)}); write to a new file (--out)")
    with path.open("a", newline="") as f:
        w = csv.DictWriter(f, fieldnames=fields, extrasaction="ignore")
        if new:
            w.writeheader()
        w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in row.items()})


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--device", default=None)
    p.add_argument("--densities", type=float, nargs="+", default=list(DENSITIES))
    p.add_argument("--spacings", type=float, nargs="+", default=list(SPACINGS))
    p.add_argument("--duration", type=float, default=2.0, help="simulated seconds per box (default: 2)")
    p.add_argument("--method", default="wcsph", choices=[m.name for m in all_methods() if m.two_way_rigid],
                   help="the fluid's pressure method")
    p.add_argument("--ruler-particles", type=int, nargs="+", default=[250, 1024],
                   help="hydrostatic columns for the ruler check (default: 250 and 1024 particles)")
    p.add_argument("--tank", type=float, default=TANK, help=f"tank width and length [m] (default: {TANK:g})")
    p.add_argument("--depth", type=float, default=DEPTH, help=f"water depth before the box [m] (default: {DEPTH:g})")
    p.add_argument("--body-force", default="surface", choices=("surface", "reaction"),
                   help="how the box feels the water (FluidRigidCoupling; default: surface)")
    p.add_argument("--starts", nargs="+", default=["surface"],
                   help="where each box starts: 'surface' (its bottom on the water, the default) or an offset from "
                        "its Archimedes position in particle spacings (e.g. -0.5 0.5: half a spacing below, above)")
    p.add_argument("--skip-rulers", action="store_true")
    p.add_argument("--out", default="docs/buoyancy_sweep.csv")
    p.add_argument("--ruler-out", default="docs/buoyancy_ruler.csv")
    args = p.parse_args(argv)
    try:
        starts = [None if v == "surface" else float(v) for v in args.starts]
    except ValueError:
        p.error(f"--starts takes 'surface' or numbers of spacings; got {args.starts}")
    device = args.device or str(wp.get_device())
    if not args.skip_rulers:
        for n in args.ruler_particles:
            start = time.perf_counter()
            r = check_rulers(n, device=device)
            r["wall_seconds"] = time.perf_counter() - start
            _append(Path(args.ruler_out), RULER_FIELDS, r)
            print({k: r[k] for k in RULER_FIELDS}, flush=True)
    for s in args.spacings:
        for rho in args.densities:
            for box_start in starts:
                start = time.perf_counter()
                try:
                    r = run_box(rho, s, args.duration, device=device, method=args.method, tank=args.tank,
                                depth=args.depth, body_force=args.body_force, start=box_start)
                except (SimulationDivergedError, UnreachableStart) as e:  # one box's failure is a result
                    where = "surface" if box_start is None else box_start
                    print(f"box {rho:g} kg/m^3, spacing {s:g} m, start {where}: {e}", flush=True)
                    continue
                r["method"] = args.method
                r["wall_seconds"] = time.perf_counter() - start
                _append(Path(args.out), BOX_FIELDS, r)
                print({k: r[k] for k in BOX_FIELDS}, flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

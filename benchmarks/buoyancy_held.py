# SPDX-License-Identifier: Apache-2.0
"""Bodies held under water (issue 17, buoyancy without a water-level ruler): the vertical force the fluid gives a
submerged box, sphere and capsule against Archimedes' ``rho g V``, with either body force of
``FluidRigidCoupling`` (the pressure integrated over the surface, or the reaction of the fluid's wall force), at
several spacings (:func:`sphere_newton.validation.buoyancy.held_body_force`; docs/validation.md, Buoyancy).

    python benchmarks/buoyancy_held.py --device cpu
    python benchmarks/buoyancy_held.py --device cpu --shapes box --spacings 0.02 --body-forces surface

Prints a table and writes ``--out`` (CSV, a row as soon as its run ends).
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

import warp as wp

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sphere_newton.sph.methods import all_methods  # noqa: E402
from sphere_newton.validation.buoyancy import HELD_SHAPES, held_body_force  # noqa: E402

FIELDS = ["shape", "spacing", "body_force", "method", "particles", "archimedes_N", "force_z_N", "error",
          "force_side_N", "force_z_spread_N", "particles_lost", "wall_seconds"]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--device", default=None)
    p.add_argument("--shapes", nargs="+", choices=HELD_SHAPES, default=list(HELD_SHAPES))
    p.add_argument("--spacings", type=float, nargs="+", default=[0.02, 0.016, 0.0125])
    p.add_argument("--body-forces", nargs="+", choices=("surface", "reaction"), default=["surface", "reaction"])
    p.add_argument("--method", default="wcsph", choices=[m.name for m in all_methods() if m.two_way_rigid])
    p.add_argument("--settle", type=float, default=1.5)
    p.add_argument("--average", type=float, default=0.5)
    p.add_argument("--out", default="docs/buoyancy_held.csv")
    args = p.parse_args(argv)
    device = args.device or str(wp.get_device())
    out = Path(args.out)
    new = not out.exists()
    print(f"{'shape':8} {'spacing':>8} {'body force':>10} {'Archimedes [N]':>15} {'force [N]':>10} {'error':>8}")
    with out.open("a", newline="") as f:
        w = csv.DictWriter(f, fieldnames=FIELDS, extrasaction="ignore")
        if new:
            w.writeheader()
        for spacing in args.spacings:
            for shape in args.shapes:
                for body_force in args.body_forces:
                    r = held_body_force(shape, spacing, body_force, args.method, args.settle, args.average, device)
                    w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})
                    f.flush()
                    print(f"{shape:8} {spacing:8.4g} {body_force:>10} {r['archimedes_N']:15.4f} {r['force_z_N']:10.4f} "
                          f"{100 * r['error']:+7.2f}%", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

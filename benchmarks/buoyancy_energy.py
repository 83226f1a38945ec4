# SPDX-License-Identifier: Apache-2.0
"""Energy of a box dropped on water (docs/coupling.md, Fluid-rigid): the buoyancy case's box released on the
surface, the scene's energy (``SceneStepper.energy``) read after every frame, its largest rise over the start
printed for each body force. The energy check's own bound is lifted so that a rise is measured, not raised.

    python benchmarks/buoyancy_energy.py --density 630 --method wcsph
    python benchmarks/buoyancy_energy.py --density 500 --method dfsph
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sphere_newton.sph.methods import all_methods  # noqa: E402
from sphere_newton.validation.buoyancy import build_buoyancy  # noqa: E402


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--density", type=float, default=630.0)
    p.add_argument("--spacing", type=float, default=0.02)
    p.add_argument("--method", default="wcsph", choices=[m.name for m in all_methods() if m.two_way_rigid])
    p.add_argument("--frames", type=int, default=120)
    p.add_argument("--device", default="cpu")
    p.add_argument("--body-forces", nargs="+", default=["reaction", "surface"], choices=("reaction", "surface"))
    args = p.parse_args(argv)
    for body_force in args.body_forces:
        _, _, stepper, _ = build_buoyancy(args.density, args.spacing, args.device, method=args.method,
                                          body_force=body_force)
        stepper.energy.bound = 1.0  # measure, do not raise
        gains = []
        for _ in range(args.frames):
            stepper.step()
            gains.append(stepper.energy.diagnostics(stepper.state)["energy_gain"])
        k = int(np.argmax(gains))
        print(f"{body_force:8} {args.method} {args.density:g} kg/m^3: largest rise {100 * gains[k]:+.3f}% at frame "
              f"{k + 1} of {args.frames}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

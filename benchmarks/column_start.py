# SPDX-License-Identifier: Apache-2.0
"""A DFSPH column starting from rest (docs/accuracy.md, the step ramp): substep, step, iterations and density
error per frame, until it diverges or the frames run out.

    python benchmarks/column_start.py --particles 8192 --frames 8 [--iteration-target 0]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sphere_newton import SimulationDivergedError  # noqa: E402
from sphere_newton.scene import make_scene  # noqa: E402


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--particles", type=int, default=8192)
    p.add_argument("--frames", type=int, default=8)
    p.add_argument("--iteration-target", type=int, default=None)
    p.add_argument("--device", default="cpu")
    args = p.parse_args()
    extra = {} if args.iteration_target is None else {"iteration_target": args.iteration_target}
    scene = make_scene("hydrostatic", particles=args.particles, method="dfsph", device=args.device, **extra)
    try:
        for frame in range(args.frames):
            scene.stepper.step()
            d = scene.fluid.diagnostics()
            print(f"frame {frame}: substeps {d['substeps_total']}, dt {d['dt']:.2e} s, "
                  f"iterations {d['iterations_step']}, density error {d['density_error_mean']:.2e}", flush=True)
    except SimulationDivergedError as e:
        print(f"diverged: {e}")


if __name__ == "__main__":
    main()

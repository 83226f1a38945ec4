# SPDX-License-Identifier: Apache-2.0
"""The seed Waterfall at its own size (20,000 particles): the largest density of every frame, so that the
emitter's inflow buffer (docs/coupling.md, "Emitters") is checked where it mattered.

    python benchmarks/waterfall_inflow.py --device cpu --frames 40
    python benchmarks/waterfall_inflow.py --device cpu --frames 40 --inflow-spacings 2

Prints one line per frame (time, the frame's largest density / rest, layers out, particles held in the buffer)
and a summary; a blow-up is reported with the frame it happened in.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import warp as wp

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sphere_newton.scene import make_scene  # noqa: E402
from sphere_newton.sph.diagnostics import SimulationDivergedError  # noqa: E402
from sphere_newton.sph.particles import INFLOW  # noqa: E402


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--device", default="cpu")
    p.add_argument("--particles", type=int, default=None, help="default: the seed's 20,000")
    p.add_argument("--frames", type=int, default=40)
    p.add_argument("--inflow-spacings", type=float, default=None,
                   help="the emitter's inflow_length in spacings (default: the emitter's own, one spacing)")
    args = p.parse_args(argv)
    wp.config.quiet = True
    scene = make_scene("waterfall", particles=args.particles, device=args.device)
    emitter = scene.stepper.emitters[0]
    if args.inflow_spacings is not None:
        emitter.inflow_length = args.inflow_spacings * emitter.spacing
    print(f"waterfall, {scene.fluid.fluid_count} particles, spacing {emitter.spacing:.5f} m, inflow_length "
          f"{emitter.inflow_length if emitter.inflow_length is not None else emitter.spacing:.5f} m, {args.device}")
    worst = 0.0
    for frame in range(args.frames):
        try:
            scene.stepper.step()
        except SimulationDivergedError as e:
            print(f"frame {frame}: BLOW-UP: {e}")
            break
        d = scene.fluid.diagnostics()
        worst = max(worst, d["max_density_ratio"])
        out = emitter.emitted * emitter.layer_size
        flags = scene.model.particle_flags.numpy()[emitter.first:emitter.first + out]
        print(f"frame {frame:4d}  t {d['sim_time']:.3f} s  max density {d['max_density_ratio']:.4f}  layers "
              f"{emitter.emitted}  held {int(np.sum((flags & int(INFLOW)) != 0))}")
    print(f"largest density over {frame + 1} frames: {worst:.4f} x rest")


if __name__ == "__main__":
    main()

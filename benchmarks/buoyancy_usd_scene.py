# SPDX-License-Identifier: Apache-2.0
"""Buoyancy in a scene written by hand from docs/usd.md (issue 17: numbers away from the tests' own scenes):
``benchmarks/scenes/ball_and_crate.usda``, a ball of 500 kg/m^3 (Archimedes: its centre at the water level) and a
crate of 400 kg/m^3 (draft 0.04 m) released just above 0.12 m of water in a 0.4 m tank, with the stage's own
settings (WCSPH, artificial viscosity 0.02, 0.02 m spacing). Prints the ball's centre against the level and the
crate's draft error, the level from the fluid's volume (docs/validation.md, the ruler) plus both bodies'
submerged volumes, averaged over the last 0.5 s (and the crate's draft every 0.5 s on the way).

    python benchmarks/buoyancy_usd_scene.py
    python benchmarks/buoyancy_usd_scene.py --body-force reaction
    python benchmarks/buoyancy_usd_scene.py --config viscosity_alpha=0.1
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sphere_newton.scene import load_usd  # noqa: E402
from sphere_newton.sph.config import parse_overrides  # noqa: E402
from sphere_newton.validation.buoyancy import fluid_volume  # noqa: E402

SCENE = ROOT / "benchmarks" / "scenes" / "ball_and_crate.usda"
TANK_AREA = 0.4 * 0.4  # the stage's geometry (its masses are read from the model)
BALL_RADIUS = 0.05
CRATE_SIZE = 0.1
RHO_WATER = 1000.0


def level_and_submersion(volume: float, ball_z: float, crate_z: float) -> tuple[float, float]:
    """The water level that holds the fluid's volume beside both bodies' submerged parts (fixed point), and the
    crate's draft."""
    level = volume / TANK_AREA
    for _ in range(100):
        d = float(np.clip(level - (ball_z - BALL_RADIUS), 0.0, 2.0 * BALL_RADIUS))
        ball = math.pi * d * d * (3.0 * BALL_RADIUS - d) / 3.0
        draft = float(np.clip(level - (crate_z - CRATE_SIZE / 2), 0.0, CRATE_SIZE))
        level = (volume + ball + CRATE_SIZE**2 * draft) / TANK_AREA
    return level, float(np.clip(level - (crate_z - CRATE_SIZE / 2), 0.0, CRATE_SIZE))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration", type=float, default=3.0)
    p.add_argument("--body-force", default="surface", choices=("surface", "reaction"))
    p.add_argument("--config", nargs="*", default=[], help="SPHConfig overrides, field=value")
    p.add_argument("--device", default="cpu")
    args = p.parse_args(argv)
    overrides = parse_overrides(args.config)
    scene = load_usd(SCENE, device=args.device, body_force=args.body_force, **overrides)
    stepper = scene.stepper
    bodies = [scene.info["path_body_map"][path] for path in ("/World/Ball", "/World/Crate")]
    ball_mass, crate_mass = (float(m) for m in stepper.model.body_mass.numpy()[bodies])
    ball_density = ball_mass / (4.0 / 3.0 * math.pi * BALL_RADIUS**3)
    spacing = float(stepper.fluid.spacing)
    volume = fluid_volume(stepper.fluid, spacing)  # the lattice cells the particles were made on
    frames = int(round(args.duration / stepper.frame_dt))
    keep = int(round(0.5 / stepper.frame_dt))
    start = time.perf_counter()
    heights, gains = [], []
    for frame in range(frames):
        stepper.step()
        gains.append(stepper.energy.diagnostics(stepper.state)["energy_gain"])
        if (frame + 1) % keep == 0:  # the crate's draft every 0.5 s (the level of this moment)
            z = stepper.state.body_q.numpy()[bodies, 2]
            print(f"  t = {(frame + 1) * stepper.frame_dt:.1f} s: crate draft "
                  f"{1000 * level_and_submersion(volume, float(z[0]), float(z[1]))[1]:.1f} mm", flush=True)
        if frame >= frames - keep:
            heights.append(stepper.state.body_q.numpy()[bodies, 2])
    ball_z, crate_z = np.mean(heights, axis=0)
    level, draft = level_and_submersion(volume, float(ball_z), float(crate_z))
    exact = crate_mass / (RHO_WATER * CRATE_SIZE**2)
    print(f"body force {args.body_force}, config {overrides or 'as on the stage'}: {stepper.fluid.fluid_count} "
          f"particles, {args.duration:g} s, {time.perf_counter() - start:.0f} s wall")
    print(f"  level {1000 * level:.2f} mm; ball ({ball_density:.0f} kg/m^3) centre {1000 * (ball_z - level):+.2f} mm "
          f"from it ({(ball_z - level) / spacing:+.3f} spacings; Archimedes 0)")
    print(f"  crate ({crate_mass / CRATE_SIZE**3:.0f} kg/m^3) draft {1000 * draft:.2f} mm against {1000 * exact:.1f} "
          f"({100 * (draft / exact - 1.0):+.1f}%, {(draft - exact) / spacing:+.3f} spacings); largest energy rise "
          f"{100 * max(gains):+.3f}%")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

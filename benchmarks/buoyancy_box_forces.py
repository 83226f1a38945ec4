# SPDX-License-Identifier: Apache-2.0
"""What holds a floating box where it rests (issue 17, docs/validation.md, Buoyancy, "What sits under the box"):
the buoyancy case's box released on the surface, read after every frame.

Two readings of one run of :func:`sphere_newton.validation.buoyancy.build_buoyancy` (WCSPH, the surface body
force, 10 coupled steps a frame):

- **the forces**: the last coupled step's vertical wall reaction ``R``, surface force ``S``, the fluid's wall
  contact ``K`` (particles the last-resort contact stops at the box) and what the box got, over its weight,
  the energy tank and the box's vertical speed ``v``; per time window the correction ``C = S - R`` fitted
  as ``C0 + k v`` (``k`` in W s/m: the part of the correction that follows the box's speed);
- **the pressure under the box**, averaged over the last ``--average`` seconds: the particles' own
  pressures by layer below the box's bottom face (columns more than 1.5 spacings inside its sides) against
  a straight line fitted to the deep water (more than 1.5 spacings below the box, 1 above the floor and 1.5
  from the walls), that line's zero against the volume ruler, the gap of the first layer under the face,
  and ``S`` over the face's area against the deeper layers' pressure carried to the face.

    python benchmarks/buoyancy_box_forces.py --density 310 --spacing 0.01
    python benchmarks/buoyancy_box_forces.py --density 790 --spacing 0.016
    python benchmarks/buoyancy_box_forces.py --density 950 --spacing 0.01

The draft here takes the bottom face's centre without correcting for tilt (``run_box`` corrects it: they differ
by about 0.6% for a box tilted 8 degrees). Prints both tables and appends a row to ``--out`` (CSV).
"""

from __future__ import annotations

import argparse
import csv
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sphere_newton.validation import buoyancy as B  # noqa: E402

FIELDS = ["box_density", "spacing", "duration", "draft_error", "first_gap", "first_layer_ratio",
          "second_layer_ratio", "deep_slope", "deep_zero_minus_level", "surface_pressure", "layers_at_face",
          "reaction_weight", "surface_weight", "contact_weight", "k_drop", "corr_drop", "k_rest", "corr_rest",
          "wall_seconds"]


def _fit(t, v, c, lo, hi):
    m = (t >= lo) & (t < hi)
    if m.sum() < 3 or np.std(v[m]) == 0.0:
        return float("nan"), float("nan"), float("nan")
    k, c0 = np.polyfit(v[m], c[m], 1)
    return float(c0), float(k), float(np.corrcoef(v[m], c[m])[0, 1])


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--density", type=float, default=310.0)
    p.add_argument("--spacing", type=float, default=0.01)
    p.add_argument("--duration", type=float, default=2.0)
    p.add_argument("--average", type=float, default=0.5)
    p.add_argument("--device", default="cpu")
    p.add_argument("--out", default="docs/buoyancy_box_forces.csv")
    args = p.parse_args(argv)
    t0 = time.perf_counter()
    s = args.spacing
    model, fluid, stepper, body = B.build_buoyancy(args.density, s, args.device)
    coupling = stepper.fluid_rigid
    hw, half_tank, box_area = B.BOX_HALF_WIDTH, B.TANK / 2, (2.0 * B.BOX_HALF_WIDTH) ** 2
    weight = args.density * box_area * B.BOX_HEIGHT * B.GRAVITY
    dt = stepper.frame_dt / stepper.substeps
    volume = B.fluid_volume(fluid, s)
    frames = int(round(args.duration / stepper.frame_dt))
    keep = max(1, int(round(args.average / stepper.frame_dt)))
    series, under_z, under_p, deep_z, deep_p, gaps, bottoms, levels = [], [], [], [], [], [], [], []
    for frame in range(frames):
        stepper.step()
        q = stepper.state.body_q.numpy()[body]
        qd = stepper.state.body_qd.numpy()[body]
        force = [float(a.numpy()[body][2]) / dt / weight
                 for a in (coupling.impulse, coupling.surface_impulse, fluid.wall_contact_impulse, coupling.applied)]
        series.append([(frame + 1) * stepper.frame_dt, float(qd[2]), *force, float(coupling.tank.numpy()[body])])
        if frame < frames - keep:
            continue
        x = stepper.state.particle_q.numpy().astype(np.float64)
        pressure = stepper.state.sph.pressure.numpy().astype(np.float64)
        bottom = float(q[2]) - 0.5 * B.BOX_HEIGHT
        bottoms.append(bottom)
        levels.append(B.volume_level(volume, B.TANK * B.TANK, bottom, box_area, B.BOX_HEIGHT))
        rx, ry = np.abs(x[:, 0] - q[0]), np.abs(x[:, 1] - q[1])
        inside_walls = (np.abs(x[:, 0]) < half_tank - 1.5 * s) & (np.abs(x[:, 1]) < half_tank - 1.5 * s)
        under = (rx < hw - 1.5 * s) & (ry < hw - 1.5 * s) & (x[:, 2] < bottom)
        deep = inside_walls & (x[:, 2] < bottom - 1.5 * s) & (x[:, 2] > 1.0 * s)
        under_z.append(bottom - x[under, 2])
        under_p.append(pressure[under])
        deep_z.append(x[deep, 2])
        deep_p.append(pressure[deep])
        first = under & (x[:, 2] > bottom - 0.9 * s)
        gaps.append(float(np.mean(bottom - x[first, 2])) / s)
    series = np.array(series)
    t, v, r, srf, contact, applied, tank = series.T
    bottom, level = float(np.mean(bottoms)), float(np.mean(levels))
    exact = B.BOX_HEIGHT * args.density / B.RHO_WATER
    rest = t > t[-1] - args.average
    surface_pressure = float(np.mean(srf[rest])) * weight / box_area
    print(f"box {args.density:g} kg/m^3, spacing {s:g} m: draft error {100 * ((level - bottom) / exact - 1):+.2f}% "
          f"(volume ruler), first layer {np.mean(gaps):.3f} spacings under the face")
    ratios, deep_slope, deep_zero, at_face = [], float("nan"), float("nan"), float("nan")
    zu, pu = np.concatenate(under_z), np.concatenate(under_p)
    deep_z, deep_p = np.concatenate(deep_z), np.concatenate(deep_p)
    if bottom < 4.5 * s:
        print("too little water under the box for the pressure profile (fewer than four layers below it)")
    else:
        a, b = np.polyfit(deep_z, deep_p, 1)  # p = a z + b in the deep water
        deep_slope, deep_zero = -a / (B.RHO_WATER * B.GRAVITY), (-b / a - level) / s
        print("| layer under the face | depth [spacings] | pressure [Pa] | deep water's line there [Pa] | ratio |")
        print("| --- | --- | --- | --- | --- |")
        for k in range(6):
            m = (zu >= k * s) & (zu < (k + 1) * s)
            if not m.any():
                break
            depth = float(np.mean(zu[m]))
            line = a * (bottom - depth) + b
            ratios.append(float(np.mean(pu[m])) / line)
            print(f"| {k + 1} | {depth / s:.3f} | {np.mean(pu[m]):.1f} | {line:.1f} | {ratios[-1]:.4f} |")
        deeper = (zu >= s) & (zu < 6 * s)
        at_face = float(np.polyfit(-zu[deeper], pu[deeper], 1)[1])
        print(f"deep water: slope / rho0 g {deep_slope:.4f}, zero {deep_zero:+.3f} spacings from the volume ruler; "
              f"S / face area {surface_pressure:.1f} Pa, layers 2-6 carried to the face {at_face:.1f} Pa")
    c = srf - r
    drop = _fit(t, v, c, 0.0, 0.5)
    settled = _fit(t, v, c, 0.5, t[-1] + 1.0)
    print("| window [s] | C0 / W | k [W s/m] | correlation |")
    print("| --- | --- | --- | --- |")
    for name, (cc, k, corr) in (("0-0.5", drop), (f"0.5-{t[-1]:.1f}", settled)):
        print(f"| {name} | {cc:.3f} | {k:+.2f} | {corr:+.2f} |")
    print(f"at rest (last {args.average:g} s): R / W {np.mean(r[rest]):.3f}, S / W {np.mean(srf[rest]):.3f}, "
          f"contact / W {np.mean(contact[rest]):+.3f}, applied / W {np.mean(applied[rest]):.3f}, "
          f"tank {np.mean(tank[rest]):.2e} J (peak {tank.max():.2e} J at {t[int(np.argmax(tank))]:.2f} s)")
    row = {"box_density": args.density, "spacing": s, "duration": args.duration,
           "draft_error": (level - bottom) / exact - 1.0, "first_gap": float(np.mean(gaps)),
           "first_layer_ratio": ratios[0] if ratios else float("nan"),
           "second_layer_ratio": ratios[1] if len(ratios) > 1 else float("nan"),
           "deep_slope": deep_slope, "deep_zero_minus_level": deep_zero,
           "surface_pressure": surface_pressure, "layers_at_face": at_face,
           "reaction_weight": float(np.mean(r[rest])), "surface_weight": float(np.mean(srf[rest])),
           "contact_weight": float(np.mean(contact[rest])), "k_drop": drop[1], "corr_drop": drop[2],
           "k_rest": settled[1], "corr_rest": settled[2], "wall_seconds": time.perf_counter() - t0}
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    new = not out.exists()
    with out.open("a", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=FIELDS)
        if new:
            writer.writeheader()
        writer.writerow(row)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

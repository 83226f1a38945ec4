# SPDX-License-Identifier: Apache-2.0
"""SolverClothXPBD against Newton's SolverXPBD and SolverVBD on a hanging cloth and a drape over a sphere.

    PYTHONPATH=. python benchmarks/bench_cloth.py [--device cpu] [--frames 120] [--out docs/cloth_bench.md]

Hanging: a 12 x 8 grid of 5 cm cells, its left edge pinned, swinging down for ``frames`` frames of 1/60 s;
metrics: largest and mean edge elongation |l / l0 - 1| and the sag (drop of the lowest vertex).
Drape: the 12 x 12 cloth of ``sphere_newton.validation.drape`` dropped on a sphere; metrics: vertices and
triangle centroids inside the sphere or ground at the end. Time per 1/60 s frame, graph-captured where the
solver allows it, on the device given.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import warp as wp

import newton
from sphere_newton.cloth import ClothConfig, SolverClothXPBD
from sphere_newton.validation.drape import build_drape, penetrations

FRAME_DT = 1.0 / 60.0
SUBSTEPS = 10
NEWTON_ITERATIONS = 10
OURS = ClothConfig.from_material("cotton", substeps=SUBSTEPS, iterations=5)
CLOTH_PARAMS = {
    "ours": {},
    "xpbd": {"add_springs": True, "spring_ke": 1.0e3, "spring_kd": 1.0},
    "vbd": {"tri_ke": 1.0e3, "tri_ka": 1.0e3, "tri_kd": 1.0e-2},
}


def hanging_model(solver: str, device) -> newton.Model:
    builder = newton.ModelBuilder(up_axis=newton.Axis.Z, gravity=(0.0, 0.0, -9.81))
    builder.add_cloth_grid(pos=wp.vec3(0.0, 0.0, 1.0), rot=wp.quat_identity(), vel=wp.vec3(0.0), dim_x=12, dim_y=8,
                           cell_x=0.05, cell_y=0.05, mass=0.0004, fix_left=True, particle_radius=0.005,
                           **CLOTH_PARAMS[solver])
    if solver == "vbd":
        builder.color(include_bending=True)
    return builder.finalize(device=device)


def make_runner(solver: str, model: newton.Model):
    """A function that advances one frame, and whether it was graph-captured."""
    state0, state1 = model.state(), model.state()
    control = model.control()
    if solver == "ours":
        cloth = SolverClothXPBD(model, OURS)

        def frame():
            cloth.step(state0, state0, control, None, FRAME_DT)
    else:
        if solver == "xpbd":
            sim = newton.solvers.SolverXPBD(model, iterations=NEWTON_ITERATIONS)
        else:
            sim = newton.solvers.SolverVBD(model, iterations=NEWTON_ITERATIONS)
        model.soft_contact_ke = 1.0e3
        model.soft_contact_kd = 1.0e1
        model.soft_contact_mu = 0.5
        pipeline = newton.CollisionPipeline(model)
        contacts = pipeline.contacts()
        states = [state0, state1]

        def frame():
            for _ in range(SUBSTEPS):
                pipeline.collide(states[0], contacts)
                sim.step(states[0], states[1], control, contacts, FRAME_DT / SUBSTEPS)
                states[0], states[1] = states[1], states[0]  # even count: state0 holds the result

    frame()  # load kernels
    captured = False
    try:
        with wp.ScopedCapture(device=model.device) as cap:
            frame()
        graph = cap.graph
        captured = True
        return (lambda: wp.capture_launch(graph)), captured, state0
    except Exception:  # noqa: BLE001 - a solver that cannot be captured runs uncaptured
        return frame, captured, state0


def run(solver: str, scene: str, frames: int, device) -> dict:
    model = hanging_model(solver, device) if scene == "hanging" else build_drape(
        "sphere", device=device, color=solver == "vbd", **CLOTH_PARAMS[solver])
    x0 = model.particle_q.numpy().copy()
    frame, captured, state = make_runner(solver, model)
    wp.synchronize_device(model.device)
    start = time.perf_counter()
    for _ in range(frames):
        frame()
    wp.synchronize_device(model.device)
    seconds = (time.perf_counter() - start) / frames
    x = state.particle_q.numpy()
    out = {"solver": solver, "scene": scene, "ms_per_frame": 1e3 * seconds, "captured": captured,
           "finite": bool(np.all(np.isfinite(x)))}
    edges = model.edge_indices.numpy()[:, 2:]
    rest = np.linalg.norm(x0[edges[:, 0]] - x0[edges[:, 1]], axis=1)
    strain = np.abs(np.linalg.norm(x[edges[:, 0]] - x[edges[:, 1]], axis=1) / rest - 1.0)
    out["edge_strain_max"] = float(strain.max())
    out["edge_strain_mean"] = float(strain.mean())
    if scene == "hanging":
        out["sag"] = float(x0[:, 2].max() - x[:, 2].min())
    else:
        out.update(penetrations(model, state, "sphere"))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--frames", type=int, default=120)
    parser.add_argument("--out", default=None, help="write a Markdown table here")
    args = parser.parse_args()
    wp.config.quiet = True
    rows = []
    for scene in ("hanging", "drape"):
        for solver in ("ours", "xpbd", "vbd"):
            r = run(solver, scene, args.frames, args.device)
            print(r, flush=True)
            rows.append(r)
    lines = ["| scene | solver | ms/frame | captured | edge strain max | edge strain mean | sag [m] | "
             "vertices inside | centroids inside | finite |", "|" + "---|" * 10]
    names = {"ours": "SolverClothXPBD", "xpbd": "newton SolverXPBD", "vbd": "newton SolverVBD"}
    for r in rows:
        lines.append(
            f"| {r['scene']} | {names[r['solver']]} | {r['ms_per_frame']:.1f} | {r['captured']} | "
            f"{r['edge_strain_max']:.4f} | {r['edge_strain_mean']:.4f} | "
            f"{r.get('sag', float('nan')):.3f} | {r.get('vertices_inside', '-')} | {r.get('triangles_inside', '-')} | "
            f"{r['finite']} |")
    table = "\n".join(lines)
    print(table)
    if args.out:
        with open(args.out, "w") as f:
            f.write(f"<!-- python benchmarks/bench_cloth.py --device {args.device} --frames {args.frames} -->\n")
            f.write(table + "\n")


if __name__ == "__main__":
    main()

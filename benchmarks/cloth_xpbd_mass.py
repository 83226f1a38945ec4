# SPDX-License-Identifier: Apache-2.0
"""Newton's SolverXPBD on a hanging 12 x 8 cloth at two particle masses (docs/cloth.md): where its Jacobi
spring projection holds and where it diverges. Prints the lowest and highest particle height after 1 s.

    python benchmarks/cloth_xpbd_mass.py [--device cpu]
"""

from __future__ import annotations

import argparse

import warp as wp

import newton


def hang(mass: float, ke: float, kd: float, device: str) -> tuple[float, float]:
    builder = newton.ModelBuilder(up_axis=newton.Axis.Z, gravity=(0.0, 0.0, -9.81))
    builder.add_cloth_grid(pos=wp.vec3(0.0, 0.0, 1.0), rot=wp.quat_identity(), vel=wp.vec3(0.0), dim_x=12, dim_y=8,
                           cell_x=0.05, cell_y=0.05, mass=mass, fix_left=True, particle_radius=0.005,
                           add_springs=True, spring_ke=ke, spring_kd=kd)
    model = builder.finalize(device=device)
    solver = newton.solvers.SolverXPBD(model, iterations=10)
    s0, s1 = model.state(), model.state()
    for _ in range(60 * 10):  # 1 s in substeps of 1/600 s
        solver.step(s0, s1, None, None, 1.0 / 600.0)
        s0, s1 = s1, s0
    z = s0.particle_q.numpy()[:, 2]
    return float(z.min()), float(z.max())


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--device", default="cpu")
    args = p.parse_args()
    for mass, ke, kd in ((0.1, 1.0e3, 1.0), (0.0004, 4.0, 0.004), (0.0004, 1.0e3, 0.0), (0.0004, 1.0e3, 1.0)):
        zmin, zmax = hang(mass, ke, kd, args.device)
        print(f"mass {mass:g} kg, ke {ke:g}, kd {kd:g}: z from {zmin:.3f} to {zmax:.3f} m")


if __name__ == "__main__":
    main()

# SPDX-License-Identifier: Apache-2.0
"""Neighbour search, BVH against hash grid (the seed's comparison): one density pass over the Cube's particles.

For each structure: rebuild it over the particles, then sum the cubic-spline density over the neighbours
within the support radius; both must give the same densities. Times are per (build + pass), averaged over
``--repeats`` after a warm-up, with a device synchronisation around each.

    python benchmarks/bench_bvh.py --device cuda:0 --particles 125000 --out docs/neighbor_bvh.json
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import warp as wp

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sphere_newton.bench.accuracy import card_name  # noqa: E402
from sphere_newton.scene import make_scene  # noqa: E402
from sphere_newton.sph.smoothing import kernel_w  # noqa: E402


@wp.kernel
def density_hashgrid(grid: wp.uint64, x: wp.array[wp.vec3], m: float, h: float, rho: wp.array[float],
                     count: wp.array[wp.int32]):
    tid = wp.tid()
    i = wp.hash_grid_point_id(grid, tid)
    xi = x[i]
    s = float(0.0)
    c = int(0)
    q = wp.hash_grid_query(grid, xi, h, -1)
    j = int(0)
    while wp.hash_grid_query_next(q, j):
        r = wp.length(xi - x[j])
        if r < h:
            s += m * kernel_w(r, h, 0)
            c += 1
    rho[i] = s
    count[i] = c


@wp.kernel
def point_bounds(x: wp.array[wp.vec3], lo: wp.array[wp.vec3], hi: wp.array[wp.vec3]):
    i = wp.tid()
    lo[i] = x[i]
    hi[i] = x[i]


@wp.kernel
def density_bvh(bvh: wp.uint64, x: wp.array[wp.vec3], m: float, h: float, rho: wp.array[float],
                count: wp.array[wp.int32]):
    i = wp.tid()
    xi = x[i]
    s = float(0.0)
    c = int(0)
    q = wp.bvh_query_aabb(bvh, xi - wp.vec3(h), xi + wp.vec3(h))
    j = int(0)
    while wp.bvh_query_next(q, j):
        r = wp.length(xi - x[j])
        if r < h:
            s += m * kernel_w(r, h, 0)
            c += 1
    rho[i] = s
    count[i] = c


def timed(fn, device, repeats):
    fn()
    wp.synchronize_device(device)
    t0 = time.perf_counter()
    for _ in range(repeats):
        fn()
    wp.synchronize_device(device)
    return (time.perf_counter() - t0) / repeats


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--device", default=None)
    p.add_argument("--particles", type=int, default=125_000)
    p.add_argument("--repeats", type=int, default=50)
    p.add_argument("--out", default=None)
    args = p.parse_args()
    scene = make_scene("cube", particles=args.particles, device=args.device)
    for _ in range(10):  # let the block fall and splash, so the order is no longer the lattice's
        scene.stepper.step()
    device = scene.model.device
    x = scene.state.particle_q
    n = x.shape[0]
    h = scene.fluid.support_radius
    m = float(scene.model.particle_mass.numpy()[0])
    rho_g, rho_b = wp.zeros(n, dtype=float, device=device), wp.zeros(n, dtype=float, device=device)
    cnt_g, cnt_b = wp.zeros(n, dtype=wp.int32, device=device), wp.zeros(n, dtype=wp.int32, device=device)
    grid = wp.HashGrid(128, 128, 128, device=device)
    lo, hi = wp.zeros(n, dtype=wp.vec3, device=device), wp.zeros(n, dtype=wp.vec3, device=device)
    wp.launch(point_bounds, n, inputs=[x, lo, hi], device=device)
    bvh = wp.Bvh(lo, hi)

    def hashgrid_step():
        grid.build(x, h)
        wp.launch(density_hashgrid, n, inputs=[grid.id, x, m, h, rho_g, cnt_g], device=device)

    def bvh_rebuild_step():
        wp.launch(point_bounds, n, inputs=[x, lo, hi], device=device)
        bvh.rebuild()
        wp.launch(density_bvh, n, inputs=[bvh.id, x, m, h, rho_b, cnt_b], device=device)

    def bvh_refit_step():
        wp.launch(point_bounds, n, inputs=[x, lo, hi], device=device)
        bvh.refit()
        wp.launch(density_bvh, n, inputs=[bvh.id, x, m, h, rho_b, cnt_b], device=device)

    rows = []
    for name, fn in (("hashgrid", hashgrid_step), ("bvh_rebuild", bvh_rebuild_step), ("bvh_refit", bvh_refit_step)):
        t = timed(fn, device, args.repeats)
        rows.append({"card": card_name(str(device)), "variant": name, "particles": n, "seconds_per_pass": t,
                     "passes_per_second": 1.0 / t,
                     "command": "python benchmarks/bench_bvh.py " + " ".join(sys.argv[1:])})
    agree = float(np.abs(rho_g.numpy() - rho_b.numpy()).max() / rho_g.numpy().max())
    nbrs = float(cnt_g.numpy().mean())
    for r in rows:
        r["density_max_relative_difference"] = agree
        r["neighbours_mean"] = nbrs
        print(f"{r['card']} {r['variant']:<12} {n} particles: {1e3 * r['seconds_per_pass']:.3f} ms per build+density "
              f"({nbrs:.1f} neighbours, densities agree to {agree:.1e})")
    if args.out:
        Path(args.out).write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())

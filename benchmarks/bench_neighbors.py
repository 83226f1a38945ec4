# SPDX-License-Identifier: Apache-2.0
"""Neighbour traversal, Warp's HashGrid against compact cell ranges: one density and one force-like pass.

``hashgrid``: ``wp.HashGrid`` (no groups), 27 cells per query through its point-id indirection.
``rows``: particles radix-sorted by dense cell index over the fluid's box and gathered into that order, a
prefix sum of the cell counts as cell offsets, and each query reading 9 contiguous rows of 3 cells
(``offsets[row + x0] .. offsets[row + x1 + 1]``) straight from the sorted arrays. Both must give the same
densities. Times are per pass (and per build), averaged after a warm-up.

    python benchmarks/bench_neighbors.py --device cuda:0 --particles 125000 --out docs/neighbor_rows.json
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
from sphere_newton.sph.smoothing import kernel_grad, kernel_w  # noqa: E402


@wp.kernel
def density_hashgrid(grid: wp.uint64, x: wp.array[wp.vec3], m: float, h: float, rho: wp.array[float]):
    tid = wp.tid()
    i = wp.hash_grid_point_id(grid, tid)
    xi = x[i]
    s = float(0.0)
    q = wp.hash_grid_query(grid, xi, h)
    j = int(0)
    while wp.hash_grid_query_next(q, j):
        d = xi - x[j]
        r2 = wp.dot(d, d)
        if r2 < h * h:
            s += m * kernel_w(wp.sqrt(r2), h, 0)
    rho[i] = s


@wp.kernel
def forces_hashgrid(grid: wp.uint64, x: wp.array[wp.vec3], v: wp.array[wp.vec3], rho: wp.array[float],
                    m: float, h: float, a_out: wp.array[wp.vec3]):
    tid = wp.tid()
    i = wp.hash_grid_point_id(grid, tid)
    xi = x[i]
    vi = v[i]
    pi = rho[i] - 1000.0
    a = wp.vec3(0.0)
    q = wp.hash_grid_query(grid, xi, h)
    j = int(0)
    while wp.hash_grid_query_next(q, j):
        d = xi - x[j]
        if wp.dot(d, d) >= h * h or j == i:
            continue
        a -= m * (pi + rho[j] - 1000.0) * kernel_grad(d, h, 0) + 1.0e-3 * (vi - v[j])
    a_out[i] = a


@wp.func
def cell_of(x: wp.vec3, lo: wp.vec3, inv: float, dims: wp.vec3i) -> wp.vec3i:
    c = (x - lo) * inv
    return wp.vec3i(wp.clamp(int(c[0]), 0, dims[0] - 1), wp.clamp(int(c[1]), 0, dims[1] - 1),
                    wp.clamp(int(c[2]), 0, dims[2] - 1))


@wp.kernel
def cell_keys(x: wp.array[wp.vec3], lo: wp.vec3, inv: float, dims: wp.vec3i, keys: wp.array[wp.int32],
              ids: wp.array[wp.int32], counts: wp.array[wp.int32]):
    i = wp.tid()
    c = cell_of(x[i], lo, inv, dims)
    k = (c[2] * dims[1] + c[1]) * dims[0] + c[0]
    keys[i] = k
    ids[i] = i
    wp.atomic_add(counts, k, 1)


@wp.kernel
def gather(ids: wp.array[wp.int32], x: wp.array[wp.vec3], v: wp.array[wp.vec3], xs: wp.array[wp.vec3],
           vs: wp.array[wp.vec3]):
    k = wp.tid()
    i = ids[k]
    xs[k] = x[i]
    vs[k] = v[i]


@wp.kernel
def density_rows(xs: wp.array[wp.vec3], offsets: wp.array[wp.int32], lo: wp.vec3, inv: float, dims: wp.vec3i,
                 m: float, h: float, rho: wp.array[float]):
    i = wp.tid()
    xi = xs[i]
    c = cell_of(xi, lo, inv, dims)
    x0 = wp.max(c[0] - 1, 0)
    x1 = wp.min(c[0] + 1, dims[0] - 1)
    s = float(0.0)
    for dz in range(-1, 2):
        z = c[2] + dz
        if z < 0 or z >= dims[2]:
            continue
        for dy in range(-1, 2):
            y = c[1] + dy
            if y < 0 or y >= dims[1]:
                continue
            row = (z * dims[1] + y) * dims[0]
            for j in range(offsets[row + x0], offsets[row + x1 + 1]):
                d = xi - xs[j]
                r2 = wp.dot(d, d)
                if r2 < h * h:
                    s += m * kernel_w(wp.sqrt(r2), h, 0)
    rho[i] = s


@wp.kernel
def forces_rows(xs: wp.array[wp.vec3], vs: wp.array[wp.vec3], rho: wp.array[float], offsets: wp.array[wp.int32],
                lo: wp.vec3, inv: float, dims: wp.vec3i, m: float, h: float, a_out: wp.array[wp.vec3]):
    i = wp.tid()
    xi = xs[i]
    vi = vs[i]
    pi = rho[i] - 1000.0
    c = cell_of(xi, lo, inv, dims)
    x0 = wp.max(c[0] - 1, 0)
    x1 = wp.min(c[0] + 1, dims[0] - 1)
    a = wp.vec3(0.0)
    for dz in range(-1, 2):
        z = c[2] + dz
        if z < 0 or z >= dims[2]:
            continue
        for dy in range(-1, 2):
            y = c[1] + dy
            if y < 0 or y >= dims[1]:
                continue
            row = (z * dims[1] + y) * dims[0]
            for j in range(offsets[row + x0], offsets[row + x1 + 1]):
                d = xi - xs[j]
                if wp.dot(d, d) >= h * h or j == i:
                    continue
                a -= m * (pi + rho[j] - 1000.0) * kernel_grad(d, h, 0) + 1.0e-3 * (vi - vs[j])
    a_out[i] = a


def timed(fn, device, repeats):
    fn()
    wp.synchronize_device(device)
    t0 = time.perf_counter()
    for _ in range(repeats):
        fn()
    wp.synchronize_device(device)
    return (time.perf_counter() - t0) / repeats * 1e3


def measure(n_req: int, device, repeats: int) -> dict:
    """Both traversals on a jittered, shuffled lattice cube of about ``n_req`` particles."""
    side = round(n_req ** (1.0 / 3.0))
    n = side**3
    spacing = 0.01
    h = 2.0 * spacing
    rng = np.random.default_rng(0)
    g = (np.stack(np.meshgrid(*[np.arange(side)] * 3, indexing="ij"), -1).reshape(-1, 3) + 0.5) * spacing
    g += rng.normal(0.0, 0.05 * spacing, g.shape)
    rng.shuffle(g)  # the order a simulation leaves the state in after mixing
    m = 1000.0 * spacing**3
    x = wp.array(g.astype(np.float32), dtype=wp.vec3, device=device)
    v = wp.array(rng.normal(0, 0.1, g.shape).astype(np.float32), dtype=wp.vec3, device=device)
    rho = wp.zeros(n, dtype=float, device=device)
    acc = wp.zeros(n, dtype=wp.vec3, device=device)
    grid = wp.HashGrid(128, 128, 128, device=device)
    grid.reserve(n)

    def hg_build():
        grid.build(x, h)

    def hg_density():
        wp.launch(density_hashgrid, dim=n, inputs=[grid.id, x, m, h, rho], device=device)

    def hg_forces():
        wp.launch(forces_hashgrid, dim=n, inputs=[grid.id, x, v, rho, m, h, acc], device=device)

    t_hg_build = timed(hg_build, device, repeats)
    t_hg_density = timed(hg_density, device, repeats)
    rho_hg = rho.numpy().copy()
    t_hg_forces = timed(hg_forces, device, repeats)

    lo_np = g.min(axis=0) - 1e-4
    dims_np = np.ceil((g.max(axis=0) + 1e-4 - lo_np) / h).astype(int)
    lo, inv, dims = wp.vec3(*lo_np), 1.0 / h, wp.vec3i(*dims_np)
    ncell = int(np.prod(dims_np))
    keys = wp.zeros(2 * n, dtype=wp.int32, device=device)
    ids = wp.zeros(2 * n, dtype=wp.int32, device=device)
    counts = wp.zeros(ncell + 1, dtype=wp.int32, device=device)
    offsets = wp.zeros(ncell + 1, dtype=wp.int32, device=device)
    xs = wp.zeros(n, dtype=wp.vec3, device=device)
    vs = wp.zeros(n, dtype=wp.vec3, device=device)

    def rows_build():
        counts.zero_()
        wp.launch(cell_keys, dim=n, inputs=[x, lo, inv, dims, keys, ids, counts], device=device)
        wp.utils.radix_sort_pairs(keys, ids, n)
        wp.utils.array_scan(counts, offsets, inclusive=False)
        wp.launch(gather, dim=n, inputs=[ids, x, v, xs, vs], device=device)

    def rows_density():
        wp.launch(density_rows, dim=n, inputs=[xs, offsets, lo, inv, dims, m, h, rho], device=device)

    def rows_forces():
        wp.launch(forces_rows, dim=n, inputs=[xs, vs, rho, offsets, lo, inv, dims, m, h, acc], device=device)

    t_rows_build = timed(rows_build, device, repeats)
    t_rows_density = timed(rows_density, device, repeats)
    perm = ids.numpy()[:n]
    rho_rows = np.empty(n)
    rho_rows[perm] = rho.numpy()
    t_rows_forces = timed(rows_forces, device, repeats)
    agree = float(np.max(np.abs(rho_rows - rho_hg)) / 1000.0)
    rec = {"card": card_name(device), "particles": n, "hashgrid_build_ms": t_hg_build,
           "hashgrid_density_ms": t_hg_density, "hashgrid_forces_ms": t_hg_forces,
           "rows_build_ms": t_rows_build, "rows_density_ms": t_rows_density, "rows_forces_ms": t_rows_forces,
           "densities_agree": agree}
    return rec


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--device", default=None)
    parser.add_argument("--particles", type=int, nargs="+", default=[125_000])
    parser.add_argument("--repeats", type=int, default=50)
    parser.add_argument("--out", default=None)
    args = parser.parse_args(argv)
    wp.init()
    device = wp.get_device(args.device)
    records = []
    for n_req in args.particles:
        rec = measure(n_req, device, args.repeats)
        print(rec, flush=True)
        records.append(rec)
    if args.out:
        Path(args.out).write_text(json.dumps(records, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())

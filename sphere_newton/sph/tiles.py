# SPDX-License-Identifier: Apache-2.0
"""The task-based density pass (``SPHConfig.neighbor_search = "tiles"``): a block of threads per cell.

The particles are sorted by cell exactly as for ``"cells"`` (:class:`~sphere_newton.sph.neighbors.NeighborSearch`:
radix sort of the cell keys, prefix sum of the cell counts, sorted positions). On that structure a *task* is a
run of at most :data:`TASK_WIDTH` consecutive sorted particles of one cell (a fuller cell gets several tasks).
:class:`CellTasks` lists them (a mark per sorted particle, a prefix sum, a scatter: all on the device, so a
captured step rebuilds them), and :func:`tiled_density` runs one block per task (``wp.launch_tiled``): the
block walks the 9 rows of 3 cells around its cell, stages each row's candidates in chunks of :data:`TILE`
through shared memory (positions and sorted ids, ``wp.tile_load``), and every lane tests the task's particles
it owns against the staged chunk, reading a candidate's mass and tag only once it is within the support
radius. The rest of the density pass (the boundary model's wall terms, the stores, the statistics) is
:func:`density_tail`, which ``compute_density`` shares.

Candidates are visited in the order of ``"cells"``: rows 0..8, sorted index ascending, so the fluid density
sums, the neighbour lists and everything after them are bit-identical on the CPU. The statistics stripe by
sorted index as the per-particle launch does by thread.

Lanes: a CUDA block gets :data:`BLOCK_DIM`; on the CPU Warp runs one lane per block (which then owns the whole
task) unless ``wp.config.enable_cpu_blocks`` is set, when cooperative fibers give every block its lanes. The
kernel has a module of its own because Warp compiles a module once per block width: the solver's other kernels
are not compiled a second time for it.
"""

from __future__ import annotations

import warp as wp

from .boundary import Colliders, sample_colliders
from .diagnostics import F_COUNT, F_ERR_SUM_DENSITY, F_RHO_MAX, S_DENSITY, S_NAN, S_NEIGHBORS, flag_divergence, \
    stripe_add, stripe_max
from .neighbors import CellGrid, cell_row
from .params import FluidParams
from .particles import FluidParticles, NeighborList, WallTerms
from .smoothing import kernel_w

TILE = wp.constant(32)
"""Candidates staged per shared-memory chunk (a row of 3 cells holds about 24 at h = 2 l)."""
TASK_WIDTH = 32
"""Sorted particles of one cell per task at most (about 8 in a cell at h = 2 l)."""
BLOCK_DIM = 32
"""Lanes per block asked of ``wp.launch_tiled`` (what a CUDA block gets)."""

# The module's own block size is the tiled launch's: every kernel here then compiles once, for 32 lanes, and
# Warp's ahead-of-time compile (benchmarks/warp_aot.py) writes that variant. With Warp's default of 256 the
# tiled launch needed a second build of the module at first use on a GPU, longer than a benchmark part's
# timeout (2026-12-21, H100: the `tiles` rows never came).
wp.set_module_options({"block_dim": BLOCK_DIM})


@wp.func
def record_neighbor(ids: wp.array[wp.int32], n: int, i: int, count: int, capacity: int, j: int):
    if count < capacity:
        ids[count * n + i] = j


@wp.func
def density_tail(
    params: FluidParams,
    colliders: Colliders,
    body_q: wp.array[wp.transform],
    body_qd: wp.array[wp.spatial_vector],
    fp: FluidParticles,
    nb: NeighborList,
    walls: WallTerms,
    gravity: wp.array[wp.vec3],
    status: wp.array[wp.int32],
    stats: wp.array[wp.float32],
    i: int,
    stripe: int,
    rho_fluid: float,
    count: int,
):
    """The density pass after the fluid sum ``rho_fluid`` over ``count`` neighbours of fluid particle ``i``:
    the list length, the boundary model's wall density and terms, the stores, the statistics (striped by
    ``stripe``) and the divergence flags (NaN, density blow-up, a full list)."""
    rho = rho_fluid
    xi = fp.x[i]
    w = fp.world[i]
    nb.count[i] = wp.min(count, params.max_neighbors)
    if count > params.max_neighbors:
        flag_divergence(status, stats, S_NEIGHBORS, float(count))
    rho0 = fp.rest_density[i]
    grad = wp.vec3(0.0)
    support = wp.vec3(0.0)
    tangent = wp.mat33(0.0)
    flux = float(0.0)
    if params.wall_density != 0:
        gamma, gv, d_min, n_min, sup, tan, k_min, fl = sample_colliders(colliders, body_q, body_qd, xi, w,
                                                                        params.h, gravity[wp.max(w, 0)])
        rho += rho0 * gamma
        grad = gv
        support = sup
        tangent = tan
        flux = fl
    fp.density[i] = rho
    walls.grad[i] = grad
    walls.support[i] = support
    walls.tangent[i] = tangent
    walls.flux[i] = flux
    ratio = rho / rho0
    stripe_max(stats, F_RHO_MAX, stripe, ratio)
    stripe_add(stats, F_COUNT, stripe, 1.0)
    stripe_add(stats, F_ERR_SUM_DENSITY, stripe, wp.max(ratio - 1.0, 0.0))
    if not wp.isfinite(rho):
        flag_divergence(status, stats, S_NAN, rho)
    elif ratio > params.max_density_ratio:
        flag_divergence(status, stats, S_DENSITY, ratio)


@wp.kernel
def mark_tasks(keys: wp.array[wp.int32], offsets: wp.array[wp.int32], width: int, marks: wp.array[wp.int32]):
    """1 where sorted particle ``k`` starts a task: the first of its cell, or ``width`` after a task start."""
    k = wp.tid()
    first = offsets[keys[k]]
    marks[k] = wp.where((k - first) % width == 0, 1, 0)


@wp.kernel
def write_tasks(marks: wp.array[wp.int32], scan: wp.array[wp.int32], tasks: wp.array[wp.int32]):
    """``tasks[t]``: the first sorted particle of task ``t`` (``scan`` is the inclusive prefix sum of the marks)."""
    k = wp.tid()
    if marks[k] != 0:
        tasks[scan[k] - 1] = k


@wp.kernel
def tiled_density(
    params: FluidParams,
    colliders: Colliders,
    body_q: wp.array[wp.transform],
    body_qd: wp.array[wp.spatial_vector],
    cells: CellGrid,
    keys: wp.array[wp.int32],
    tasks: wp.array[wp.int32],
    scan: wp.array[wp.int32],
    width: int,
    particles: int,
    fp: FluidParticles,
    nb: NeighborList,
    walls: WallTerms,
    gravity: wp.array[wp.vec3],
    status: wp.array[wp.int32],
    stats: wp.array[wp.float32],
):
    """``compute_density`` with one block per task (see the module): the same densities, wall terms and
    neighbour list, the candidates of the task's 27 cells staged through shared memory. Lane ``l`` of a
    ``b``-lane block owns the task's particles ``start + l, start + l + b, ...``; their running sums wait in
    ``fp.density`` / ``nb.count`` between staged chunks (float32 either way, so the sums are unchanged)."""
    task, lane = wp.tid()
    if task >= scan[particles - 1]:  # the whole block: more blocks are launched than there are tasks
        return
    lanes = wp.block_dim()
    start = tasks[task]
    key = keys[start]
    cell_count = cells.dims[0] * cells.dims[1] * cells.dims[2]
    end = particles
    if key < cell_count:
        end = cells.offsets[key + 1]
    end = wp.min(end, start + width)
    if key == cell_count:  # the non-fluid particles, sorted past the last cell (the whole block)
        for k in range(start + lane, end, lanes):
            nb.count[cells.ids[k]] = 0
        return
    for k in range(start + lane, end, lanes):
        i = cells.ids[k]
        fp.density[i] = fp.mass[i] * kernel_w(0.0, params.h, params.kernel)
        nb.count[i] = 0
    c = wp.vec3i(key % cells.dims[0], (key // cells.dims[0]) % cells.dims[1], key // (cells.dims[0] * cells.dims[1]))
    h2 = params.h * params.h
    n = nb.count.shape[0]
    cap = params.max_neighbors
    for row in range(9):
        span = cell_row(cells, c, row)
        for base in range(span[0], span[1], TILE):
            # cooperative: every lane of the block reaches these loads (the rows are the task's cell's)
            tx = wp.tile_load(cells.x, shape=TILE, offset=base, storage="shared")
            tj = wp.tile_load(cells.ids, shape=TILE, offset=base, storage="shared")
            staged = wp.min(TILE, span[1] - base)
            for k in range(start + lane, end, lanes):
                i = cells.ids[k]
                xi = fp.x[i]
                w = fp.world[i]
                rho = fp.density[i]
                count = nb.count[i]
                for q in range(staged):
                    xij = xi - tx[q]
                    r2 = wp.dot(xij, xij)
                    if r2 >= h2:
                        continue
                    j = tj[q]
                    if fp.world[j] != w or j == i:
                        continue
                    record_neighbor(nb.ids, n, i, count, cap, j)
                    count += 1
                    rho += fp.mass[j] * kernel_w(wp.sqrt(r2), params.h, params.kernel)
                fp.density[i] = rho
                nb.count[i] = count
    for k in range(start + lane, end, lanes):
        i = cells.ids[k]
        density_tail(params, colliders, body_q, body_qd, fp, nb, walls, gravity, status, stats, i, k, fp.density[i],
                     nb.count[i])


class CellTasks:
    """The task list over a ``"tiles"`` neighbour search's sorted cells, and the tiled density launch.

    Args:
        neighbors: The :class:`~sphere_newton.sph.neighbors.NeighborSearch` (traversal ``"tiles"``) whose
            sorted keys, cell offsets and sorted arrays the tasks cover.
        width: Sorted particles per task at most (a cell with more gets several tasks).
        block_dim: Lanes per block asked of ``wp.launch_tiled`` (on the CPU Warp gives 1 unless
            ``wp.config.enable_cpu_blocks``); the kernel strides over the task's particles by the lanes it got.
    """

    def __init__(self, neighbors, width: int = TASK_WIDTH, block_dim: int = BLOCK_DIM):
        self.neighbors = neighbors
        device = neighbors.model.device
        n = max(neighbors.model.particle_count, 1)
        self.width = int(width)
        self.block_dim = int(block_dim)
        self.marks = wp.zeros(n, dtype=wp.int32, device=device)
        self.scan = wp.zeros(n, dtype=wp.int32, device=device)
        self.tasks = wp.zeros(n, dtype=wp.int32, device=device)

    def build(self) -> None:
        """List the tasks of the neighbour search's last build (device only: capturable)."""
        nbs = self.neighbors
        n = nbs.model.particle_count
        device = nbs.model.device
        wp.launch(mark_tasks, dim=n, inputs=[nbs.keys, nbs.offsets, self.width, self.marks], device=device)
        wp.utils.array_scan(self.marks, self.scan, inclusive=True)
        wp.launch(write_tasks, dim=n, inputs=[self.marks, self.scan, self.tasks], device=device)

    def density(self, params: FluidParams, colliders: Colliders, body_q: wp.array, body_qd: wp.array,
                fp: FluidParticles, nb: NeighborList, walls: WallTerms, gravity: wp.array, status: wp.array,
                stats: wp.array) -> None:
        """Build the tasks and run :func:`tiled_density` (one block per task; as many blocks as particles, the
        most there can be, so that nothing is read back)."""
        self.build()
        nbs = self.neighbors
        n = nbs.model.particle_count
        wp.launch_tiled(
            tiled_density, dim=[n], block_dim=self.block_dim,
            inputs=[params, colliders, body_q, body_qd, nbs.cells, nbs.keys, self.tasks, self.scan, self.width, n,
                    fp, nb, walls, gravity, status, stats],
            device=nbs.model.device,
        )

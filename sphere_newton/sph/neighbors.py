# SPDX-License-Identifier: Apache-2.0
"""Neighbour search: the fluid solver's own grid over the fluid particles of every world.

Two structures, chosen by ``SPHConfig.neighbor_search``:

- **Warp's** ``wp.HashGrid`` (``"hashgrid"``, ``"sorted"``): a query visits the 27 cells around a point
  through the grid's point-id indirection.
- **Compact cell ranges** (``"cells"``): the particles are radix-sorted by the index of their cell in a dense
  grid over the domain, a prefix sum of the cell counts gives each cell's first sorted index, and a query
  reads 9 contiguous rows of 3 cells (``offsets[row + x0] .. offsets[row + x1 + 1]``) from a sorted copy of
  the positions, so the candidates of neighbouring threads are neighbouring memory. ``"tiles"`` builds the same
  structure; its density pass runs a block of threads per cell (:mod:`sphere_newton.sph.tiles`).

Worlds are kept apart by placing each world's particles at its own place on a lattice before they go into
the grid (``grid_point``), not by Warp's per-cell group filter, whose two binary searches per cell cost more
than the neighbour loop itself. ``tag[j]`` is the world of an active fluid particle and :data:`NOT_FLUID`
otherwise, so a kernel keeps candidate ``j`` of particle ``i`` only when it lies within the support radius
and ``tag[j] == tag[i]`` (where the hash grid's periodic cells bring another world into a query, the tag
tells). Kernels run particle ``order[tid]`` on thread ``tid``: cell order, so neighbouring threads read
neighbouring particles.
"""

from __future__ import annotations

import math

import numpy as np
import warp as wp

import newton

from .params import ACTIVE, FluidParams

NOT_FLUID = wp.constant(-(2**30))
TRAVERSAL_HASHGRID = wp.constant(0)
TRAVERSAL_CELLS = wp.constant(1)
MAX_CELLS = 1 << 27


@wp.struct
class CellGrid:
    """The compact-cell-range structure as kernels see it (one-element arrays when not in use)."""

    lower: wp.vec3
    inv_cell: float
    dims: wp.vec3i
    offsets: wp.array[wp.int32]  # first sorted index of each cell; offsets[cells] = particles in cells
    ids: wp.array[wp.int32]  # sorted index -> particle index
    x: wp.array[wp.vec3]  # positions in sorted order


@wp.func
def world_offset(shift: wp.vec3, lattice: int, w: int) -> wp.vec3:
    """Where world ``w`` sits in the grid: its place on a ``lattice``^3 lattice of pitch ``shift``."""
    if w <= 0:
        return wp.vec3(0.0)
    return wp.vec3(
        float(w % lattice) * shift[0], float((w // lattice) % lattice) * shift[1],
        float(w // (lattice * lattice)) * shift[2],
    )


@wp.func
def grid_point(params: FluidParams, x: wp.vec3, w: int) -> wp.vec3:
    """The point at which a particle of world ``w`` at ``x`` is stored in (and queries) the grid."""
    return x + world_offset(params.grid_shift, params.grid_lattice, w)


@wp.func
def cell_coords(g: CellGrid, p: wp.vec3) -> wp.vec3i:
    c = (p - g.lower) * g.inv_cell
    return wp.vec3i(wp.clamp(int(wp.floor(c[0])), 0, g.dims[0] - 1), wp.clamp(int(wp.floor(c[1])), 0, g.dims[1] - 1),
                    wp.clamp(int(wp.floor(c[2])), 0, g.dims[2] - 1))


@wp.func
def cell_row(g: CellGrid, c: wp.vec3i, r: int) -> wp.vec2i:
    """Sorted-index range ``[start, end)`` of row ``r`` (0..8) of the 3 x 3 x 3 cells around cell ``c``."""
    y = c[1] + r % 3 - 1
    z = c[2] + r // 3 - 1
    if y < 0 or y >= g.dims[1] or z < 0 or z >= g.dims[2]:
        return wp.vec2i(0, 0)
    row = (z * g.dims[1] + y) * g.dims[0]
    x0 = wp.max(c[0] - 1, 0)
    x1 = wp.min(c[0] + 1, g.dims[0] - 1)
    return wp.vec2i(g.offsets[row + x0], g.offsets[row + x1 + 1])


@wp.func
def particle_tag(flags: wp.array[wp.int32], rest_density: wp.array[float], world: wp.array[wp.int32], i: int) -> int:
    if (flags[i] & ACTIVE) != 0 and rest_density[i] > 0.0:
        return world[i]
    return NOT_FLUID


@wp.kernel
def tag_particles(
    params: FluidParams,
    x: wp.array[wp.vec3],
    flags: wp.array[wp.int32],
    rest_density: wp.array[float],
    world: wp.array[wp.int32],
    points: wp.array[wp.vec3],
    tag: wp.array[wp.int32],
):
    i = wp.tid()
    tag[i] = particle_tag(flags, rest_density, world, i)
    points[i] = grid_point(params, x[i], world[i])


@wp.kernel
def hash_grid_order(grid: wp.uint64, order: wp.array[wp.int32]):
    t = wp.tid()
    order[t] = wp.hash_grid_point_id(grid, t)


@wp.kernel
def cell_keys(
    params: FluidParams,
    g: CellGrid,
    x: wp.array[wp.vec3],
    flags: wp.array[wp.int32],
    rest_density: wp.array[float],
    world: wp.array[wp.int32],
    tag: wp.array[wp.int32],
    keys: wp.array[wp.int32],
    ids: wp.array[wp.int32],
    counts: wp.array[wp.int32],
):
    """Each particle's cell (non-fluid ones past the last cell, so no range holds them) and the cell counts."""
    i = wp.tid()
    t = particle_tag(flags, rest_density, world, i)
    tag[i] = t
    key = g.dims[0] * g.dims[1] * g.dims[2]
    if t != NOT_FLUID:
        c = cell_coords(g, grid_point(params, x[i], world[i]))
        key = (c[2] * g.dims[1] + c[1]) * g.dims[0] + c[0]
    keys[i] = key
    ids[i] = i
    wp.atomic_add(counts, key, 1)


@wp.kernel
def sorted_positions(ids: wp.array[wp.int32], x: wp.array[wp.vec3], xs: wp.array[wp.vec3]):
    k = wp.tid()
    xs[k] = x[ids[k]]


class NeighborSearch:
    """The grid of cell size ``radius`` over all particles, worlds apart on a lattice (see the module).

    Storage is reserved up front so :meth:`build` can be graph-captured.

    Args:
        model: The Newton model.
        radius: Cell size and query radius [m] (the support radius).
        traversal: ``"hashgrid"`` (Warp's HashGrid) or ``"cells"`` / ``"tiles"`` (compact cell ranges; after
            :meth:`build`, ``keys[:n]`` holds the sorted cell keys, past the last cell for non-fluid particles).
        lower: Lower corner of world 0's domain [m] (compact cell ranges only).
        lattice_extent: Extent of the lattice of all worlds' domains [m] (compact cell ranges only).
    """

    def __init__(self, model: newton.Model, radius: float, traversal: str = "hashgrid", lower=None,
                 lattice_extent=None, dim: int = 128):
        self.model = model
        self.radius = radius
        device = model.device
        n = max(model.particle_count, 1)
        self.traversal = traversal
        self.dim = dim  # HashGrid cells per axis
        self.tag = wp.zeros(n, dtype=wp.int32, device=device)
        self.grid = None
        cells = CellGrid()
        if traversal == "hashgrid":
            self.grid = wp.HashGrid(dim, dim, dim, device=device)
            self.grid.reserve(n)
            self.points = wp.zeros(n, dtype=wp.vec3, device=device)
            self.order = wp.zeros(n, dtype=wp.int32, device=device)
            cells.lower, cells.inv_cell, cells.dims = wp.vec3(0.0), 1.0, wp.vec3i(1, 1, 1)
            cells.offsets = wp.zeros(2, dtype=wp.int32, device=device)
            cells.ids = wp.zeros(1, dtype=wp.int32, device=device)
            cells.x = wp.zeros(1, dtype=wp.vec3, device=device)
        elif traversal in ("cells", "tiles"):
            if lower is None:
                raise ValueError(f"SPHConfig.neighbor_search={traversal!r} needs a domain: a container shape "
                                 "(sph:container) or SPHConfig.domain_lower/domain_upper")
            dims = np.maximum(np.ceil(np.asarray(lattice_extent, dtype=float) / radius).astype(int) + 1, 1)
            count = int(np.prod(dims))
            if count > MAX_CELLS:
                raise ValueError(f"SPHConfig.neighbor_search={traversal!r} would need {count} cells for this domain "
                                 f"(at most {MAX_CELLS}); use 'hashgrid' or 'sorted'")
            self.keys = wp.zeros(2 * n, dtype=wp.int32, device=device)  # radix sort needs twice the length
            self.sorted_ids = wp.zeros(2 * n, dtype=wp.int32, device=device)
            self.counts = wp.zeros(count + 1, dtype=wp.int32, device=device)
            self.offsets = wp.zeros(count + 1, dtype=wp.int32, device=device)
            self.order = self.sorted_ids[:n]
            cells.lower = wp.vec3(*(float(v) for v in lower))
            cells.inv_cell = 1.0 / radius
            cells.dims = wp.vec3i(*(int(v) for v in dims))
            cells.offsets = self.offsets
            cells.ids = self.order
            cells.x = wp.zeros(n, dtype=wp.vec3, device=device)
        else:
            raise ValueError(f"unknown traversal {traversal!r}")
        self.cells = cells

    @property
    def grid_id(self) -> int:
        """The HashGrid's id for kernels (0 with compact cell ranges, where kernels do not query it)."""
        return self.grid.id if self.grid is not None else 0

    @staticmethod
    def world_lattice(model: newton.Model, extent: np.ndarray, radius: float) -> tuple[tuple[float, float, float], int]:
        """The lattice that keeps ``model.world_count`` worlds, each ``extent`` wide, apart in the grid."""
        worlds = max(int(getattr(model, "world_count", 1) or 1), 1)
        lattice = max(math.ceil(round(worlds ** (1.0 / 3.0), 9)), 1)
        pitch = np.asarray(extent, dtype=float) + 2.0 * radius
        return (float(pitch[0]), float(pitch[1]), float(pitch[2])), lattice

    def build(self, params: FluidParams, x: wp.array, flags: wp.array, rest_density: wp.array,
              world: wp.array) -> wp.array:
        """Rebuild over the particles at ``x``; returns the per-particle ``tag`` array (see the module)."""
        n = self.model.particle_count
        device = self.model.device
        if self.grid is not None:
            wp.launch(tag_particles, dim=n, inputs=[params, x, flags, rest_density, world, self.points, self.tag],
                      device=device)
            self.grid.build(self.points, self.radius)
            wp.launch(hash_grid_order, dim=n, inputs=[self.grid.id, self.order], device=device)
        else:
            self.counts.zero_()
            wp.launch(cell_keys, dim=n,
                      inputs=[params, self.cells, x, flags, rest_density, world, self.tag, self.keys,
                              self.sorted_ids, self.counts], device=device)
            wp.utils.radix_sort_pairs(self.keys, self.sorted_ids, n)
            wp.utils.array_scan(self.counts, self.offsets, inclusive=False)
            wp.launch(sorted_positions, dim=n, inputs=[self.order, x, self.cells.x], device=device)
        return self.tag

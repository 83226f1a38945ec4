# SPDX-License-Identifier: Apache-2.0
"""Neighbour search: the fluid solver's own ``wp.HashGrid``, grouped by world."""

from __future__ import annotations

import warp as wp

import newton


class NeighborSearch:
    """A hash grid of cell size ``radius`` over all particles, built with ``groups=particle_world`` so a
    query (``wp.hash_grid_query(grid, x, radius, world)``) only sees particles of the same world.

    Kernels iterate ``i = wp.hash_grid_point_id(grid, tid)``, i.e. in cell order, so neighbouring threads
    read neighbouring particles. Storage is reserved up front so :meth:`build` can be graph-captured.
    """

    def __init__(self, model: newton.Model, radius: float, dim: int = 128):
        self.model = model
        self.radius = radius
        self.grid = wp.HashGrid(dim, dim, dim, device=model.device)
        self.grid.reserve(max(model.particle_count, 1), with_groups=True)

    def build(self, points: wp.array, groups: wp.array) -> None:
        """Rebuild over ``points``, grouped by world (``groups``, one world index per point)."""
        self.grid.build(points, self.radius, groups=groups)

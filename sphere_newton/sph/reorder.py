# SPDX-License-Identifier: Apache-2.0
"""The particle arrays a fluid step works on, optionally reordered by grid cell.

With ``SPHConfig.neighbor_search = "hashgrid"`` the step works in place on the Newton state and model
arrays. With ``"sorted"`` or ``"cells"`` it first sorts the particles by grid cell (the neighbour search's own
radix sort gives the order), gathers every per-particle array into that order (the pressure method's carried
arrays too), steps there, and scatters the results back: within a step, the neighbours of a particle are then
neighbours in memory too, so a GPU reads them coalesced. Particle indices seen by the user (and by other
solvers) never change.
"""

from __future__ import annotations

import warp as wp

from .particles import FluidParticles, ParticleView


@wp.kernel
def gather_particles(perm: wp.array[wp.int32], src: FluidParticles, dst: FluidParticles):
    t = wp.tid()
    i = perm[t]
    dst.pressure[t] = src.pressure[i]  # a method may read the last substep's pressure (DFSPH's wall term)
    dst.x[t] = src.x[i]
    dst.v[t] = src.v[i]
    dst.mass[t] = src.mass[i]
    dst.flags[t] = src.flags[i]
    dst.world[t] = src.world[i]
    dst.rest_density[t] = src.rest_density[i]


@wp.kernel
def scatter_particles(perm: wp.array[wp.int32], src: FluidParticles, dst: FluidParticles):
    t = wp.tid()
    i = perm[t]
    dst.x[i] = src.x[t]
    dst.v[i] = src.v[t]
    dst.flags[i] = src.flags[t]
    dst.density[i] = src.density[t]
    dst.pressure[i] = src.pressure[t]


@wp.kernel
def gather_values(perm: wp.array[wp.int32], src: wp.array[float], dst: wp.array[float]):
    t = wp.tid()
    dst[t] = src[perm[t]]


@wp.kernel
def scatter_values(perm: wp.array[wp.int32], src: wp.array[float], dst: wp.array[float]):
    t = wp.tid()
    dst[perm[t]] = src[t]


class CellReorder:
    """Cell-ordered work copies of the particle arrays (the ``"sorted"`` and ``"cells"`` variants)."""

    def __init__(self, model, carried: int):
        n = max(model.particle_count, 1)
        device = model.device
        self.perm = wp.zeros(n, dtype=wp.int32, device=device)

        def like(dtype):
            return wp.zeros(n, dtype=dtype, device=device)

        self.view = ParticleView(
            x=like(wp.vec3), v=like(wp.vec3), density=like(float), pressure=like(float), mass=like(float),
            flags=like(wp.int32), world=like(wp.int32), rest_density=like(float),
            carried=[like(float) for _ in range(carried)],
        )

    def gather(self, order: wp.array, src: ParticleView, count: int) -> ParticleView:
        """Copy ``src`` into the cell order ``order`` of a neighbour search built on ``src.x``."""
        w = self.view
        device = self.perm.device
        wp.copy(self.perm, order, count=count)
        wp.launch(gather_particles, dim=count, inputs=[self.perm, src.fluid(), w.fluid()], device=device)
        for a, b in zip(src.carried, w.carried, strict=True):
            wp.launch(gather_values, dim=count, inputs=[self.perm, a, b], device=device)
        return w

    def scatter(self, dst: ParticleView, count: int) -> None:
        """Write the step's results (positions, velocities, flags, density, pressure, carried arrays) back."""
        w = self.view
        device = self.perm.device
        wp.launch(scatter_particles, dim=count, inputs=[self.perm, w.fluid(), dst.fluid()], device=device)
        for a, b in zip(w.carried, dst.carried, strict=True):
            wp.launch(scatter_values, dim=count, inputs=[self.perm, a, b], device=device)

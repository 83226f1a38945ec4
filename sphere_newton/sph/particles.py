# SPDX-License-Identifier: Apache-2.0
"""The per-particle arrays of a fluid substep, as one Python view and as the Warp structs kernels take.

Kernels receive the fluid's particle arrays as one :class:`FluidParticles` struct, the substep's neighbour
list as :class:`NeighborList` and the boundary model's per-particle wall terms as :class:`WallTerms`, instead
of a dozen loose arrays each.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import warp as wp

import newton

ACTIVE = wp.constant(int(newton.ParticleFlags.ACTIVE))
INFLOW = wp.constant(1 << 8)
"""A particle flag of sphere-newton's own (Newton uses bits 0 and 1): a fluid particle still in its emitter's
inflow buffer. It moves at the velocity the nozzle gave it, pressure and gravity notwithstanding, as the fluid
inside a real nozzle is driven by what is behind it; the emitter clears the flag once the particle is
``Emitter.inflow_length`` (one spacing) past the nozzle (:class:`~sphere_newton.scene.emitter.Emitter`)."""


@wp.struct
class FluidParticles:
    """Per-particle arrays of one fluid substep (the model's and state's own, or cell-ordered copies)."""

    x: wp.array[wp.vec3]
    v: wp.array[wp.vec3]
    mass: wp.array[float]
    flags: wp.array[wp.int32]
    world: wp.array[wp.int32]  # within a substep: the neighbour grid's tag (neighbors.py)
    rest_density: wp.array[float]
    density: wp.array[float]
    pressure: wp.array[float]


@wp.struct
class NeighborList:
    """The density pass's neighbour list: neighbour ``k`` of particle ``i`` at ``ids[k * n + i]``."""

    order: wp.array[wp.int32]  # particle of thread tid (grid order)
    ids: wp.array[wp.int32]
    count: wp.array[wp.int32]


@wp.struct
class WallTerms:
    """What the boundary model leaves per particle in the density pass (boundary.py)."""

    grad: wp.array[wp.vec3]  # gradient of the wall's density fraction gamma [1/m]
    support: wp.array[wp.vec3]  # hydrostatic wall term M_wall g [m/s^2] (boundary.wall_support)
    tangent: wp.array[wp.mat33]  # the walls' tangential share of the gradient normalisation, sum a_t (I - n n^T)
    flux: wp.array[float]  # moving walls: sum_k grad gamma_k . v_k [1/s]


@wp.func
def is_fluid(flags: wp.array[wp.int32], rest_density: wp.array[float], i: int) -> bool:
    return (flags[i] & ACTIVE) != 0 and rest_density[i] > 0.0


@wp.func
def fluid_at(fp: FluidParticles, i: int) -> bool:
    """Particle ``i`` is an active fluid particle."""
    return (fp.flags[i] & ACTIVE) != 0 and fp.rest_density[i] > 0.0


@dataclass
class ParticleView:
    """Per-particle arrays of one fluid step (the state's and model's own, or cell-ordered copies).

    ``carried`` are the pressure method's own per-particle arrays that persist between steps (warm starts),
    in the same order as the other arrays. Within a substep ``tag`` is the neighbour grid's per-particle tag
    (the world of an active fluid particle, ``NOT_FLUID`` otherwise), which the fluid kernels take as their
    ``world``; ``world`` stays the particle's world (what coupling hooks compare)."""

    x: wp.array
    v: wp.array
    density: wp.array
    pressure: wp.array
    mass: wp.array
    flags: wp.array
    world: wp.array
    rest_density: wp.array
    carried: list = field(default_factory=list)
    tag: wp.array | None = None
    _struct: FluidParticles | None = field(default=None, repr=False, compare=False)

    def fluid(self) -> FluidParticles:
        """The arrays as the :class:`FluidParticles` struct the fluid kernels take (world = the grid tag); made
        once per view, so a substep's launches do not rebuild it."""
        if self._struct is None:
            self._struct = self._make_struct()
        return self._struct

    def _make_struct(self) -> FluidParticles:
        fp = FluidParticles()
        fp.x = self.x
        fp.v = self.v
        fp.mass = self.mass
        fp.flags = self.flags
        fp.world = self.tag if self.tag is not None else self.world
        fp.rest_density = self.rest_density
        fp.density = self.density
        fp.pressure = self.pressure
        return fp

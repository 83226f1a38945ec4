# SPDX-License-Identifier: Apache-2.0
"""Scalar parameters every fluid kernel receives, packed in one Warp struct.

Nothing here names a pressure method or a boundary model: each sets the traits it needs (``sound_cfl``,
``iteration_cap``; ``wall_density``, ``wall_reflect``, ``contact_radius``) when the solver is built.
"""

from __future__ import annotations

import warp as wp

from .particles import ACTIVE, INFLOW, is_fluid
from .smoothing import kernel_w

__all__ = ["ACTIVE", "INFLOW", "FluidParams", "is_fluid", "mirrored_gradient", "pressure_weight", "self_density",
           "wall_pressure_accel", "wall_support_accel"]


@wp.struct
class FluidParams:
    kernel: int
    h: float  # support radius [m]
    spacing: float  # particle spacing l [m]
    c0: float  # speed of sound [m/s]
    tait_gamma: float
    viscosity: int
    alpha: float
    xsph_eps: float
    restitution: float
    absorption: float
    cfl: float
    dt_min: float
    dt_max: float
    adaptive: int
    sound_cfl: int  # 1: the CFL step includes the speed of sound (an explicit equation of state)
    iteration_cap: int  # 1: the iteration-count cap limits the step (an iterative pressure solve)
    wall_density: int  # 1: the boundary model adds the wall's density (and its pressure force)
    wall_reflect: int  # 1: the last-resort wall contact reflects with restitution and absorption
    contact_radius: float  # distance from a wall below which the wall contact acts [m]
    wall_friction: int  # 1: static walls exert the no-slip wall's shear stress (wall_friction.py)
    wall_mirror: int  # 1: walls mirror the fluid's pressure gradient along them (wall_pressure_accel)
    nu: float  # kinematic viscosity of the fluid [m^2/s]
    wall_weight: float  # no-slip walls' shear weight summed over a lattice's layers (wall_friction.py)
    max_density_ratio: float
    max_speed: float
    max_density_error: float  # 0: off
    max_lost: int  # -1: off
    has_domain: int
    domain_lower: wp.vec3
    domain_upper: wp.vec3
    iteration_target: int  # iterative methods: iterations per substep above which the substep shrinks (0: off)
    grid_shift: wp.vec3  # pitch of the lattice that keeps worlds apart in the neighbour grid (neighbors.py)
    grid_lattice: int  # worlds per lattice axis
    max_neighbors: int  # capacity of the neighbour list (SPHConfig.max_neighbors)
    traversal: int  # neighbors.TRAVERSAL_HASHGRID or TRAVERSAL_CELLS


@wp.func
def self_density(m: float, p: FluidParams) -> float:
    return m * kernel_w(0.0, p.h, p.kernel)


@wp.func
def pressure_weight(pressure: float, rho: float, g: wp.vec3, h: float) -> float:
    """How much pressure a particle carries, ``clamp(p / (rho |g| h), 0, 1)``: none in a splash, all below one
    support radius of depth (1 without gravity)."""
    gmag = wp.length(g)
    if gmag <= 0.0:
        return 1.0
    return wp.clamp(pressure / (rho * gmag * h), 0.0, 1.0)


@wp.func
def wall_support_accel(pressure: float, rho: float, rho0: float, support: wp.vec3, g: wp.vec3, h: float) -> wp.vec3:
    """Hydrostatic wall-pressure acceleration ``-(rho0/rho) M_wall g``, weighted by how much pressure the
    particle carries (:func:`pressure_weight`)."""
    if wp.length(g) <= 0.0:
        return wp.vec3(0.0)
    return -(pressure_weight(pressure, rho, g, h) * rho0 / rho) * support


@wp.func
def mirrored_gradient(tangent: wp.mat33, variation: wp.vec3) -> wp.vec3:
    """``T (I - T)^-1 variation``: the walls' share ``T`` of a gradient whose fluid part is ``variation``."""
    if wp.trace(tangent) <= 0.0:
        return wp.vec3(0.0)
    return tangent * (wp.inverse(wp.identity(n=3, dtype=float) - tangent) * variation)


@wp.func
def wall_pressure_accel(params: FluidParams, pressure: float, rho: float, rho0: float, support: wp.vec3,
                        tangent: wp.mat33, g: wp.vec3, variation: wp.vec3) -> wp.vec3:
    """The walls' part of a particle's pressure acceleration beyond ``grad gamma``'s (boundary.py).

    The hydrostatic term ``-(w rho0/rho) M_wall g`` (Adami's extrapolation of the wall pressure, weighted by the
    pressure the particle carries, :func:`wall_support_accel`; ``support`` is ``M_wall g``). Along the walls, with
    the ``wall_mirror`` trait, the part of the fluid's own pressure gradient that the wall cuts from the kernel:
    the wall pressure follows the fluid's along the wall, as a mirror image would, so a frictionless wall is a
    symmetry plane and does not drag a flow driven along it. With ``T`` the walls' tangential share
    (``tangent``) and ``variation = sum_j m_j (p_j/rho_j^2 - p_i/rho_i^2) grad W_ij`` (the fluid's estimate of
    ``(I - T) grad p / rho``), that term replaces the hydrostatic one's part along the walls, ``T g``: it is
    ``-T (I - T)^-1 variation``. Without the trait the wall carries the hydrostatic gradient along it (the earlier
    model): a wall beside a flow then takes the share ``T`` of its driving gradient away (15% in the first
    particle layer, 2% in the second), a drag that shrinks with the spacing."""
    if params.wall_mirror == 0:
        return wall_support_accel(pressure, rho, rho0, support, g, params.h)
    return wall_support_accel(pressure, rho, rho0, support - tangent * g, g, params.h) - mirrored_gradient(
        tangent, variation)

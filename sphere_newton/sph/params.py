# SPDX-License-Identifier: Apache-2.0
"""Scalar parameters every fluid kernel receives, packed in one Warp struct."""

from __future__ import annotations

import warp as wp

import newton

from .kernels import kernel_w

ACTIVE = wp.constant(int(newton.ParticleFlags.ACTIVE))
METHOD_WCSPH = wp.constant(0)
METHOD_PCISPH = wp.constant(1)
METHOD_DFSPH = wp.constant(2)
METHOD_IDS = {"wcsph": 0, "pcisph": 1, "dfsph": 2}
BOUNDARY_PRESSURE = wp.constant(0)
BOUNDARY_SIMPLE = wp.constant(1)
BOUNDARY_IDS = {"pressure": 0, "simple": 1}


@wp.struct
class FluidParams:
    method: int
    kernel: int
    h: float  # support radius [m]
    spacing: float  # particle spacing l = h / 2 [m]
    c0: float  # speed of sound [m/s]
    tait_gamma: float
    viscosity: int
    alpha: float
    xsph_eps: float
    boundary: int
    restitution: float
    absorption: float
    cfl: float
    dt_min: float
    dt_max: float
    adaptive: int
    max_density_ratio: float
    max_speed: float
    max_density_error: float  # 0: off
    max_lost: int  # -1: off
    has_domain: int
    domain_lower: wp.vec3
    domain_upper: wp.vec3
    pc_tolerance: float
    pc_max_error: float
    pc_min_iter: int
    pc_max_iter: int
    pc_lattice_grad2: float  # sum of |grad W|^2 over a full lattice neighbourhood [1/m^8]
    df_tolerance: float
    df_max_error: float
    df_min_iter: int
    df_max_iter: int
    df_div_tolerance: float
    df_div_min_iter: int
    df_div_max_iter: int
    iteration_target: int  # PCISPH/DFSPH: iterations per substep above which the substep shrinks (0: off)
    grid_shift: wp.vec3  # pitch of the lattice that keeps worlds apart in the neighbour grid (neighbors.py)
    grid_lattice: int  # worlds per lattice axis
    max_neighbors: int  # capacity of the neighbour list (SPHConfig.max_neighbors)
    traversal: int  # neighbors.TRAVERSAL_HASHGRID or TRAVERSAL_CELLS


@wp.func
def is_fluid(flags: wp.array[wp.int32], rest_density: wp.array[float], i: int) -> bool:
    return (flags[i] & ACTIVE) != 0 and rest_density[i] > 0.0


@wp.func
def self_density(m: float, p: FluidParams) -> float:
    return m * kernel_w(0.0, p.h, p.kernel)


@wp.func
def wall_support_accel(pressure: float, rho: float, rho0: float, support: wp.vec3, g: wp.vec3, h: float) -> wp.vec3:
    """Hydrostatic wall-pressure acceleration ``-(rho0/rho) M_wall g``, weighted by how much pressure the
    particle carries (none in a splash, all below one support radius of depth)."""
    gmag = wp.length(g)
    if gmag <= 0.0:
        return wp.vec3(0.0)
    weight = wp.clamp(pressure / (rho * gmag * h), 0.0, 1.0)
    return -(weight * rho0 / rho) * support

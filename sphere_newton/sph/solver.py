# SPDX-License-Identifier: Apache-2.0
"""SolverSPH: the fluid particles of a Newton model, stepped by WCSPH, PCISPH or DFSPH."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import warp as wp

import newton
from newton.solvers import SolverBase
from newton.solvers.experimental.coupled import CouplingInterface

from .boundary import Colliders, body_point_velocity, build_colliders, sample_colliders, wall_viscosity_accel
from .config import SPHConfig
from .diagnostics import (
    F_AMAX,
    F_BAD_VALUE,
    F_COUNT,
    F_DT,
    F_DIV_ERR,
    F_DT_CFL,
    F_DT_ITER,
    F_ERR_MEAN,
    F_ERR_SUM_DENSITY,
    F_REMAINING,
    F_RHO_MAX,
    F_TIME,
    F_VMAX,
    F_VMAX_LAST,
    NO_SUBSTEP,
    S_BAD_SUBSTEP,
    S_COND,
    S_DENSITY,
    S_DENSITY_MEAN,
    S_DIV_ITER,
    S_DIV_ITER_TOTAL,
    S_DT,
    S_ESCAPED,
    S_NEIGHBORS,
    S_ITER,
    S_ITER_TOTAL,
    S_LOST,
    S_NEEDED,
    S_NAN,
    S_PC_COND,
    S_SPEED,
    S_STEP_SUBSTEPS,
    S_SUBSTEP,
    STATS_SIZE,
    STATUS_SIZE,
    STRIPES,
    SimulationDivergedError,
    diverged,
    flag_divergence,
    fold_host,
    fold_max,
    launch_fold,
    stripe_add,
    stripe_max,
    vec_finite,
)
from .dfsph import DFSPHSolver, dfsph_factor
from .kernels import KERNEL_IDS, kernel_grad, kernel_w, lattice_sums
from .neighbors import TRAVERSAL_CELLS, TRAVERSAL_HASHGRID, CellGrid, NeighborSearch, cell_coords, cell_row, grid_point
from .params import (
    ACTIVE,
    BOUNDARY_IDS,
    BOUNDARY_PRESSURE,
    BOUNDARY_SIMPLE,
    METHOD_DFSPH,
    METHOD_IDS,
    METHOD_WCSPH,
    FluidParams,
    is_fluid,
    wall_support_accel,
)
from .pcisph import PCISPHPressure
from .reorder import CellReorder, ParticleView
from .viscosity import VISC_ARTIFICIAL, VISCOSITY_IDS, artificial_viscosity, xsph_term
from .wcsph import tait_pressure, wcsph_forces


@wp.kernel
def begin_step(dt: float, status: wp.array[wp.int32], stats: wp.array[wp.float32]):
    stats[F_REMAINING] = dt
    fold_max(stats, F_VMAX)
    stats[F_VMAX] = 0.0
    status[S_STEP_SUBSTEPS] = 0
    status[S_ITER_TOTAL] = 0
    status[S_DIV_ITER_TOTAL] = 0
    status[S_NEEDED] = 0
    if dt > 0.0 and not diverged(status):
        status[S_COND] = 1
    else:
        status[S_COND] = 0


@wp.kernel
def reduce_speed(
    v: wp.array[wp.vec3], flags: wp.array[wp.int32], rest_density: wp.array[float], stats: wp.array[wp.float32]
):
    i = wp.tid()
    if is_fluid(flags, rest_density, i):
        stripe_max(stats, F_VMAX, i, wp.length(v[i]))


@wp.kernel
def choose_dt(
    params: FluidParams,
    dt_fixed: float,
    gravity_mag: float,
    fixed_left: int,
    status: wp.array[wp.int32],
    stats: wp.array[wp.float32],
):
    """Pick the substep: CFL ``lambda l / (c0 + v_max)`` (WCSPH) or ``lambda l / v_max`` (PCISPH, DFSPH), the
    force criterion ``0.25 sqrt(l / a_max)``, ``dt_max``, and for PCISPH and DFSPH the iteration-count cap;
    then split what is left of the step evenly (or, for an unrolled step, into the ``fixed_left`` substeps
    still to come)."""
    if params.max_density_error > 0.0 and stats[F_COUNT] > 0.0:
        mean_error = stats[F_ERR_SUM_DENSITY] / stats[F_COUNT]  # of the substep before
        if mean_error > params.max_density_error:
            flag_divergence(status, stats, S_DENSITY_MEAN, mean_error)
            status[S_COND] = 0
            return
    vmax = stats[F_VMAX]
    amax = wp.max(stats[F_AMAX], gravity_mag)
    ell = params.spacing
    dt = params.dt_max
    if params.method == METHOD_WCSPH:
        dt = wp.min(dt, params.cfl * ell / (params.c0 + vmax))
    else:
        if vmax > 0.0:
            dt = wp.min(dt, params.cfl * ell / vmax)
        dt = wp.min(dt, stats[F_DT_ITER])
    if amax > 0.0:
        dt = wp.min(dt, 0.25 * wp.sqrt(ell / amax))
    stats[F_DT_CFL] = dt
    remaining = stats[F_REMAINING]
    if params.adaptive != 0:
        if dt < params.dt_min:
            flag_divergence(status, stats, S_DT, dt)
            stats[F_DT] = 0.0
            status[S_COND] = 0
            return
        if fixed_left > 0:
            # unrolled step of a fixed substep count: equal parts; record if the CFL step wanted more
            even = remaining / float(fixed_left)
            if even > dt * 1.001:
                need = status[S_STEP_SUBSTEPS] + int(wp.ceil(remaining / dt))
                wp.atomic_max(status, S_NEEDED, need)
            dt = even
            remaining = remaining - dt
            if fixed_left == 1:
                remaining = 0.0
        else:
            n = wp.ceil(remaining / dt)
            dt = remaining / wp.max(n, 1.0)
            remaining = remaining - dt
            if n <= 1.0:
                remaining = 0.0
    else:
        dt = dt_fixed
        remaining = 0.0
    stats[F_REMAINING] = remaining
    stats[F_DT] = dt
    stats[F_TIME] = stats[F_TIME] + dt
    status[S_SUBSTEP] = status[S_SUBSTEP] + 1
    status[S_STEP_SUBSTEPS] = status[S_STEP_SUBSTEPS] + 1
    stats[F_VMAX_LAST] = vmax
    stats[F_VMAX] = 0.0
    stats[F_AMAX] = 0.0
    stats[F_RHO_MAX] = 0.0
    stats[F_COUNT] = 0.0
    stats[F_ERR_SUM_DENSITY] = 0.0
    if remaining > 0.0:
        status[S_COND] = 1
    else:
        status[S_COND] = 0


@wp.func
def density_term(params: FluidParams, xij: wp.vec3, r2: float, mi: float, mj: float,
                 dfsph: bool) -> tuple[float, wp.vec3, float]:
    """Neighbour j's share of particle i's density and, for DFSPH, of its factor's gradient sums."""
    dw = mj * kernel_w(wp.sqrt(r2), params.h, params.kernel)
    gw = wp.vec3(0.0)
    g2 = float(0.0)
    if dfsph:
        gw = mj * kernel_grad(xij, params.h, params.kernel)
        g2 = mi / mj * wp.dot(gw, gw)
    return dw, gw, g2


@wp.func
def record_neighbor(neighbors: wp.array[wp.int32], n: int, i: int, count: int, capacity: int, j: int):
    if count < capacity:
        neighbors[count * n + i] = j


@wp.kernel
def compute_density(
    params: FluidParams,
    colliders: Colliders,
    body_q: wp.array[wp.transform],
    grid: wp.uint64,
    cells: CellGrid,
    order: wp.array[wp.int32],
    x: wp.array[wp.vec3],
    mass: wp.array[float],
    flags: wp.array[wp.int32],
    world: wp.array[wp.int32],
    rest_density: wp.array[float],
    status: wp.array[wp.int32],
    stats: wp.array[wp.float32],
    density: wp.array[float],
    pressure: wp.array[float],
    wall_grad: wp.array[wp.vec3],
    gravity: wp.array[wp.vec3],
    wall_support: wp.array[wp.vec3],
    factor: wp.array[float],
    neighbors: wp.array[wp.int32],
    neighbor_count: wp.array[wp.int32],
    body_qd: wp.array[wp.spatial_vector],
    wall_flux: wp.array[float],
):
    """Density (fluid sum plus the wall integral), the wall terms, the Tait pressure (WCSPH), the DFSPH
    factor and moving-wall flux, and the neighbour list the later passes of the substep read
    (``neighbors[k * n + i]``, the k-th neighbour of particle i: its fluid particles of the same world within
    the support radius, in grid order);
    flags NaN, density blow-up and a full list."""
    tid = wp.tid()
    i = order[tid]
    if not is_fluid(flags, rest_density, i):
        neighbor_count[i] = 0
        return
    xi = x[i]
    w = world[i]
    mi = mass[i]
    rho = mi * kernel_w(0.0, params.h, params.kernel)
    dfsph = params.method == METHOD_DFSPH
    grad_sum = wp.vec3(0.0)
    grad2_sum = float(0.0)
    h2 = params.h * params.h
    n = neighbor_count.shape[0]
    cap = params.max_neighbors
    count = int(0)
    if params.traversal == TRAVERSAL_CELLS:
        c = cell_coords(cells, grid_point(params, xi, w))
        for row in range(9):
            span = cell_row(cells, c, row)
            for k in range(span[0], span[1]):
                xij = xi - cells.x[k]
                r2 = wp.dot(xij, xij)
                if r2 >= h2:
                    continue
                j = cells.ids[k]
                if world[j] != w or j == i:
                    continue
                record_neighbor(neighbors, n, i, count, cap, j)
                count += 1
                dw, gw, g2 = density_term(params, xij, r2, mi, mass[j], dfsph)
                rho += dw
                grad_sum += gw
                grad2_sum += g2
    else:
        query = wp.hash_grid_query(grid, grid_point(params, xi, w), params.h)
        j = int(0)
        while wp.hash_grid_query_next(query, j):
            xij = xi - x[j]
            r2 = wp.dot(xij, xij)
            if r2 >= h2:
                continue
            if world[j] != w or j == i:
                continue
            record_neighbor(neighbors, n, i, count, cap, j)
            count += 1
            dw, gw, g2 = density_term(params, xij, r2, mi, mass[j], dfsph)
            rho += dw
            grad_sum += gw
            grad2_sum += g2
    neighbor_count[i] = wp.min(count, params.max_neighbors)
    if count > params.max_neighbors:
        flag_divergence(status, stats, S_NEIGHBORS, float(count))
    rho0 = rest_density[i]
    grad = wp.vec3(0.0)
    support = wp.vec3(0.0)
    if params.boundary == BOUNDARY_PRESSURE:
        gamma, gv, d_min, n_min, sup, k_min, flux = sample_colliders(colliders, body_q, body_qd, xi, w, params.h,
                                                                     gravity[wp.max(w, 0)])
        rho += rho0 * gamma
        grad = gv
        support = sup
        if dfsph:
            wall_flux[i] = flux
    density[i] = rho
    wall_grad[i] = grad
    wall_support[i] = support
    if params.method == METHOD_WCSPH:
        pressure[i] = tait_pressure(rho, rho0, params)
    if dfsph:
        factor[i] = dfsph_factor(grad_sum, grad2_sum, grad, rho0)
    ratio = rho / rho0
    stripe_max(stats, F_RHO_MAX, tid, ratio)
    stripe_add(stats, F_COUNT, tid, 1.0)
    stripe_add(stats, F_ERR_SUM_DENSITY, tid, wp.max(ratio - 1.0, 0.0))
    if not wp.isfinite(rho):
        flag_divergence(status, stats, S_NAN, rho)
    elif ratio > params.max_density_ratio:
        flag_divergence(status, stats, S_DENSITY, ratio)


@wp.kernel
def nonpressure_forces(
    params: FluidParams,
    colliders: Colliders,
    order: wp.array[wp.int32],
    neighbors: wp.array[wp.int32],
    neighbor_count: wp.array[wp.int32],
    x: wp.array[wp.vec3],
    v: wp.array[wp.vec3],
    mass: wp.array[float],
    flags: wp.array[wp.int32],
    world: wp.array[wp.int32],
    rest_density: wp.array[float],
    density: wp.array[float],
    pressure: wp.array[float],
    wall_support: wp.array[wp.vec3],
    gravity: wp.array[wp.vec3],
    stats: wp.array[wp.float32],
    accel: wp.array[wp.vec3],
):
    """Gravity and artificial viscosity (the PCISPH and DFSPH non-pressure acceleration); for DFSPH also the
    wall's hydrostatic term of the last substep's pressure (WCSPH and PCISPH add it to their pressure force)."""
    tid = wp.tid()
    i = order[tid]
    if not is_fluid(flags, rest_density, i):
        accel[i] = wp.vec3(0.0)
        return
    w = world[i]
    a = gravity[wp.max(w, 0)]
    if params.viscosity == VISC_ARTIFICIAL:
        xi = x[i]
        vi = v[i]
        rho_i = density[i]
        n = neighbor_count.shape[0]
        for k in range(neighbor_count[i]):
            j = neighbors[k * n + i]
            xij = xi - x[j]
            a += artificial_viscosity_pair(params, xij, vi - v[j], rho_i, density[j], mass[j])
    if colliders.viscous != 0:
        a += wall_viscosity_accel(colliders, x[i], v[i], w, density[i], rest_density[i], params.h, params.spacing,
                                  params.c0, params.kernel)
    stripe_max(stats, F_AMAX, tid, wp.length(a))
    if params.method == METHOD_DFSPH and params.boundary == BOUNDARY_PRESSURE:
        a += wall_support_accel(pressure[i], density[i], rest_density[i], wall_support[i], gravity[wp.max(w, 0)],
                                params.h)
    accel[i] = a


@wp.func
def artificial_viscosity_pair(
    params: FluidParams, xij: wp.vec3, vij: wp.vec3, rho_i: float, rho_j: float, m_j: float
) -> wp.vec3:
    return artificial_viscosity(xij, vij, rho_i, rho_j, m_j, params.h, params.spacing, params.alpha, params.c0,
                                params.kernel)


@wp.kernel
def advance_velocity(
    flags: wp.array[wp.int32],
    rest_density: wp.array[float],
    stats: wp.array[wp.float32],
    accel: wp.array[wp.vec3],
    accel_p: wp.array[wp.vec3],
    v: wp.array[wp.vec3],
    v_new: wp.array[wp.vec3],
):
    i = wp.tid()
    if is_fluid(flags, rest_density, i):
        v_new[i] = v[i] + stats[F_DT] * (accel[i] + accel_p[i])
    else:
        v_new[i] = v[i]


@wp.kernel
def xsph_smooth(
    params: FluidParams,
    order: wp.array[wp.int32],
    neighbors: wp.array[wp.int32],
    neighbor_count: wp.array[wp.int32],
    x: wp.array[wp.vec3],
    v: wp.array[wp.vec3],
    mass: wp.array[float],
    flags: wp.array[wp.int32],
    world: wp.array[wp.int32],
    rest_density: wp.array[float],
    density: wp.array[float],
    v_out: wp.array[wp.vec3],
):
    tid = wp.tid()
    i = order[tid]
    vi = v[i]
    if not is_fluid(flags, rest_density, i):
        v_out[i] = vi
        return
    xi = x[i]
    rho_i = density[i]
    dv = wp.vec3(0.0)
    n = neighbor_count.shape[0]
    for k in range(neighbor_count[i]):
        j = neighbors[k * n + i]
        xij = xi - x[j]
        r2 = wp.dot(xij, xij)
        dv += xsph_term(wp.sqrt(r2), vi - v[j], rho_i, density[j], mass[j], params.h, params.kernel)
    v_out[i] = vi + params.xsph_eps * dv


@wp.kernel
def advance_position(
    params: FluidParams,
    colliders: Colliders,
    body_q: wp.array[wp.transform],
    rest_density: wp.array[float],
    world: wp.array[wp.int32],
    accel: wp.array[wp.vec3],
    accel_p: wp.array[wp.vec3],
    v_smoothed: wp.array[wp.vec3],
    use_smoothed: int,
    status: wp.array[wp.int32],
    stats: wp.array[wp.float32],
    flags: wp.array[wp.int32],
    x: wp.array[wp.vec3],
    v: wp.array[wp.vec3],
    mass: wp.array[float],
    body_qd: wp.array[wp.spatial_vector],
    wall_impulse: wp.array[wp.spatial_vector],
):
    """Update velocities (``v + dt a``, or the XSPH-smoothed ones) and positions, keep particles out of
    colliders, count the ones that leave the domain, and flag NaNs and speed blow-ups (a flagged substep
    writes nothing, so the state never holds NaNs). Also reduces the largest speed for the next CFL step.

    The last-resort wall contact takes out the particle's velocity into the nearest collider relative to the
    collider's own velocity; on a body-attached collider the momentum it takes out goes to ``wall_impulse``
    (per body, force part and torque about the COM), which two-way coupling hands to the body."""
    i = wp.tid()
    if not is_fluid(flags, rest_density, i) or diverged(status):
        return
    dt = stats[F_DT]
    vi = wp.vec3(0.0)
    if use_smoothed != 0:
        vi = v_smoothed[i]
    else:
        vi = v[i] + dt * (accel[i] + accel_p[i])
    xi = x[i] + dt * vi
    if not (vec_finite(xi) and vec_finite(vi)):
        flag_divergence(status, stats, S_NAN, 0.0)
        return
    speed = wp.length(vi)
    if speed > params.max_speed:
        flag_divergence(status, stats, S_SPEED, speed)
        return
    gamma, grad, d_min, n, sup, k_min, flux = sample_colliders(colliders, body_q, body_qd, xi, world[i], params.h,
                                                               wp.vec3(0.0))
    r = 0.25 * params.spacing
    if params.boundary == BOUNDARY_SIMPLE:
        r = 0.5 * params.spacing
    if d_min < r:
        xi += n * (r - d_min)
        b = int(-1)
        vw = wp.vec3(0.0)
        if k_min >= 0:
            b = colliders.body[k_min]
        if b >= 0:
            vw = body_point_velocity(colliders, body_q, body_qd, b, xi)
        vrel = vi - vw
        vn = wp.dot(vrel, n)
        if vn < 0.0:
            v_before = vi
            if params.boundary == BOUNDARY_SIMPLE:
                vt = vrel - vn * n
                vi = vw + vt * wp.sqrt(1.0 - params.absorption) - params.restitution * vn * n
            else:
                vi = vi - vn * n
            if b >= 0:
                f = mass[i] * (v_before - vi)  # the impulse the particle gives the body
                com = wp.transform_point(body_q[b], colliders.body_com[b])
                wp.atomic_add(wall_impulse, b, wp.spatial_vector(f, wp.cross(xi - com, f)))
    x[i] = xi
    v[i] = vi
    stripe_max(stats, F_VMAX, i, wp.length(vi))
    if params.has_domain != 0:
        lo = params.domain_lower
        hi = params.domain_upper
        if xi[0] < lo[0] or xi[1] < lo[1] or xi[2] < lo[2] or xi[0] > hi[0] or xi[1] > hi[1] or xi[2] > hi[2]:
            flags[i] = flags[i] & ~ACTIVE
            lost = wp.atomic_add(status, S_LOST, 1) + 1
            if params.max_lost >= 0 and lost > params.max_lost:
                flag_divergence(status, stats, S_ESCAPED, float(lost))


@wp.kernel
def interpolate_fields(
    params: FluidParams,
    grid: wp.uint64,
    x: wp.array[wp.vec3],
    mass: wp.array[float],
    flags: wp.array[wp.int32],
    world: wp.array[wp.int32],
    rest_density: wp.array[float],
    density: wp.array[float],
    pressure: wp.array[float],
    points: wp.array[wp.vec3],
    point_world: wp.array[wp.int32],
    out: wp.array[wp.vec3],
):
    """Shepard interpolation at probe points: (pressure, density, kernel-weight sum) of the fluid there."""
    k = wp.tid()
    q = points[k]
    num_p = float(0.0)
    num_rho = float(0.0)
    den = float(0.0)
    pw = point_world[k]
    query = wp.hash_grid_query(grid, grid_point(params, q, pw), params.h)
    j = int(0)
    while wp.hash_grid_query_next(query, j):
        qj = q - x[j]
        r2 = wp.dot(qj, qj)
        if r2 >= params.h * params.h:
            continue
        if world[j] != pw:
            continue
        w = kernel_w(wp.sqrt(r2), params.h, params.kernel) * mass[j] / density[j]
        num_p += w * pressure[j]
        num_rho += w * density[j]
        den += w
    if den > 0.0:
        out[k] = wp.vec3(num_p / den, num_rho / den, den)
    else:
        out[k] = wp.vec3(0.0)


class SolverSPH(SolverBase, CouplingInterface):
    """Smoothed-particle hydrodynamics for the fluid particles of a Newton :class:`~newton.Model`.

    Fluid particles are those with ``sph:rest_density > 0`` and ``ParticleFlags.ACTIVE``; other particles
    (cloth, proxies) are left to their own solvers. Register the attributes with
    :meth:`register_custom_attributes` before building, e.g. through
    :func:`sphere_newton.scene.add_fluid_block`. Colliders are the model's shapes with
    ``ShapeFlags.COLLIDE_PARTICLES``; ``sph:container = 1`` on a box or sphere keeps the fluid inside it.

    ``step(state_in, state_out, control, contacts, dt)`` advances exactly ``dt``: with
    ``config.adaptive_dt`` it takes as many CFL-limited substeps as needed (a device-side loop, so the step
    can be captured in a CUDA graph), otherwise one substep of ``dt``.

    Args:
        model: The Newton model.
        config: Solver parameters (:class:`SPHConfig`); keyword overrides are applied on top of it.
    """

    def __init__(self, model: newton.Model, config: SPHConfig | None = None, **overrides):
        super().__init__(model)
        config = config or SPHConfig()
        if overrides:
            config = config.replace(**overrides)
        self.config = config
        device = model.device
        sph = getattr(model, "sph", None)
        if sph is None or getattr(sph, "rest_density", None) is None:
            raise ValueError(
                "model has no 'sph:rest_density' attribute; call SolverSPH.register_custom_attributes(builder) "
                "(or sphere_newton.scene.add_fluid_block) before builder.finalize()"
            )
        self.rest_density = sph.rest_density
        n = model.particle_count
        rest = self.rest_density.numpy() if n else np.zeros(0)
        fluid = rest > 0.0
        self.fluid_count = int(fluid.sum())
        if self.fluid_count == 0:
            raise ValueError("model has no fluid particles (sph:rest_density > 0)")

        # resolution
        h = config.support_radius
        if h is None:
            support = sph.support_radius.numpy()[fluid]
            h = float(support.max())
            if h <= 0.0:
                raise ValueError("SPHConfig.support_radius is None and the model's sph:support_radius is not set")
        self.support_radius = h
        # the lattice spacing the builders store (sph:spacing); the support ratio h / l follows from it
        spacing_all = getattr(sph, "spacing", None)
        spacing = spacing_all.numpy()[fluid] if spacing_all is not None else np.zeros(0)
        if len(spacing) == 0 or not np.all(spacing > 0.0):
            raise ValueError(
                "model's fluid particles have no 'sph:spacing' (the lattice spacing they were built at); build "
                "them with sphere_newton.scene.add_fluid_block / add_fluid_particles or set sph:spacing yourself"
            )
        # float32 storage: the ratio to 4 decimals, and the spacing from it (h = 2 l stays exact)
        self.support_ratio = round(h / float(np.median(spacing)), 4)
        self.spacing = h / self.support_ratio
        if not 1.0 <= self.support_ratio <= 6.0:
            raise ValueError(f"support radius / spacing must be in [1, 6]; got {h:g} / {self.spacing:g} = "
                             f"{self.support_ratio:g} (SPHConfig.support_radius or sph:spacing)")
        kernel_id = KERNEL_IDS[config.kernel]
        _, grad2 = lattice_sums(self.spacing, h, config.kernel)

        # speed of sound: 10 x the free-fall speed over the fluid's height (plus the drop to the domain floor)
        gravity = model.gravity.numpy()[0] if model.gravity is not None else np.zeros(3)
        gmag = float(np.linalg.norm(gravity))
        self.gravity_magnitude = gmag
        x = model.particle_q.numpy()[fluid]
        self.colliders: Colliders = build_colliders(model, config.kernel, self.support_ratio)
        lower, upper = config.domain_lower, config.domain_upper
        if lower is None:
            lower, upper = self._container_domain(model, h)
        self.domain = None if lower is None else (tuple(lower), tuple(upper))
        if config.speed_of_sound is not None:
            c0 = config.speed_of_sound
        else:
            if gmag <= 0.0:
                raise ValueError("SPHConfig.speed_of_sound must be given when the model has no gravity")
            up = -gravity / gmag
            heights = x @ up
            bottom = heights.min()
            if self.domain is not None:
                corners = np.array(np.meshgrid(*zip(self.domain[0], self.domain[1], strict=True))).T.reshape(-1, 3)
                bottom = min(bottom, float((corners @ up).min()))
            fall = max(float(heights.max() - bottom), self.spacing)
            c0 = 10.0 * math.sqrt(2.0 * gmag * fall)
        self.speed_of_sound = c0

        p = FluidParams()
        p.method = METHOD_IDS[config.method]
        p.kernel = kernel_id
        p.h = h
        p.spacing = self.spacing
        p.c0 = c0
        p.tait_gamma = config.tait_exponent
        p.viscosity = VISCOSITY_IDS[config.viscosity]
        p.alpha = config.viscosity_alpha
        p.xsph_eps = config.xsph_epsilon
        p.boundary = BOUNDARY_IDS[config.boundary]
        p.restitution = config.restitution
        p.absorption = config.energy_absorption
        p.cfl = config.cfl
        p.dt_min = config.dt_min
        p.dt_max = config.dt_max
        p.adaptive = 1 if config.adaptive_dt else 0
        p.max_density_ratio = config.max_density_ratio
        p.max_speed = config.max_speed if config.max_speed is not None else c0
        p.max_density_error = config.max_density_error or 0.0
        p.max_lost = -1 if config.max_particles_lost is None else config.max_particles_lost
        p.has_domain = 0 if self.domain is None else 1
        p.domain_lower = wp.vec3(*(self.domain[0] if self.domain else (0.0, 0.0, 0.0)))
        p.domain_upper = wp.vec3(*(self.domain[1] if self.domain else (0.0, 0.0, 0.0)))
        p.pc_tolerance = config.pcisph_tolerance
        p.pc_max_error = config.pcisph_max_error
        p.pc_min_iter = config.pcisph_min_iterations
        p.pc_max_iter = config.pcisph_max_iterations
        p.pc_lattice_grad2 = grad2
        p.df_tolerance = config.dfsph_tolerance
        p.df_max_error = config.dfsph_max_error
        p.df_min_iter = config.dfsph_min_iterations
        p.df_max_iter = config.dfsph_max_iterations
        p.df_div_tolerance = config.dfsph_divergence_tolerance
        p.df_div_min_iter = config.dfsph_divergence_min_iterations
        p.df_div_max_iter = config.dfsph_divergence_max_iterations
        p.iteration_target = config.iteration_target
        # each world at its own place in the neighbour grid: a lattice of pitch domain (or particle) extent
        if self.domain is not None:
            extent = np.subtract(self.domain[1], self.domain[0])
        else:
            extent = np.ptp(x, axis=0) if len(x) else np.zeros(3)
        shift, lattice = NeighborSearch.world_lattice(model, extent, h)
        p.grid_shift = wp.vec3(*shift)
        p.grid_lattice = lattice
        p.traversal = TRAVERSAL_CELLS if config.neighbor_search == "cells" else TRAVERSAL_HASHGRID
        if config.max_neighbors is not None:
            p.max_neighbors = config.max_neighbors
        else:
            p.max_neighbors = int(math.ceil(1.5 * 4.0 / 3.0 * math.pi * self.support_ratio**3)) + 8
        self.params = p

        m = max(n, 1)
        traversal = "cells" if config.neighbor_search == "cells" else "hashgrid"
        self.neighbors = NeighborSearch(
            model, h, traversal, lower=None if self.domain is None else self.domain[0],
            lattice_extent=np.asarray(shift) * lattice,
        )
        self._probe_search = None  # a HashGrid for sample(), made on first use
        # the density pass's neighbour list, neighbour k of particle i at [k * n + i] (coalesced over i)
        self.neighbor_list = wp.zeros(m * p.max_neighbors, dtype=wp.int32, device=device)
        self.neighbor_count = wp.zeros(m, dtype=wp.int32, device=device)
        self.accel = wp.zeros(m, dtype=wp.vec3, device=device)
        self.accel_p = wp.zeros(m, dtype=wp.vec3, device=device)
        xsph = config.viscosity == "xsph"
        self.v_new = wp.zeros(m if xsph else 1, dtype=wp.vec3, device=device)
        self.v_smooth = wp.zeros(m, dtype=wp.vec3, device=device) if xsph else None
        self.wall_grad = wp.zeros(m, dtype=wp.vec3, device=device)
        self.wall_support = wp.zeros(m, dtype=wp.vec3, device=device)
        self._no_bodies = wp.zeros(1, dtype=wp.transform, device=device)  # no allocation inside a step
        self._no_body_qd = wp.zeros(1, dtype=wp.spatial_vector, device=device)
        self._body_qd = self._no_body_qd  # the stepped state's body twists (moving walls, wall contact), see step()
        # DFSPH: sum_k grad gamma_k . v_wall over body-attached colliders (zero if there are none)
        self.wall_flux = wp.zeros(m, dtype=float, device=device)
        # momentum the wall contact of advance_position took out of particles on each body (summed until a
        # coupling zeroes it: FluidRigidCoupling hands it to the bodies)
        self.wall_impulse = wp.zeros(max(model.body_count, 1), dtype=wp.spatial_vector, device=device)
        status = np.zeros(STATUS_SIZE, np.int32)
        status[S_BAD_SUBSTEP] = NO_SUBSTEP
        self.status = wp.array(status, dtype=wp.int32, device=device)
        stats = np.zeros(STATS_SIZE * STRIPES, np.float32)
        # the iteration-count cap starts at the WCSPH step (dfsph.adapt_dt_to_iterations)
        stats[F_DT_ITER] = min(config.dt_max, config.cfl * self.spacing / c0)
        self.stats = wp.array(stats, dtype=wp.float32, device=device)
        self.status_cond = self.status[S_COND : S_COND + 1]
        self.status_pc_cond = self.status[S_PC_COND : S_PC_COND + 1]
        self.pressure_solver = PCISPHPressure(self) if config.method == "pcisph" else None
        dfsph = config.method == "dfsph"
        self.dfsph_factor = wp.zeros(m if dfsph else 1, dtype=float, device=device)
        self.dfsph = DFSPHSolver(self) if dfsph else None
        if dfsph and not xsph:
            self.v_new = wp.zeros(m, dtype=wp.vec3, device=device)  # DFSPH's predicted velocities v*
        self._no_kappa = wp.zeros(1, dtype=float, device=device)
        self.reorder = CellReorder(model, m if dfsph else 1) if config.neighbor_search != "hashgrid" else None
        self._steps = 0
        self.substep_hooks: list = []
        """Coupling hooks (e.g. :mod:`sphere_newton.coupling`): objects with ``before_advance(solver, view,
        body_q)`` and ``after_advance(solver, view, body_q)``, called in every substep just before and just
        after positions are advanced (the substep's ``dt`` is ``stats[F_DT]`` on the device)."""
        self.fixed_substeps: int | None = None
        """If set, ``step`` runs exactly this many equal substeps, unrolled, instead of the device loop.
        Needed to capture a step in a CUDA graph with Warp 1.19, which cannot rebuild a ``HashGrid`` inside
        ``wp.capture_while`` on CUDA; ``diagnostics()["substeps_needed"]`` tells when the CFL limit asked
        for more (the step is still taken, in this many parts), and :class:`SceneStepper` then re-captures."""

    # ------------------------------------------------------------------ Newton API
    @classmethod
    def register_custom_attributes(cls, builder: newton.ModelBuilder) -> None:
        """Declare the ``sph`` namespace: per-particle ``rest_density`` [kg/m^3] (0 = not a fluid particle),
        ``support_radius`` [m] and ``spacing`` [m] (the lattice spacing the particle was built at) on the model, ``density`` and ``pressure`` [Pa] on the state, the per-shape
        ``container`` flag (1 = the fluid lives inside this shape) and ``wall_viscosity``: the artificial-viscosity
        coefficient of the shape's wall (boundary.py; per local axis for a box container's faces, x for a plane;
        0 = free-slip)."""
        if builder.has_custom_attribute("sph:rest_density"):
            return
        A = newton.ModelBuilder.CustomAttribute
        F = newton.Model.AttributeFrequency
        M = newton.Model.AttributeAssignment
        for name, default in (("rest_density", 0.0), ("support_radius", 0.0), ("spacing", 0.0)):
            builder.add_custom_attribute(
                A(name=name, frequency=F.PARTICLE, assignment=M.MODEL, dtype=wp.float32, default=default,
                  namespace="sph")
            )
        for name in ("density", "pressure"):
            builder.add_custom_attribute(
                A(name=name, frequency=F.PARTICLE, assignment=M.STATE, dtype=wp.float32, default=0.0, namespace="sph")
            )
        builder.add_custom_attribute(
            A(name="container", frequency=F.SHAPE, assignment=M.MODEL, dtype=wp.int32, default=0, namespace="sph")
        )
        builder.add_custom_attribute(
            A(name="wall_viscosity", frequency=F.SHAPE, assignment=M.MODEL, dtype=wp.vec3, default=wp.vec3(0.0),
              namespace="sph")
        )

    def step(
        self,
        state_in: newton.State,
        state_out: newton.State,
        control: newton.Control | None,
        contacts: newton.Contacts | None,
        dt: float,
        **kwargs,
    ) -> None:
        """Advance the fluid by ``dt`` seconds from ``state_in`` into ``state_out``."""
        model = self.model
        device = model.device
        if state_out is not state_in:
            wp.copy(state_out.particle_q, state_in.particle_q)
            wp.copy(state_out.particle_qd, state_in.particle_qd)
        body_q = state_in.body_q if state_in.body_q is not None else self._no_bodies
        self._body_qd = state_in.body_qd if state_in.body_qd is not None else self._no_body_qd
        wp.launch(begin_step, dim=1, inputs=[float(dt), self.status, self.stats], device=device)
        # the largest speed for the first substep's CFL step; later substeps get it from advance_position
        wp.launch(reduce_speed, dim=model.particle_count,
                  inputs=[state_out.particle_qd, model.particle_flags, self.rest_density, self.stats], device=device)
        view = self._state_view(state_out)
        if self.reorder is not None:
            self.neighbors.build(self.params, view.x, view.flags, view.rest_density, view.world)
            view = self.reorder.gather(self.neighbors.order, view, model.particle_count)
        if self.fixed_substeps:
            for k in range(self.fixed_substeps):
                self._substep(view, body_q, float(dt), self.fixed_substeps - k)
        else:
            wp.capture_while(self.status_cond, self._substep, view=view, body_q=body_q, dt=float(dt))
        if self.reorder is not None:
            self.reorder.scatter(self._state_view(state_out), model.particle_count)
        self._steps += 1
        if not device.is_capturing and self._steps % self.config.check_interval == 0:
            self.raise_if_diverged()

    def _state_view(self, state: newton.State) -> ParticleView:
        """The state's and model's own arrays (what the step reads and writes without reordering)."""
        model = self.model
        kd = self.dfsph.kappa_density if self.dfsph is not None else self._no_kappa
        kv = self.dfsph.kappa_divergence if self.dfsph is not None else self._no_kappa
        return ParticleView(state.particle_q, state.particle_qd, state.sph.density, state.sph.pressure,
                            model.particle_mass, model.particle_flags, model.particle_world, self.rest_density, kd, kv)

    def _substep(self, view: ParticleView, body_q: wp.array, dt: float, fixed_left: int = 0) -> None:
        model = self.model
        device = model.device
        n = model.particle_count
        x, v = view.x, view.v
        density, pressure = view.density, view.pressure
        p, c = self.params, self.colliders
        flags, world, mass, rest_density = view.flags, view.world, view.mass, view.rest_density
        launch_fold(self.stats)
        wp.launch(choose_dt, dim=1, inputs=[p, dt, self.gravity_magnitude, fixed_left, self.status, self.stats],
                  device=device)
        # from here on a particle's world is its neighbour-grid tag (its world if it is active fluid)
        world = self.neighbors.build(p, x, flags, rest_density, world)
        view = dataclasses.replace(view, tag=world)
        grid = self.neighbors.grid_id
        wp.launch(
            compute_density, dim=n,
            inputs=[p, c, body_q, grid, self.neighbors.cells, self.neighbors.order, x, mass, flags, world, rest_density,
                    self.status, self.stats, density,
                    pressure, self.wall_grad, model.gravity, self.wall_support, self.dfsph_factor, self.neighbor_list,
                    self.neighbor_count, self._body_qd, self.wall_flux],
            device=device,
        )
        if self.dfsph is not None:
            self._dfsph_substep(view, body_q)
            return
        if self.config.method == "wcsph":
            wp.launch(
                wcsph_forces, dim=n,
                inputs=[p, self.colliders, self.neighbors.order, self.neighbor_list, self.neighbor_count,
                        x, v, mass, flags, world, rest_density, density, pressure, self.wall_grad,
                        self.wall_support, model.gravity, self.stats, self.accel],
                device=device,
            )
            accel_p = self.accel_p  # stays zero: WCSPH's pressure force is part of accel
        else:
            wp.launch(
                nonpressure_forces, dim=n,
                inputs=[p, self.colliders, self.neighbors.order, self.neighbor_list, self.neighbor_count,
                        x, v, mass, flags, world, rest_density, density, pressure, self.wall_support,
                    model.gravity, self.stats,
                        self.accel],
                device=device,
            )
            accel_p = self.pressure_solver.solve(view, body_q)
        use_smoothed = 0
        if self.v_smooth is not None:
            wp.launch(advance_velocity, dim=n,
                      inputs=[flags, rest_density, self.stats, self.accel, accel_p, v, self.v_new], device=device)
            wp.launch(xsph_smooth, dim=n,
                      inputs=[p, self.neighbors.order, self.neighbor_list, self.neighbor_count,
                              x, self.v_new, mass, flags, world, rest_density, density, self.v_smooth],
                      device=device)
            use_smoothed = 1
        v_smoothed = self.v_smooth if use_smoothed else self.v_new
        for hook in self.substep_hooks:
            hook.before_advance(self, view, body_q)
        wp.launch(
            advance_position, dim=n,
            inputs=[p, c, body_q, rest_density, world, self.accel, accel_p, v_smoothed, use_smoothed,
                    self.status, self.stats, flags, x, v, mass, self._body_qd, self.wall_impulse],
            device=device,
        )
        for hook in self.substep_hooks:
            hook.after_advance(self, view, body_q)

    def _dfsph_substep(self, view: ParticleView, body_q: wp.array) -> None:
        """DFSPH after the densities: divergence solve on v, non-pressure forces, v* = v + dt a, density solve
        on v*, then positions from v* (XSPH-smoothed if asked)."""
        model = self.model
        device = model.device
        n = model.particle_count
        x, v = view.x, view.v
        density, pressure = view.density, view.pressure
        p = self.params
        flags, world, mass, rest_density = view.flags, view.tag, view.mass, view.rest_density
        self.dfsph.correct_divergence(view)
        wp.launch(
            nonpressure_forces, dim=n,
            inputs=[p, self.colliders, self.neighbors.order, self.neighbor_list, self.neighbor_count,
                    x, v, mass, flags, world, rest_density, density, pressure, self.wall_support,
                    model.gravity, self.stats,
                    self.accel],
            device=device,
        )
        wp.launch(advance_velocity, dim=n,
                  inputs=[flags, rest_density, self.stats, self.accel, self.accel_p, v, self.v_new], device=device)
        self.dfsph.correct_density(view, self.v_new)
        v_final = self.v_new
        if self.v_smooth is not None:
            wp.launch(xsph_smooth, dim=n,
                      inputs=[p, self.neighbors.order, self.neighbor_list, self.neighbor_count,
                              x, self.v_new, mass, flags, world, rest_density, density, self.v_smooth],
                      device=device)
            v_final = self.v_smooth
        for hook in self.substep_hooks:  # view.pressure still holds what nonpressure_forces read
            hook.before_advance(self, view, body_q)
        self.dfsph.pressure(view)
        wp.launch(
            advance_position, dim=n,
            inputs=[p, self.colliders, body_q, rest_density, world, self.accel, self.accel_p, v_final, 1,
                    self.status, self.stats, flags, x, v, mass, self._body_qd, self.wall_impulse],
            device=device,
        )
        for hook in self.substep_hooks:
            hook.after_advance(self, view, body_q)

    def sample(self, state: newton.State, points, world: int = 0) -> np.ndarray:
        """Probe the fluid at ``points`` (N x 3, in ``world``): Shepard-interpolated pressure [Pa] and density
        [kg/m^3], and the kernel-weight sum (about 1 inside the fluid, 0 outside). Returns an N x 3 array.

        Rebuilds the neighbour grid from ``state`` and reads its density and pressure (those of the last
        substep); host side, not for use inside a captured step."""
        device = self.model.device
        pts = wp.array(np.asarray(points, dtype=np.float32).reshape(-1, 3), dtype=wp.vec3, device=device)
        pw = wp.full(pts.shape[0], world, dtype=wp.int32, device=device)
        out = wp.zeros(pts.shape[0], dtype=wp.vec3, device=device)
        model = self.model
        if self._probe_search is None:
            self._probe_search = NeighborSearch(model, self.support_radius)
        tag = self._probe_search.build(self.params, state.particle_q, model.particle_flags, self.rest_density,
                                       model.particle_world)
        wp.launch(
            interpolate_fields, dim=pts.shape[0],
            inputs=[self.params, self._probe_search.grid_id, state.particle_q, model.particle_mass,
                    model.particle_flags, tag, self.rest_density, state.sph.density, state.sph.pressure, pts, pw, out],
            device=device,
        )
        return out.numpy()

    # ------------------------------------------------------------------ diagnostics
    def diagnostics(self) -> dict:
        """Host copy of the solver's counters (synchronises the device)."""
        status = self.status.numpy()
        stats = fold_host(self.stats.numpy())
        count = max(float(stats[F_COUNT]), 1.0)
        return {
            "substeps": int(status[S_STEP_SUBSTEPS]),
            "substeps_total": int(status[S_SUBSTEP]),
            "substeps_needed": int(status[S_NEEDED]),
            "iterations": int(status[S_ITER]),
            "iterations_step": int(status[S_ITER_TOTAL]),
            "divergence_iterations": int(status[S_DIV_ITER]),
            "divergence_iterations_step": int(status[S_DIV_ITER_TOTAL]),
            "dt": float(stats[F_DT]),
            "dt_cfl": float(stats[F_DT_CFL]),
            "sim_time": float(stats[F_TIME]),
            "max_speed": float(stats[F_VMAX_LAST]),
            "max_density_ratio": float(stats[F_RHO_MAX]),
            "density_error_mean": float(stats[F_ERR_SUM_DENSITY]) / count,
            "pressure_solver_error": float(stats[F_ERR_MEAN]),
            "divergence_error": float(stats[F_DIV_ERR]),
            "dt_iteration_cap": float(stats[F_DT_ITER]),
            "particles_lost": int(status[S_LOST]),
            "fluid_particles": int(count),
        }

    def cfl_dt(self) -> float:
        """The CFL bound of the last substep [s] (host read; a coupling's lock-step piece length)."""
        return float(self.stats.numpy()[F_DT_CFL])

    @property
    def particles_lost(self) -> int:
        """Fluid particles that left the domain so far (deactivated, never silently dropped)."""
        return int(self.status.numpy()[S_LOST])

    def raise_if_diverged(self) -> None:
        """Raise :class:`SimulationDivergedError` if any substep so far blew up."""
        status = self.status.numpy()
        cfg = self.config
        checks = (
            ("nan", S_NAN, "non-finite position or velocity (NaN/inf)"),
            ("density", S_DENSITY, f"density above {cfg.max_density_ratio} x rest density"),
            ("speed", S_SPEED, f"speed above the limit {self.params.max_speed:.3g} m/s"),
            ("dt", S_DT, f"CFL time step below dt_min = {cfg.dt_min:g} s"),
            ("density_error", S_DENSITY_MEAN, f"mean density error above max_density_error = {cfg.max_density_error}"),
            ("escaped", S_ESCAPED, f"more than max_particles_lost = {cfg.max_particles_lost} particles left"),
            ("neighbors", S_NEIGHBORS, f"more neighbours than max_neighbors = {self.params.max_neighbors} "
             "(raise SPHConfig.max_neighbors)"),
        )
        fired = [(kind, text) for kind, slot, text in checks if status[slot]]
        if fired:
            value = float(self.stats.numpy()[F_BAD_VALUE])
            raise SimulationDivergedError(int(status[S_BAD_SUBSTEP]), "; ".join(t for _, t in fired),
                                          f"offending value {value:.4g}", tuple(k for k, _ in fired))

    def clear_divergence(self) -> None:
        """Forget the divergence flags (and the offending value), so that ``step`` runs again after the caller
        has repaired the state (e.g. reset the world that blew up in a batched model). Non-finite running
        statistics the blow-up left (a NaN in a reduction would pass every convergence test) are cleared too.
        Host side."""
        status = self.status.numpy()
        for slot in (S_NAN, S_DENSITY, S_SPEED, S_DT, S_DENSITY_MEAN, S_ESCAPED, S_NEIGHBORS):
            status[slot] = 0
        status[S_BAD_SUBSTEP] = NO_SUBSTEP
        self.status.assign(status)
        stats = self.stats.numpy().reshape(int(STRIPES), STATS_SIZE)
        bad = ~np.isfinite(stats)
        stats[bad] = 0.0
        if bad[0, int(F_DT_ITER)]:
            stats[0, int(F_DT_ITER)] = min(self.config.dt_max, self.config.cfl * self.spacing / self.speed_of_sound)
        stats[0, int(F_BAD_VALUE)] = 0.0
        self.stats.assign(stats.reshape(-1))

    def save_particle_state(self) -> list:
        """Device copies of the per-particle state the solver carries from step to step (DFSPH's warm-start
        pressure coefficients; nothing for WCSPH and PCISPH), for :meth:`restore_particle_state`: rolling a
        model back to a saved ``State`` then repeats the steps exactly."""
        if self.dfsph is None:
            return []
        return [wp.clone(self.dfsph.kappa_density), wp.clone(self.dfsph.kappa_divergence)]

    def restore_particle_state(self, saved: list) -> None:
        """Put back what :meth:`save_particle_state` returned."""
        if self.dfsph is None:
            return
        wp.copy(self.dfsph.kappa_density, saved[0])
        wp.copy(self.dfsph.kappa_divergence, saved[1])

    def reset_particles(self, mask) -> None:
        """Forget the per-particle warm-start state (DFSPH's pressure coefficients) of the particles where
        ``mask`` (host array, one entry per model particle) is non-zero, as for freshly built particles: for
        resetting some worlds of a batched model. Host side."""
        if self.dfsph is None:
            return
        keep = np.asarray(mask).reshape(-1) == 0
        for arr in (self.dfsph.kappa_density, self.dfsph.kappa_divergence):
            a = arr.numpy()
            a[: len(keep)] *= keep
            arr.assign(a)

    def compute_density(self, state: newton.State) -> None:
        """Write the densities and pressures of ``state``'s particles into ``state.sph`` as the next step's first
        substep computes them (fluid and walls), without stepping: a recorder's frame 0 shows the initial state's
        densities instead of zeros. Host side, not inside a captured step."""
        model = self.model
        n = model.particle_count
        body_q = state.body_q if state.body_q is not None else self._no_bodies
        self._body_qd = state.body_qd if state.body_qd is not None else self._no_body_qd
        view = self._state_view(state)
        if self.reorder is not None:
            self.neighbors.build(self.params, view.x, view.flags, view.rest_density, view.world)
            view = self.reorder.gather(self.neighbors.order, view, n)
        world = self.neighbors.build(self.params, view.x, view.flags, view.rest_density, view.world)
        wp.launch(
            compute_density, dim=n,
            inputs=[self.params, self.colliders, body_q, self.neighbors.grid_id, self.neighbors.cells,
                    self.neighbors.order, view.x, view.mass, view.flags, world, view.rest_density, self.status,
                    self.stats, view.density, view.pressure, self.wall_grad, model.gravity, self.wall_support,
                    self.dfsph_factor, self.neighbor_list, self.neighbor_count, self._body_qd, self.wall_flux],
            device=model.device,
        )
        if self.reorder is not None:
            self.reorder.scatter(self._state_view(state), n)

    def _container_domain(self, model: newton.Model, margin: float):
        """Union of the container shapes' bounding boxes, grown by ``margin`` (None if there are none)."""
        sph = model.sph
        if model.shape_count == 0 or getattr(sph, "container", None) is None:
            return None, None
        cont = sph.container.numpy()
        types = model.shape_type.numpy()
        xf = model.shape_transform.numpy()
        scale = model.shape_scale.numpy()
        body = model.shape_body.numpy()
        lo = np.full(3, np.inf)
        hi = np.full(3, -np.inf)
        for s in np.nonzero(cont)[0]:
            if body[s] >= 0:
                return None, None
            if types[s] == int(newton.GeoType.BOX):
                he = scale[s]
                q = xf[s][3:]
                rot = _quat_to_matrix(q)
                ext = np.abs(rot) @ he
            elif types[s] == int(newton.GeoType.SPHERE):
                ext = np.full(3, scale[s][0])
            else:
                return None, None
            lo = np.minimum(lo, xf[s][:3] - ext - margin)
            hi = np.maximum(hi, xf[s][:3] + ext + margin)
        if not np.all(np.isfinite(lo)):
            return None, None
        return tuple(float(a) for a in lo), tuple(float(b) for b in hi)


def _quat_to_matrix(q: np.ndarray) -> np.ndarray:
    x, y, z, w = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )

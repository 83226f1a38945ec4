# SPDX-License-Identifier: Apache-2.0
"""SolverSPH: the fluid particles of a Newton model, stepped by a registered pressure method.

The shared pipeline of a substep lives here: the CFL step (timestep.py), the neighbour search, the density
pass (densities, the boundary model's wall terms, the neighbour list), the non-pressure forces, the method's
solve (:mod:`sphere_newton.sph.methods`), XSPH, and the position update with the last-resort wall contact.
"""

from __future__ import annotations

import math

import numpy as np
import warp as wp

import newton
from newton.solvers import SolverBase
from newton.solvers.experimental.coupled import CouplingInterface

from ..colliders import gather_colliders
from .body_surface import BodySurface, build_body_surface, surface_pressure_impulse, surface_room
from .boundary import Colliders, body_point_velocity, build_colliders, collider_terms, sample_colliders, \
    wall_layer_weight, wall_viscosity_accel
from .boundary_models import get_boundary_model
from .config import SPHConfig
from .diagnostics import (
    F_BAD_VALUE,
    F_COUNT,
    F_DIV_ERR,
    F_DT,
    F_DT_CFL,
    F_DT_ITER,
    F_ERR_MEAN,
    F_ERR_SUM_DENSITY,
    F_AMAX,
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
    S_ITER,
    S_ITER_TOTAL,
    S_LOST,
    S_NAN,
    S_NEEDED,
    S_NEIGHBORS,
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
    launch_fold,
    stripe_max,
    vec_finite,
)
from .methods import get_method
from .neighbors import TRAVERSAL_CELLS, TRAVERSAL_HASHGRID, CellGrid, NeighborSearch, cell_coords, cell_row, grid_point
from .params import ACTIVE, INFLOW, FluidParams, wall_pressure_accel, wall_support_accel
from .particles import FluidParticles, NeighborList, ParticleView, WallTerms, fluid_at
from .reorder import CellReorder
from .smoothing import KERNEL_IDS, kernel_w
from .tiles import CellTasks, density_tail, record_neighbor
from .timestep import begin_step, choose_dt, reduce_speed
from .viscosity import VISC_ARTIFICIAL, VISCOSITY_IDS, artificial_viscosity, xsph_term
from .wall_friction import wall_shear_accel


@wp.kernel
def compute_density(
    params: FluidParams,
    colliders: Colliders,
    body_q: wp.array[wp.transform],
    body_qd: wp.array[wp.spatial_vector],
    grid: wp.uint64,
    cells: CellGrid,
    fp: FluidParticles,
    nb: NeighborList,
    walls: WallTerms,
    gravity: wp.array[wp.vec3],
    status: wp.array[wp.int32],
    stats: wp.array[wp.float32],
):
    """Density (fluid sum plus the boundary model's wall density), the wall terms, and the neighbour list the
    later passes of the substep read (``nb.ids[k * n + i]``, the k-th neighbour of particle i: its fluid
    particles of the same world within the support radius, in grid order); flags NaN, density blow-up and a
    full list. One thread per particle; ``"tiles"`` runs :func:`~sphere_newton.sph.tiles.tiled_density`
    instead, which shares :func:`~sphere_newton.sph.tiles.density_tail`."""
    tid = wp.tid()
    i = nb.order[tid]
    if not fluid_at(fp, i):
        nb.count[i] = 0
        return
    xi = fp.x[i]
    w = fp.world[i]
    mi = fp.mass[i]
    rho = mi * kernel_w(0.0, params.h, params.kernel)
    h2 = params.h * params.h
    n = nb.count.shape[0]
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
                if fp.world[j] != w or j == i:
                    continue
                record_neighbor(nb.ids, n, i, count, cap, j)
                count += 1
                rho += fp.mass[j] * kernel_w(wp.sqrt(r2), params.h, params.kernel)
    else:
        query = wp.hash_grid_query(grid, grid_point(params, xi, w), params.h)
        j = int(0)
        while wp.hash_grid_query_next(query, j):
            xij = xi - fp.x[j]
            r2 = wp.dot(xij, xij)
            if r2 >= h2:
                continue
            if fp.world[j] != w or j == i:
                continue
            record_neighbor(nb.ids, n, i, count, cap, j)
            count += 1
            rho += fp.mass[j] * kernel_w(wp.sqrt(r2), params.h, params.kernel)
    density_tail(params, colliders, body_q, body_qd, fp, nb, walls, gravity, status, stats, i, tid, rho, count)


@wp.kernel
def nonpressure_forces(
    params: FluidParams,
    colliders: Colliders,
    fp: FluidParticles,
    nb: NeighborList,
    walls: WallTerms,
    wall_support: int,
    gravity: wp.array[wp.vec3],
    stats: wp.array[wp.float32],
    accel: wp.array[wp.vec3],
):
    """Gravity and artificial viscosity (fluid and walls): the non-pressure acceleration of an iterative
    method; with ``wall_support`` also the wall's hydrostatic term of the last substep's pressure (for a method
    whose pressure solve does not carry it)."""
    tid = wp.tid()
    i = nb.order[tid]
    if not fluid_at(fp, i):
        accel[i] = wp.vec3(0.0)
        return
    w = fp.world[i]
    a = gravity[wp.max(w, 0)]
    if params.viscosity == VISC_ARTIFICIAL:
        xi = fp.x[i]
        vi = fp.v[i]
        rho_i = fp.density[i]
        n = nb.count.shape[0]
        for k in range(nb.count[i]):
            j = nb.ids[k * n + i]
            a += artificial_viscosity(xi - fp.x[j], vi - fp.v[j], rho_i, fp.density[j], fp.mass[j], params.h,
                                      params.spacing, params.alpha, params.c0, params.kernel)
    if colliders.viscous != 0:
        a += wall_viscosity_accel(colliders, fp.x[i], fp.v[i], w, fp.density[i], fp.rest_density[i], params.h,
                                  params.spacing, params.c0, params.kernel)
    if params.wall_friction != 0:
        a += wall_shear_accel(colliders, fp.x[i], fp.v[i], w, fp.density[i], fp.rest_density[i], params.h,
                              params.spacing, params.nu, params.wall_weight, stats[F_DT])
    stripe_max(stats, F_AMAX, tid, wp.length(a))
    if wall_support != 0 and params.wall_density != 0:
        # the walls' hydrostatic terms of the last substep's pressure; a mirroring wall's share along it is in the
        # method's own solve (its lagged pressure is not that of this step's length)
        a += wall_pressure_accel(params, fp.pressure[i], fp.density[i], fp.rest_density[i], walls.support[i],
                                 walls.tangent[i], gravity[wp.max(w, 0)], wp.vec3(0.0))
    accel[i] = a


@wp.kernel
def advance_velocity(
    fp: FluidParticles,
    stats: wp.array[wp.float32],
    accel: wp.array[wp.vec3],
    accel_p: wp.array[wp.vec3],
    v_new: wp.array[wp.vec3],
):
    i = wp.tid()
    if fluid_at(fp, i):
        v_new[i] = fp.v[i] + stats[F_DT] * (accel[i] + accel_p[i])
    else:
        v_new[i] = fp.v[i]


@wp.kernel
def xsph_smooth(
    params: FluidParams,
    fp: FluidParticles,
    nb: NeighborList,
    v: wp.array[wp.vec3],
    v_out: wp.array[wp.vec3],
):
    tid = wp.tid()
    i = nb.order[tid]
    vi = v[i]
    if not fluid_at(fp, i):
        v_out[i] = vi
        return
    xi = fp.x[i]
    rho_i = fp.density[i]
    dv = wp.vec3(0.0)
    n = nb.count.shape[0]
    for k in range(nb.count[i]):
        j = nb.ids[k * n + i]
        xij = xi - fp.x[j]
        r2 = wp.dot(xij, xij)
        dv += xsph_term(wp.sqrt(r2), vi - v[j], rho_i, fp.density[j], fp.mass[j], params.h, params.kernel)
    v_out[i] = vi + params.xsph_eps * dv


@wp.kernel
def advance_position(
    params: FluidParams,
    colliders: Colliders,
    body_q: wp.array[wp.transform],
    body_qd: wp.array[wp.spatial_vector],
    fp: FluidParticles,
    accel: wp.array[wp.vec3],
    accel_p: wp.array[wp.vec3],
    v_final: wp.array[wp.vec3],
    use_final: int,
    status: wp.array[wp.int32],
    stats: wp.array[wp.float32],
    wall_impulse: wp.array[wp.spatial_vector],
):
    """Update velocities (``v + dt a``, or the method's or XSPH's final ones; an ``INFLOW`` particle keeps its
    nozzle velocity) and positions, keep particles out
    of colliders, count the ones that leave the domain, and flag NaNs and speed blow-ups (a flagged substep
    writes nothing, so the state never holds NaNs). Also reduces the largest speed for the next CFL step.

    The last-resort wall contact takes out the particle's velocity into the nearest collider relative to the
    collider's own velocity (reflecting it, for a reflecting boundary model); on a body-attached collider the
    momentum it takes out goes to ``wall_impulse`` (per body, force part and torque about the COM), which
    two-way coupling hands to the body."""
    i = wp.tid()
    if not fluid_at(fp, i) or diverged(status):
        return
    dt = stats[F_DT]
    vi = wp.vec3(0.0)
    if use_final != 0:
        vi = v_final[i]
    else:
        vi = fp.v[i] + dt * (accel[i] + accel_p[i])
    if (fp.flags[i] & INFLOW) != 0:  # in its emitter's inflow buffer: driven at the nozzle's velocity
        vi = fp.v[i]
    xi = fp.x[i] + dt * vi
    if not (vec_finite(xi) and vec_finite(vi)):
        flag_divergence(status, stats, S_NAN, 0.0)
        return
    speed = wp.length(vi)
    if speed > params.max_speed:
        flag_divergence(status, stats, S_SPEED, speed)
        return
    gamma, grad, d_min, n, sup, tan, k_min, flux = sample_colliders(colliders, body_q, body_qd, xi, fp.world[i],
                                                                    params.h, wp.vec3(0.0))
    r = params.contact_radius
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
            if params.wall_reflect != 0:
                vt = vrel - vn * n
                vi = vw + vt * wp.sqrt(1.0 - params.absorption) - params.restitution * vn * n
            else:
                vi = vi - vn * n
            if b >= 0:
                f = fp.mass[i] * (v_before - vi)  # the impulse the particle gives the body
                com = wp.transform_point(body_q[b], colliders.body_com[b])
                wp.atomic_add(wall_impulse, b, wp.spatial_vector(f, wp.cross(xi - com, f)))
    fp.x[i] = xi
    fp.v[i] = vi
    stripe_max(stats, F_VMAX, i, wp.length(vi))
    if params.has_domain != 0:
        lo = params.domain_lower
        hi = params.domain_upper
        if xi[0] < lo[0] or xi[1] < lo[1] or xi[2] < lo[2] or xi[0] > hi[0] or xi[1] > hi[1] or xi[2] > hi[2]:
            fp.flags[i] = fp.flags[i] & ~ACTIVE
            lost = wp.atomic_add(status, S_LOST, 1) + 1
            if params.max_lost >= 0 and lost > params.max_lost:
                flag_divergence(status, stats, S_ESCAPED, float(lost))


@wp.func
def body_wall_accel(ki: float, rho0: float, gv: wp.vec3, p: float, rho: float, sup: wp.vec3, n: wp.vec3,
                    g: wp.vec3, h: float):
    """What a body's wall does to a fluid particle, as (pressure, hydrostatic) accelerations: the wall's pressure
    acceleration ``-kappa_i rho0 grad gamma`` and the normal part of its hydrostatic term. A frictionless wall
    takes only that normal part: the part along the wall (vertical on a side face) stands for the fluid's own
    pressure gradient that the wall truncates from the kernel, carried by the fluid below, not by the wall (on a
    floating box's sides it pulled the box down by a third of its weight at 0.02 m spacing)."""
    sup_n = wp.dot(sup, n) * n
    return -ki * rho0 * gv, wall_support_accel(p, rho, rho0, sup_n, g, h)


@wp.kernel
def accumulate_wall_reaction(
    params: FluidParams,
    colliders: Colliders,
    body_q: wp.array[wp.transform],
    fp: FluidParticles,
    kappa: wp.array[float],
    gravity: wp.array[wp.vec3],
    status: wp.array[wp.int32],
    stats: wp.array[wp.float32],
    impulse: wp.array[wp.spatial_vector],
):
    """Add ``-m_i a_ik dt`` of every body shape ``k`` near fluid particle ``i`` to its body's impulse: ``a_ik``
    is the wall's pressure acceleration ``-kappa_i rho0 grad gamma_k`` plus the normal part of its hydrostatic
    term."""
    i = wp.tid()
    if not fluid_at(fp, i) or diverged(status):
        return
    dt = stats[F_DT]
    xi = fp.x[i]
    w = fp.world[i]
    g = gravity[wp.max(w, 0)]
    rho = fp.density[i]
    p = fp.pressure[i]
    rho0 = fp.rest_density[i]
    mi = fp.mass[i]
    ki = kappa[i]
    for k in range(colliders.count):
        b = colliders.body[k]
        if b < 0:
            continue
        sw = colliders.world[k]
        if sw >= 0 and sw != w:
            continue
        gs, gv, d, n, sup, tan = collider_terms(colliders, k, body_q, xi, params.h, g)
        if gs <= 0.0 and wp.length(sup) == 0.0:
            continue
        a_p, a_s = body_wall_accel(ki, rho0, gv, p, rho, sup, n, g, params.h)
        f = -mi * (a_p + a_s)  # force of particle i on the body
        com = wp.transform_point(body_q[b], colliders.body_com[b])
        arm = (xi - d * n) - com
        wp.atomic_add(impulse, b, wp.spatial_vector(f * dt, wp.cross(arm, f) * dt))


@wp.kernel
def interpolate_fields(
    params: FluidParams,
    grid: wp.uint64,
    fp: FluidParticles,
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
        qj = q - fp.x[j]
        r2 = wp.dot(qj, qj)
        if r2 >= params.h * params.h:
            continue
        if fp.world[j] != pw:
            continue
        w = kernel_w(wp.sqrt(r2), params.h, params.kernel) * fp.mass[j] / fp.density[j]
        num_p += w * fp.pressure[j]
        num_rho += w * fp.density[j]
        den += w
    if den > 0.0:
        out[k] = wp.vec3(num_p / den, num_rho / den, den)
    else:
        out[k] = wp.vec3(0.0)


class SolverSPH(SolverBase, CouplingInterface):
    """Smoothed-particle hydrodynamics for the fluid particles of a Newton :class:`~newton.Model`.

    The pressure method (``config.method``) is a registered :class:`~sphere_newton.sph.methods.base.
    PressureMethod`, the boundary model (``config.boundary``) a registered
    :class:`~sphere_newton.sph.boundary_models.BoundaryModel`.

    Fluid particles are those with ``sph:rest_density > 0`` and ``ParticleFlags.ACTIVE``; other particles
    (cloth, proxies) are left to their own solvers. Register the attributes with
    :meth:`register_custom_attributes` before building, e.g. through
    :func:`sphere_newton.scene.add_fluid_block`. Colliders are the model's shapes with
    ``ShapeFlags.COLLIDE_PARTICLES``; ``sph:container = 1`` on a box or sphere keeps the fluid inside it.

    ``step(state_in, state_out, control, contacts, dt)`` advances exactly ``dt``: with
    ``config.adaptive_dt`` it takes as many CFL-limited substeps as needed (a device-side loop, so the step
    can be captured in a CUDA graph), otherwise one substep of ``dt``.

    **Coupling interface.** A coupling (:mod:`sphere_newton.coupling`) may use exactly these, nothing else:

    - :attr:`spacing`, :attr:`support_radius`, :attr:`speed_of_sound`, :attr:`config`, :attr:`rest_density`;
    - :meth:`add_substep_hook`: ``before_advance(solver, view, body_q)`` / ``after_advance(...)`` in every
      substep, ``view`` a :class:`~sphere_newton.sph.particles.ParticleView` of the particles being stepped;
    - :attr:`substep_dt` (the substep's dt, one float on the device) and :attr:`status` (divergence flags:
      ``diverged(status)`` in a kernel) for the hooks' kernels;
    - :meth:`accumulate_wall_reaction` (inside ``before_advance``: the fluid's wall force on bodies and, with
      :meth:`body_surface`, its pressure integrated over their surfaces) and :attr:`wall_contact_impulse` /
      :meth:`reset_wall_contact_impulse` (the wall contact's share);
    - :meth:`cfl_dt` (the last substep's CFL bound, host side) and :attr:`supports_two_way_rigid`.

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
        method_cls = get_method(config.method)
        self.boundary_model = get_boundary_model(config.boundary)

        # speed of sound: 10 x the free-fall speed over the fluid's height (plus the drop to the domain floor)
        gravity = model.gravity.numpy()[0] if model.gravity is not None else np.zeros(3)
        gmag = float(np.linalg.norm(gravity))
        self.gravity_magnitude = gmag
        x = model.particle_q.numpy()[fluid]
        gathered = gather_colliders(model, user="the SPH boundary")
        self.colliders: Colliders = build_colliders(model, config.kernel, self.support_ratio, gathered)
        self._collider_indices = gathered.indices  # the model's shape index of each collider row
        if not self.boundary_model.wall_viscosity:
            self.colliders.viscous = 0  # sph:wall_viscosity belongs to the pressure model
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
        p.kernel = kernel_id
        p.h = h
        p.spacing = self.spacing
        p.c0 = c0
        p.tait_gamma = config.tait_exponent
        p.viscosity = VISCOSITY_IDS[config.viscosity]
        p.alpha = config.viscosity_alpha
        p.xsph_eps = config.xsph_epsilon
        self.boundary_model.configure(p, self.spacing)
        p.nu = config.kinematic_viscosity
        p.wall_weight = wall_layer_weight(config.kernel, self.support_ratio)
        p.sound_cfl = 1 if method_cls.explicit else 0
        p.iteration_cap = 0 if method_cls.explicit else 1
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
        p.iteration_target = config.iteration_target
        # each world at its own place in the neighbour grid: a lattice of pitch domain (or particle) extent
        if self.domain is not None:
            extent = np.subtract(self.domain[1], self.domain[0])
        else:
            extent = np.ptp(x, axis=0) if len(x) else np.zeros(3)
        shift, lattice = NeighborSearch.world_lattice(model, extent, h)
        p.grid_shift = wp.vec3(*shift)
        p.grid_lattice = lattice
        # "tiles" sorts by cell as "cells" does; only its density pass differs (tiles.py)
        cells = config.neighbor_search in ("cells", "tiles")
        p.traversal = TRAVERSAL_CELLS if cells else TRAVERSAL_HASHGRID
        if config.max_neighbors is not None:
            p.max_neighbors = config.max_neighbors
        else:
            p.max_neighbors = int(math.ceil(1.5 * 4.0 / 3.0 * math.pi * self.support_ratio**3)) + 8
        self.params = p

        m = max(n, 1)
        traversal = config.neighbor_search if cells else "hashgrid"
        self.neighbors = NeighborSearch(
            model, h, traversal, lower=None if self.domain is None else self.domain[0],
            lattice_extent=np.asarray(shift) * lattice,
        )
        self.cell_tasks = CellTasks(self.neighbors) if traversal == "tiles" else None
        self._probe_search = None  # a HashGrid for sample(), made on first use
        self._body_surface: BodySurface | None = None  # surface points on the bodies, made on first use
        # the density pass's neighbour list, neighbour k of particle i at [k * n + i] (coalesced over i)
        self.neighbor_list = NeighborList()
        self.neighbor_list.order = self.neighbors.order
        self.neighbor_list.ids = wp.zeros(m * p.max_neighbors, dtype=wp.int32, device=device)
        self.neighbor_list.count = wp.zeros(m, dtype=wp.int32, device=device)
        self.accel = wp.zeros(m, dtype=wp.vec3, device=device)
        self.accel_p = wp.zeros(m, dtype=wp.vec3, device=device)  # stays zero: for methods without one
        xsph = config.viscosity == "xsph"
        self.v_new = wp.zeros(m if xsph else 1, dtype=wp.vec3, device=device)
        self.v_smooth = wp.zeros(m, dtype=wp.vec3, device=device) if xsph else None
        self.walls = WallTerms()
        self.walls.grad = wp.zeros(m, dtype=wp.vec3, device=device)
        self.walls.support = wp.zeros(m, dtype=wp.vec3, device=device)
        self.walls.tangent = wp.zeros(m, dtype=wp.mat33, device=device)
        self.walls.flux = wp.zeros(m, dtype=float, device=device)  # moving walls: sum_k grad gamma_k . v_k
        self._no_bodies = wp.zeros(1, dtype=wp.transform, device=device)  # no allocation inside a step
        self._no_body_qd = wp.zeros(1, dtype=wp.spatial_vector, device=device)
        self.body_qd = self._no_body_qd  # the stepped state's body twists (moving walls, wall contact), see step()
        self.wall_contact_impulse = wp.zeros(max(model.body_count, 1), dtype=wp.spatial_vector, device=device)
        status = np.zeros(STATUS_SIZE, np.int32)
        status[S_BAD_SUBSTEP] = NO_SUBSTEP
        self.status = wp.array(status, dtype=wp.int32, device=device)
        stats = np.zeros(STATS_SIZE * STRIPES, np.float32)
        # the iteration-count cap starts at the WCSPH step (methods.base.adapt_dt_to_iterations)
        stats[F_DT_ITER] = min(config.dt_max, config.cfl * self.spacing / c0)
        self.stats = wp.array(stats, dtype=wp.float32, device=device)
        self.status_cond = self.status[S_COND : S_COND + 1]
        self.status_pc_cond = self.status[S_PC_COND : S_PC_COND + 1]
        self.substep_dt = self.stats[F_DT : F_DT + 1]
        """The current substep's dt [s], one float on the device (for coupling kernels)."""
        self.method = method_cls(self, config.method_options)
        """The pressure method (:mod:`sphere_newton.sph.methods`)."""
        carried = len(self.method.carried)
        self.reorder = CellReorder(model, carried) if config.neighbor_search != "hashgrid" else None
        self._steps = 0
        self.substep_hooks: list = []
        """Coupling hooks (:meth:`add_substep_hook`)."""
        self.fixed_substeps: int | None = None
        """If set, ``step`` runs exactly this many equal substeps, unrolled, instead of the device loop.
        Needed to capture a step in a CUDA graph with Warp 1.19, which cannot rebuild a ``HashGrid`` inside
        ``wp.capture_while`` on CUDA; ``diagnostics()["substeps_needed"]`` tells when the CFL limit asked
        for more (the step is still taken, in this many parts), and :class:`SceneStepper` then re-captures."""

    # ------------------------------------------------------------------ Newton API
    @classmethod
    def register_custom_attributes(cls, builder: newton.ModelBuilder) -> None:
        """Declare the ``sph`` namespace: per-particle ``rest_density`` [kg/m^3] (0 = not a fluid particle),
        ``support_radius`` [m] and ``spacing`` [m] (the lattice spacing the particle was built at) on the model,
        ``density`` and ``pressure`` [Pa] on the state, the per-shape
        ``container`` flag (1 = the fluid lives inside this shape), ``no_slip`` (1 = the wall rubs under the
        ``noslip`` boundary model, 0 = free-slip; per local axis for a box container's faces, x for other shapes;
        wall_friction.py) and ``wall_viscosity``: the artificial-viscosity coefficient of the shape's wall under
        the ``pressure`` model (boundary.py; per local axis for a box container's faces, x for a plane)."""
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
        builder.add_custom_attribute(
            A(name="no_slip", frequency=F.SHAPE, assignment=M.MODEL, dtype=wp.vec3, default=wp.vec3(1.0),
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
        self.body_qd = state_in.body_qd if state_in.body_qd is not None else self._no_body_qd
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
        return ParticleView(state.particle_q, state.particle_qd, state.sph.density, state.sph.pressure,
                            model.particle_mass, model.particle_flags, model.particle_world, self.rest_density,
                            carried=list(self.method.carried))

    def _substep(self, view: ParticleView, body_q: wp.array, dt: float, fixed_left: int = 0) -> None:
        """The shared pipeline: CFL step, neighbours, densities, then the method's part (see
        :class:`~sphere_newton.sph.methods.base.PressureMethod`), XSPH, the hooks and the position update."""
        model = self.model
        device = model.device
        n = model.particle_count
        p = self.params
        method = self.method
        launch_fold(self.stats)
        wp.launch(choose_dt, dim=1, inputs=[p, dt, self.gravity_magnitude, fixed_left, self.status, self.stats],
                  device=device)
        # from here on a particle's world is its neighbour-grid tag (its world if it is active fluid)
        tag = self.neighbors.build(p, view.x, view.flags, view.rest_density, view.world)
        view = ParticleView(view.x, view.v, view.density, view.pressure, view.mass, view.flags, view.world,
                            view.rest_density, carried=view.carried, tag=tag)
        self._density_pass(view, body_q)
        method.prepare(view, body_q)
        method.forces(view, body_q)
        accel_p, v_final = method.solve(view, body_q)
        if accel_p is None:
            accel_p = self.accel_p
        if self.v_smooth is not None:
            if v_final is None:
                self.advance_velocity(view, self.accel, accel_p, self.v_new)
                v_final = self.v_new
            wp.launch(xsph_smooth, dim=n, inputs=[p, view.fluid(), self.neighbor_list, v_final, self.v_smooth],
                      device=device)
            v_final = self.v_smooth
        for hook in self.substep_hooks:
            hook.before_advance(self, view, body_q)
        method.finish(view, body_q)
        wp.launch(
            advance_position, dim=n,
            inputs=[p, self.colliders, body_q, self.body_qd, view.fluid(), self.accel, accel_p,
                    v_final if v_final is not None else self.accel, 1 if v_final is not None else 0,
                    self.status, self.stats, self.wall_contact_impulse],
            device=device,
        )
        for hook in self.substep_hooks:
            hook.after_advance(self, view, body_q)

    def _density_pass(self, view: ParticleView, body_q: wp.array) -> None:
        """Densities, wall terms and the neighbour list of ``view`` (the neighbour search built on it): one
        thread per particle, or with ``"tiles"`` one block per cell task (tiles.py)."""
        model = self.model
        inputs = [self.params, self.colliders, body_q, self.body_qd]
        rest = [view.fluid(), self.neighbor_list, self.walls, model.gravity, self.status, self.stats]
        if self.cell_tasks is not None:
            self.cell_tasks.density(*inputs, *rest)
        else:
            wp.launch(compute_density, dim=model.particle_count,
                      inputs=[*inputs, self.neighbors.grid_id, self.neighbors.cells, *rest], device=model.device)

    # ------------------------------------------------------------------ shared steps for the methods
    def nonpressure_forces(self, view: ParticleView, wall_support: bool = False) -> None:
        """Gravity and viscosity into :attr:`accel` (``wall_support``: plus the wall's hydrostatic term of the
        last substep's pressure)."""
        wp.launch(nonpressure_forces, dim=self.model.particle_count,
                  inputs=[self.params, self.colliders, view.fluid(), self.neighbor_list, self.walls,
                          1 if wall_support else 0, self.model.gravity, self.stats, self.accel],
                  device=self.model.device)

    def advance_velocity(self, view: ParticleView, accel: wp.array, accel_p: wp.array, out: wp.array) -> None:
        """``out = v + dt (accel + accel_p)`` for the fluid particles of ``view``."""
        wp.launch(advance_velocity, dim=self.model.particle_count,
                  inputs=[view.fluid(), self.stats, accel, accel_p, out], device=self.model.device)

    # ------------------------------------------------------------------ coupling interface
    def add_substep_hook(self, hook) -> None:
        """Run ``hook.before_advance(solver, view, body_q)`` and ``hook.after_advance(solver, view, body_q)`` in
        every substep, just before and just after positions advance."""
        self.substep_hooks.append(hook)

    @property
    def supports_two_way_rigid(self) -> bool:
        """The method and the boundary model give the wall reaction two-way rigid coupling needs."""
        return bool(self.method.two_way_rigid and self.boundary_model.two_way)

    def accumulate_wall_reaction(self, view: ParticleView, body_q: wp.array, impulse: wp.array,
                                 surface_impulse: wp.array | None = None) -> None:
        """Inside a substep hook's ``before_advance``: add the impulse the fluid's wall force gives each body in
        this substep (``-m_i a_ik dt`` of every body shape ``k`` near particle ``i``; force at the wall point,
        torque about the body's COM) to ``impulse`` (one spatial vector per body), and, given
        ``surface_impulse``, the impulse of the fluid's pressure on each body's surface
        (:func:`~sphere_newton.sph.body_surface.surface_pressure_impulse`: the pressure the method applied at the
        walls, extrapolated to the surface points with the hydrostatic gradient; call :meth:`body_surface` once
        before, outside a captured step)."""
        if not self.supports_two_way_rigid:
            raise ValueError(f"SPHConfig.method {self.config.method!r} with boundary {self.config.boundary!r} "
                             "gives no wall reaction for two-way rigid coupling")
        kappa = self.method.wall_pressure_factor(view)
        fp = view.fluid()
        model = self.model
        wp.launch(accumulate_wall_reaction, dim=model.particle_count,
                  inputs=[self.params, self.colliders, body_q, fp, kappa, model.gravity,
                          self.status, self.stats, impulse], device=model.device)
        if surface_impulse is None:
            return
        surface = self.body_surface()
        if surface.count:
            wp.launch(surface_pressure_impulse, dim=surface.count,
                      inputs=[self.params, self.neighbors.grid_id, self.colliders, body_q, surface.points, fp,
                              kappa, model.gravity, self.status, self.stats, surface_impulse], device=model.device)

    def body_surface(self) -> BodySurface:
        """The quadrature points on the body-attached colliders (:mod:`~sphere_newton.sph.body_surface`, at most half
        a particle spacing apart), built on the first call (host side: call it before capturing a step)."""
        if self._body_surface is None:
            surface = build_body_surface(self.model, self._collider_indices, 0.5 * self.spacing)
            if surface.count:
                wp.launch(surface_room, dim=surface.count,
                          inputs=[self.params, self.colliders, self.model.body_q, surface.points,
                                  surface.points.room], device=self.model.device)
            self._body_surface = surface
        return self._body_surface

    def reset_wall_contact_impulse(self) -> None:
        """Zero :attr:`wall_contact_impulse`: the momentum the last-resort wall contact took out of particles on
        each body since the last reset (a coupling hands it to the bodies)."""
        self.wall_contact_impulse.zero_()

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
        view = ParticleView(state.particle_q, state.particle_qd, state.sph.density, state.sph.pressure,
                            model.particle_mass, model.particle_flags, model.particle_world, self.rest_density,
                            tag=tag)
        wp.launch(interpolate_fields, dim=pts.shape[0],
                  inputs=[self.params, self._probe_search.grid_id, view.fluid(), pts, pw, out], device=device)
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
        """The CFL bound of the last substep [s] (host read; the stepper's lock-step reads ``stats[F_DT_CFL]`` on the
        device instead)."""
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

    def save_particle_state(self, state: newton.State | None = None) -> list:
        """Device copies of the state the fluid carries from step to step (the pressure method's warm starts and
        DFSPH's last substep lengths, the float statistics the next substep's length is chosen from) and, with
        ``state``, its densities and pressures (DFSPH's next step starts from the last one's), for
        :meth:`restore_particle_state`: rolling a model back to a saved ``State`` then repeats the steps
        exactly."""
        return [wp.clone(a) for a in self._carried(state)]

    def restore_particle_state(self, saved: list, state: newton.State | None = None) -> None:
        """Put back what :meth:`save_particle_state` returned (the same ``state``, or None, as it was given)."""
        for dst, src in zip(self._carried(state), saved, strict=True):
            wp.copy(dst, src)

    def _carried(self, state: newton.State | None) -> list[wp.array]:
        # the float statistics too: the next substep's length reads the last one's (its CFL bound, density
        # error, iteration cap)
        arrays = self.method.carried + self.method.carried_global + [self.stats]
        if state is not None:
            arrays += [state.sph.density, state.sph.pressure]
        return arrays

    def reset_particles(self, mask) -> None:
        """Forget the carried per-particle state (warm starts) of the particles where ``mask`` (host array, one
        entry per model particle) is non-zero, as for freshly built particles: for resetting some worlds of a
        batched model. Host side."""
        self.method.reset(np.asarray(mask).reshape(-1) == 0)

    def compute_density(self, state: newton.State) -> None:
        """Write the densities and pressures of ``state``'s particles into ``state.sph`` as the next step's first
        substep computes them (fluid and walls), without stepping: a recorder's frame 0 shows the initial state's
        densities instead of zeros. Host side, not inside a captured step."""
        model = self.model
        n = model.particle_count
        body_q = state.body_q if state.body_q is not None else self._no_bodies
        self.body_qd = state.body_qd if state.body_qd is not None else self._no_body_qd
        view = self._state_view(state)
        if self.reorder is not None:
            self.neighbors.build(self.params, view.x, view.flags, view.rest_density, view.world)
            view = self.reorder.gather(self.neighbors.order, view, n)
        tag = self.neighbors.build(self.params, view.x, view.flags, view.rest_density, view.world)
        view = ParticleView(view.x, view.v, view.density, view.pressure, view.mass, view.flags, view.world,
                            view.rest_density, carried=view.carried, tag=tag)
        self._density_pass(view, body_q)
        self.method.equation_of_state(view)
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

# SPDX-License-Identifier: Apache-2.0
"""PCISPH: predictive-corrective incompressible SPH (Solenthaler and Pajarola 2009).

Per substep, with the non-pressure acceleration ``a_np`` fixed, iterate:

1. predict ``x*_i = x_i + dt (v_i + dt (a_np + a_p))``;
2. predicted density ``rho*_i`` at x* (fluid neighbours plus the wall integral);
3. ``p_i <- max(p_i + delta_i (rho*_i - rho0), 0)`` with
   ``delta_i = 1 / (dt^2 (2 m_i^2 sum_lattice |grad W|^2 / rho0^2 + |grad gamma_i|^2))``: the lattice term of
   Solenthaler and Pajarola plus the wall's own response (without it the iteration overshoots at walls);
4. ``a_p = -sum_j m_j (p_i + p_j) / rho0^2 grad W_ij`` plus the mirrored wall term,

until the mean compression ``max(rho* - rho0, 0) / rho0`` is below ``pcisph_tolerance`` and the largest is
below ``pcisph_max_error`` (at least ``pcisph_min_iterations``, at most ``pcisph_max_iterations``). The
mean alone lets a few particles (a jet's tip pressed against a wall) compress by tens of percent while the
mean is met. The loop runs on the device
(``wp.capture_while``), so a captured step needs no host synchronisation.
"""

from __future__ import annotations

import warp as wp

from .boundary import Colliders, sample_colliders
from .dfsph import adapt_dt_to_iterations
from .diagnostics import (
    F_COUNT,
    F_DT,
    F_ERR_MAX,
    F_ERR_MEAN,
    F_ERR_SUM,
    S_ITER,
    S_ITER_TOTAL,
    S_PC_COND,
    diverged,
    launch_fold,
    stripe_add,
    stripe_max,
)
from .neighbors import TRAVERSAL_CELLS, CellGrid, cell_coords, cell_row, grid_point
from .kernels import kernel_grad, kernel_w
from .params import BOUNDARY_PRESSURE, FluidParams, is_fluid, wall_support_accel


@wp.kernel
def pcisph_begin(status: wp.array[wp.int32], pressure: wp.array[float], accel_p: wp.array[wp.vec3]):
    i = wp.tid()
    pressure[i] = 0.0
    accel_p[i] = wp.vec3(0.0)
    if i == 0:
        status[S_ITER] = 0
        status[S_PC_COND] = 1
        if diverged(status):
            status[S_PC_COND] = 0


@wp.kernel
def pcisph_predict(
    stats: wp.array[wp.float32],
    x: wp.array[wp.vec3],
    v: wp.array[wp.vec3],
    accel: wp.array[wp.vec3],
    accel_p: wp.array[wp.vec3],
    x_pred: wp.array[wp.vec3],
):
    i = wp.tid()
    dt = stats[F_DT]
    x_pred[i] = x[i] + dt * (v[i] + dt * (accel[i] + accel_p[i]))


@wp.kernel
def pcisph_correct_pressure(
    params: FluidParams,
    colliders: Colliders,
    body_q: wp.array[wp.transform],
    body_qd: wp.array[wp.spatial_vector],
    grid: wp.uint64,
    cells: CellGrid,
    order: wp.array[wp.int32],
    x: wp.array[wp.vec3],
    x_pred: wp.array[wp.vec3],
    mass: wp.array[float],
    flags: wp.array[wp.int32],
    world: wp.array[wp.int32],
    rest_density: wp.array[float],
    wall_grad: wp.array[wp.vec3],
    stats: wp.array[wp.float32],
    pressure: wp.array[float],
):
    tid = wp.tid()
    i = order[tid]
    if not is_fluid(flags, rest_density, i):
        return
    xi = x_pred[i]
    w = world[i]
    rho = mass[i] * kernel_w(0.0, params.h, params.kernel)
    h2 = params.h * params.h
    # candidates around the particle's position at the start of the substep, distances between predictions
    if params.traversal == TRAVERSAL_CELLS:
        c = cell_coords(cells, grid_point(params, x[i], w))
        for row in range(9):
            span = cell_row(cells, c, row)
            for k in range(span[0], span[1]):
                j = cells.ids[k]
                xij = xi - x_pred[j]
                r2 = wp.dot(xij, xij)
                if r2 >= h2:
                    continue
                if world[j] != w or j == i:
                    continue
                rho += mass[j] * kernel_w(wp.sqrt(r2), params.h, params.kernel)
    else:
        query = wp.hash_grid_query(grid, grid_point(params, x[i], w), params.h)
        j = int(0)
        while wp.hash_grid_query_next(query, j):
            xij = xi - x_pred[j]
            r2 = wp.dot(xij, xij)
            if r2 >= h2:
                continue
            if world[j] != w or j == i:
                continue
            rho += mass[j] * kernel_w(wp.sqrt(r2), params.h, params.kernel)
    rho0 = rest_density[i]
    if params.boundary == BOUNDARY_PRESSURE:
        gamma, grad, d_min, n_min, sup, k_min, flux = sample_colliders(colliders, body_q, body_qd, xi, w, params.h,
                                                                       wp.vec3(0.0))
        rho += rho0 * gamma
    dt = stats[F_DT]
    m = mass[i]
    # density response to the particle's own pressure: the fluid (lattice) part and the wall's
    gw = wall_grad[i]
    response = dt * dt * (2.0 * m * m * params.pc_lattice_grad2 / (rho0 * rho0) + wp.dot(gw, gw))
    delta = 1.0 / response
    pressure[i] = wp.max(pressure[i] + delta * (rho - rho0), 0.0)
    err = wp.max(rho - rho0, 0.0) / rho0
    stripe_add(stats, F_ERR_SUM, tid, err)
    stripe_max(stats, F_ERR_MAX, tid, err)


@wp.kernel
def pcisph_pressure_accel(
    params: FluidParams,
    order: wp.array[wp.int32],
    neighbors: wp.array[wp.int32],
    neighbor_count: wp.array[wp.int32],
    x: wp.array[wp.vec3],
    mass: wp.array[float],
    flags: wp.array[wp.int32],
    world: wp.array[wp.int32],
    rest_density: wp.array[float],
    pressure: wp.array[float],
    wall_grad: wp.array[wp.vec3],
    wall_support: wp.array[wp.vec3],
    gravity: wp.array[wp.vec3],
    accel_p: wp.array[wp.vec3],
):
    tid = wp.tid()
    i = order[tid]
    if not is_fluid(flags, rest_density, i):
        accel_p[i] = wp.vec3(0.0)
        return
    xi = x[i]
    rho0 = rest_density[i]
    pr_i = pressure[i] / (rho0 * rho0)
    a = wp.vec3(0.0)
    n = neighbor_count.shape[0]
    for k in range(neighbor_count[i]):
        j = neighbors[k * n + i]
        xij = xi - x[j]
        rho0_j = rest_density[j]
        a -= mass[j] * (pr_i + pressure[j] / (rho0_j * rho0_j)) * kernel_grad(xij, params.h, params.kernel)
    a -= pr_i * rho0 * wall_grad[i]  # the exact gradient of the wall's density term (boundary.py)
    a += wall_support_accel(pressure[i], rho0, rho0, wall_support[i], gravity[wp.max(world[i], 0)], params.h)
    accel_p[i] = a


@wp.kernel
def pcisph_check(params: FluidParams, status: wp.array[wp.int32], stats: wp.array[wp.float32]):
    it = status[S_ITER] + 1
    status[S_ITER] = it
    wp.atomic_add(status, S_ITER_TOTAL, 1)
    count = wp.max(stats[F_COUNT], 1.0)
    err = stats[F_ERR_SUM] / count
    stats[F_ERR_MEAN] = err
    stats[F_ERR_SUM] = 0.0
    worst = stats[F_ERR_MAX]
    stats[F_ERR_MAX] = 0.0
    unconverged = err > params.pc_tolerance or worst > params.pc_max_error
    go = it < params.pc_min_iter or (unconverged and it < params.pc_max_iter)
    if not go:
        adapt_dt_to_iterations(params, it, stats)
    if go and not diverged(status):
        status[S_PC_COND] = 1
    else:
        status[S_PC_COND] = 0


class PCISPHPressure:
    """Runs the PCISPH pressure iterations of one substep (launched by :class:`SolverSPH`)."""

    def __init__(self, solver):
        self.solver = solver
        n = max(solver.model.particle_count, 1)
        device = solver.model.device
        self.x_pred = wp.zeros(n, dtype=wp.vec3, device=device)
        self.accel_p = wp.zeros(n, dtype=wp.vec3, device=device)

    def solve(self, view, body_q):
        """Iterate the pressures of ``view`` (a :class:`~sphere_newton.sph.reorder.ParticleView`); returns the
        pressure acceleration."""
        s = self.solver
        model = s.model
        n = model.particle_count
        x, v, pressure = view.x, view.v, view.pressure
        mass, flags, world, rest_density = view.mass, view.flags, view.tag, view.rest_density  # world: the grid tag
        wp.launch(pcisph_begin, dim=n, inputs=[s.status, pressure, self.accel_p], device=model.device)

        def iteration():
            wp.launch(pcisph_predict, dim=n, inputs=[s.stats, x, v, s.accel, self.accel_p, self.x_pred],
                      device=model.device)
            wp.launch(
                pcisph_correct_pressure, dim=n,
                inputs=[s.params, s.colliders, body_q, s._body_qd, s.neighbors.grid_id, s.neighbors.cells,
                        s.neighbors.order, x,
                        self.x_pred, mass, flags, world, rest_density,
                        s.wall_grad, s.stats, pressure],
                device=model.device,
            )
            wp.launch(
                pcisph_pressure_accel, dim=n,
                inputs=[s.params, s.neighbors.order, s.neighbor_list, s.neighbor_count,
                        x, mass, flags, world, rest_density, pressure, s.wall_grad,
                        s.wall_support, model.gravity, self.accel_p],
                device=model.device,
            )
            launch_fold(s.stats)
            wp.launch(pcisph_check, dim=1, inputs=[s.params, s.status, s.stats], device=model.device)

        wp.capture_while(s.status_pc_cond, iteration)
        return self.accel_p

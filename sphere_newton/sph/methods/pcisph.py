# SPDX-License-Identifier: Apache-2.0
"""PCISPH: predictive-corrective incompressible SPH (Solenthaler and Pajarola 2009).

Per substep, with the non-pressure acceleration ``a_np`` fixed, iterate:

1. predict ``x*_i = x_i + dt (v_i + dt (a_np + a_p))``;
2. predicted density ``rho*_i`` at x* (fluid neighbours plus the wall integral);
3. ``p_i <- max(p_i + delta_i (rho*_i - rho0), 0)`` with
   ``delta_i = 1 / (dt^2 (2 m_i^2 sum_lattice |grad W|^2 / rho0^2 + grad gamma_i . (I - T_i)^-1 grad gamma_i))``:
   the lattice term of Solenthaler and Pajarola plus the wall's own response (without it the iteration
   overshoots at walls), with mirroring walls amplified by ``(I - T_i)^-1`` (:func:`wall_response`);
4. ``a_p = -sum_j m_j (p_i + p_j) / rho0^2 grad W_ij`` plus the wall terms (``params.wall_pressure_accel``),

until the mean compression ``max(rho* - rho0, 0) / rho0`` is below ``pcisph_tolerance`` and the largest is
below ``pcisph_max_error`` (at least ``pcisph_min_iterations``, at most ``pcisph_max_iterations``). The
mean alone lets a few particles (a jet's tip pressed against a wall) compress by tens of percent while the
mean is met. The loop runs on the device (``wp.capture_while``), so a captured step needs no host
synchronisation.

With mirroring walls the mirror is weighted by the pressure the particle carries (``params.pressure_weight``,
as the hydrostatic term is), and ``delta_i`` includes the mirror's share of the particle's own push. Without
both, a settled 250-particle column diverged: the top of the column closed in on its centre while the
iteration, which starts every substep from zero pressure, ended with the pressures there clamped at zero
(density 1.3 x rest at substep 530 with the share alone, 623 with the weight alone). The likely reason is
that unweighted, the particles of the free surface beside a wall are pushed by their neighbours' mirrored
pressure while their own is still zero. Weighted, the mirror acts fully on every particle deeper than one
support radius; the other methods take it unweighted.
"""

from __future__ import annotations

from dataclasses import dataclass

import warp as wp

from ..boundary import Colliders, sample_colliders
from ..diagnostics import F_DT, F_ERR_MAX, F_ERR_MEAN, F_ERR_SUM, S_ITER, S_ITER_TOTAL, launch_fold, stripe_add, \
    stripe_max
from ..neighbors import TRAVERSAL_CELLS, CellGrid, cell_coords, cell_row, grid_point
from ..params import FluidParams, pressure_weight, wall_pressure_accel
from ..particles import FluidParticles, NeighborList, WallTerms, fluid_at
from ..smoothing import kernel_grad, kernel_w, lattice_sums
from .base import IterativeOptions, PressureMethod, begin_iterations, check_iterations, stop_rule


@dataclass(frozen=True)
class PCISPHOptions(IterativeOptions):
    """PCISPH's stopping rule (``SPHConfig.pcisph_*``)."""

    min_iterations: int = 3


@wp.func
def wall_response(params: FluidParams, grad: wp.vec3, tangent: wp.mat33) -> float:
    """How the wall terms' density answers the particle's own pressure: ``|grad gamma|^2``, or with mirroring
    walls ``grad gamma . (I - T)^-1 grad gamma``.

    The fluid's kernel gradients sum to about ``-rho0 grad gamma`` beside a wall, so the mirror's share of the
    particle's own pressure (``params.wall_pressure_accel``) pushes along ``T (I - T)^-1 grad gamma`` on top of
    the wall's ``grad gamma``: beside an edge, where one wall's tangent is the other's normal, that is up to a
    fifth more push than ``|grad gamma|^2`` predicts, and an iteration that ignores it overshoots there."""
    if params.wall_mirror == 0 or wp.trace(tangent) <= 0.0:
        return wp.dot(grad, grad)
    return wp.dot(grad, wp.inverse(wp.identity(n=3, dtype=float) - tangent) * grad)


@wp.kernel
def pcisph_begin(fp: FluidParticles, accel_p: wp.array[wp.vec3]):
    i = wp.tid()
    fp.pressure[i] = 0.0
    accel_p[i] = wp.vec3(0.0)


@wp.kernel
def pcisph_predict(
    stats: wp.array[wp.float32],
    fp: FluidParticles,
    accel: wp.array[wp.vec3],
    accel_p: wp.array[wp.vec3],
    x_pred: wp.array[wp.vec3],
):
    i = wp.tid()
    dt = stats[F_DT]
    x_pred[i] = fp.x[i] + dt * (fp.v[i] + dt * (accel[i] + accel_p[i]))


@wp.kernel
def pcisph_correct_pressure(
    params: FluidParams,
    lattice_grad2: float,
    colliders: Colliders,
    body_q: wp.array[wp.transform],
    body_qd: wp.array[wp.spatial_vector],
    grid: wp.uint64,
    cells: CellGrid,
    order: wp.array[wp.int32],
    fp: FluidParticles,
    x_pred: wp.array[wp.vec3],
    walls: WallTerms,
    stats: wp.array[wp.float32],
):
    tid = wp.tid()
    i = order[tid]
    if not fluid_at(fp, i):
        return
    xi = x_pred[i]
    w = fp.world[i]
    rho = fp.mass[i] * kernel_w(0.0, params.h, params.kernel)
    h2 = params.h * params.h
    # candidates around the particle's position at the start of the substep, distances between predictions
    if params.traversal == TRAVERSAL_CELLS:
        c = cell_coords(cells, grid_point(params, fp.x[i], w))
        for row in range(9):
            span = cell_row(cells, c, row)
            for k in range(span[0], span[1]):
                j = cells.ids[k]
                xij = xi - x_pred[j]
                r2 = wp.dot(xij, xij)
                if r2 >= h2:
                    continue
                if fp.world[j] != w or j == i:
                    continue
                rho += fp.mass[j] * kernel_w(wp.sqrt(r2), params.h, params.kernel)
    else:
        query = wp.hash_grid_query(grid, grid_point(params, fp.x[i], w), params.h)
        j = int(0)
        while wp.hash_grid_query_next(query, j):
            xij = xi - x_pred[j]
            r2 = wp.dot(xij, xij)
            if r2 >= h2:
                continue
            if fp.world[j] != w or j == i:
                continue
            rho += fp.mass[j] * kernel_w(wp.sqrt(r2), params.h, params.kernel)
    rho0 = fp.rest_density[i]
    if params.wall_density != 0:
        gamma, grad, d_min, n_min, sup, tan, k_min, flux = sample_colliders(colliders, body_q, body_qd, xi, w,
                                                                            params.h, wp.vec3(0.0))
        rho += rho0 * gamma
    dt = stats[F_DT]
    m = fp.mass[i]
    # density response to the particle's own pressure: the fluid (lattice) part and the wall's
    gw = walls.grad[i]
    response = dt * dt * (2.0 * m * m * lattice_grad2 / (rho0 * rho0) + wall_response(params, gw, walls.tangent[i]))
    delta = 1.0 / response
    fp.pressure[i] = wp.max(fp.pressure[i] + delta * (rho - rho0), 0.0)
    err = wp.max(rho - rho0, 0.0) / rho0
    stripe_add(stats, F_ERR_SUM, tid, err)
    stripe_max(stats, F_ERR_MAX, tid, err)


@wp.kernel
def pcisph_pressure_accel(
    params: FluidParams,
    fp: FluidParticles,
    nb: NeighborList,
    walls: WallTerms,
    gravity: wp.array[wp.vec3],
    accel_p: wp.array[wp.vec3],
):
    tid = wp.tid()
    i = nb.order[tid]
    if not fluid_at(fp, i):
        accel_p[i] = wp.vec3(0.0)
        return
    xi = fp.x[i]
    rho0 = fp.rest_density[i]
    pr_i = fp.pressure[i] / (rho0 * rho0)
    a = wp.vec3(0.0)
    variation = wp.vec3(0.0)
    n = nb.count.shape[0]
    for k in range(nb.count[i]):
        j = nb.ids[k * n + i]
        xij = xi - fp.x[j]
        rho0_j = fp.rest_density[j]
        pr_j = fp.pressure[j] / (rho0_j * rho0_j)
        grad = kernel_grad(xij, params.h, params.kernel)
        a -= fp.mass[j] * (pr_i + pr_j) * grad
        variation += fp.mass[j] * (pr_j - pr_i) * grad
    a -= pr_i * rho0 * walls.grad[i]  # the exact gradient of the wall's density term (boundary.py)
    # the mirror weighted by the pressure the particle carries, as the hydrostatic term is (PCISPH above)
    g = gravity[wp.max(fp.world[i], 0)]
    weight = pressure_weight(fp.pressure[i], rho0, g, params.h)
    a += wall_pressure_accel(params, fp.pressure[i], rho0, rho0, walls.support[i], walls.tangent[i], g,
                             weight * variation)
    accel_p[i] = a


class PCISPH(PressureMethod):
    """Predictive-corrective incompressible SPH: pressures iterated on predicted positions."""

    name = "pcisph"
    Options = PCISPHOptions
    description = "predictive-corrective incompressible, iterated on predicted positions"
    validation_overrides = {"dt_max": 2.0e-3, "pcisph_tolerance": 5.0e-4}
    style = ("tab:orange", "s", "--")
    profile_kernels = ("nonpressure_forces", "pcisph_predict", "pcisph_correct_pressure", "pcisph_pressure_accel")

    def __init__(self, solver, options: PCISPHOptions):
        super().__init__(solver, options)
        n = max(solver.model.particle_count, 1)
        device = solver.model.device
        self.x_pred = wp.zeros(n, dtype=wp.vec3, device=device)
        self.accel_p = wp.zeros(n, dtype=wp.vec3, device=device)
        _, self.lattice_grad2 = lattice_sums(solver.spacing, solver.support_radius, solver.config.kernel)
        o = options
        self.rule = stop_rule(o.tolerance, o.max_error, o.min_iterations, o.max_iterations)

    def solve(self, view, body_q):
        """Iterate the pressures of ``view``; returns the pressure acceleration."""
        s = self.solver
        device = s.model.device
        n = s.model.particle_count
        fp = view.fluid()
        wp.launch(pcisph_begin, dim=n, inputs=[fp, self.accel_p], device=device)
        wp.launch(begin_iterations, dim=1, inputs=[S_ITER, s.status], device=device)

        def iteration():
            wp.launch(pcisph_predict, dim=n, inputs=[s.stats, fp, s.accel, self.accel_p, self.x_pred], device=device)
            wp.launch(
                pcisph_correct_pressure, dim=n,
                inputs=[s.params, self.lattice_grad2, s.colliders, body_q, s.body_qd, s.neighbors.grid_id,
                        s.neighbors.cells, s.neighbors.order, fp, self.x_pred, s.walls, s.stats],
                device=device,
            )
            wp.launch(pcisph_pressure_accel, dim=n,
                      inputs=[s.params, fp, s.neighbor_list, s.walls, s.model.gravity, self.accel_p], device=device)
            launch_fold(s.stats)
            wp.launch(check_iterations, dim=1,
                      inputs=[s.params, self.rule, S_ITER, S_ITER_TOTAL, F_ERR_MEAN, 1, s.status, s.stats],
                      device=device)

        wp.capture_while(s.status_pc_cond, iteration)
        return self.accel_p, None


METHOD = PCISPH

# SPDX-License-Identifier: Apache-2.0
"""DFSPH: divergence-free SPH (Bender and Koschier 2015, 2017).

Two velocity solvers share one per-particle factor. For a pressure-like unknown ``k_i`` (= p_i / rho_i^2) the
velocity correction is ``dv_i = -dt (sum_j m_j (k_i + k_j) grad W_ij + k_i rho0 grad gamma_i)`` (the wall
is the continuum of boundary.py, acting with the particle's own ``k_i``), and the density rate is
``Drho_i/Dt = sum_j m_j (v_i - v_j) . grad W_ij + rho0 sum_k grad gamma_ik . (v_i - v_k)`` (``v_k``: the
velocity of wall k at x_i, zero for static walls). One particle's ``k_i`` changes
its own rate by ``-dt k_i D_i`` with

    D_i = |sum_j m_j grad W_ij + rho0 grad gamma_i|^2 + sum_j m_i m_j |grad W_ij|^2,

so a Jacobi step sets ``k_i += e_i / (dt^2 D_i)`` for a density error ``e_i`` (density solver) and
``k_i += e_i / (dt D_i)`` for a rate error (divergence solver). ``k`` is kept non-negative (no tension), so
an iteration can also take back pressure a warm start gave too much of.

Per substep (the loop order of SPlisHSPlasH): neighbours and densities; the **divergence solver** makes the
current velocities divergence-free (``Drho/Dt -> 0`` where the fluid is at rest density or above); the
non-pressure forces give ``v* = v + dt a``; the **density solver** corrects ``v*`` until the predicted
density ``rho + dt Drho/Dt`` is at rest; then ``x += dt v*``. Both start from the previous substep's ``k``
(warm start) and iterate on the device (``wp.capture_while``): the density solver until the mean compression
is below ``dfsph_tolerance`` and the largest below ``dfsph_max_error``, the divergence solver until the mean
of ``dt max(Drho/Dt, 0) / rho0`` is below ``dfsph_divergence_tolerance``, each within its iteration bounds.
"""

from __future__ import annotations

import warp as wp

from .diagnostics import (
    F_COUNT,
    F_DIV_ERR,
    F_DT,
    F_DT_ITER,
    F_ERR_MAX,
    F_ERR_MEAN,
    F_ERR_SUM,
    S_DIV_ITER,
    S_DIV_ITER_TOTAL,
    S_ITER,
    S_ITER_TOTAL,
    S_PC_COND,
    diverged,
    launch_fold,
    stripe_add,
    stripe_max,
)
from .kernels import kernel_grad
from .params import FluidParams, is_fluid

DENSITY_SOLVE = wp.constant(0)
DIVERGENCE_SOLVE = wp.constant(1)


@wp.func
def dfsph_factor(grad_sum: wp.vec3, grad2_sum: float, wall_grad: wp.vec3, rho0: float) -> float:
    """``1 / D_i`` from ``sum_j m_j grad W_ij``, ``sum_j m_i m_j |grad W_ij|^2`` and the wall gradient."""
    g = grad_sum + rho0 * wall_grad
    d = wp.dot(g, g) + grad2_sum
    if d > 1.0e-12:
        return 1.0 / d
    return 0.0


@wp.kernel
def dfsph_begin(
    warm_start: float,
    mode: int,
    flags: wp.array[wp.int32],
    rest_density: wp.array[float],
    status: wp.array[wp.int32],
    kappa_sum: wp.array[float],
    kappa: wp.array[float],
):
    """Start a solve: ``k`` from the previous substep, times ``warm_start`` (0 = cold start)."""
    i = wp.tid()
    k = float(0.0)
    if is_fluid(flags, rest_density, i):
        k = warm_start * kappa_sum[i]
    kappa[i] = k
    kappa_sum[i] = k
    if i == 0:
        if mode == DENSITY_SOLVE:
            status[S_ITER] = 0
        else:
            status[S_DIV_ITER] = 0
        status[S_PC_COND] = 1
        if diverged(status):
            status[S_PC_COND] = 0


@wp.kernel
def dfsph_apply(
    params: FluidParams,
    order: wp.array[wp.int32],
    neighbors: wp.array[wp.int32],
    neighbor_count: wp.array[wp.int32],
    x: wp.array[wp.vec3],
    mass: wp.array[float],
    flags: wp.array[wp.int32],
    world: wp.array[wp.int32],
    rest_density: wp.array[float],
    wall_grad: wp.array[wp.vec3],
    kappa: wp.array[float],
    stats: wp.array[wp.float32],
    v: wp.array[wp.vec3],
):
    """``v_i -= dt (sum_j m_j (k_i + k_j) grad W_ij + k_i rho0 grad gamma_i)`` for the increments ``k``."""
    tid = wp.tid()
    i = order[tid]
    if not is_fluid(flags, rest_density, i):
        return
    xi = x[i]
    ki = kappa[i]
    dv = ki * rest_density[i] * wall_grad[i]
    n = neighbor_count.shape[0]
    for k in range(neighbor_count[i]):
        j = neighbors[k * n + i]
        xij = xi - x[j]
        dv += mass[j] * (ki + kappa[j]) * kernel_grad(xij, params.h, params.kernel)
    v[i] = v[i] - stats[F_DT] * dv


@wp.kernel
def dfsph_error(
    params: FluidParams,
    mode: int,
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
    wall_grad: wp.array[wp.vec3],
    wall_flux: wp.array[float],
    factor: wp.array[float],
    stats: wp.array[wp.float32],
    kappa_sum: wp.array[float],
    kappa: wp.array[float],
):
    """The density (or rate) error of each particle under the current velocities (relative to the walls'),
    and its ``k`` increment."""
    tid = wp.tid()
    i = order[tid]
    if not is_fluid(flags, rest_density, i):
        kappa[i] = 0.0
        return
    xi = x[i]
    vi = v[i]
    rho0 = rest_density[i]
    rate = rho0 * (wp.dot(wall_grad[i], vi) - wall_flux[i])
    n = neighbor_count.shape[0]
    for k in range(neighbor_count[i]):
        j = neighbors[k * n + i]
        xij = xi - x[j]
        rate += mass[j] * wp.dot(vi - v[j], kernel_grad(xij, params.h, params.kernel))
    dt = stats[F_DT]
    rho = density[i]
    old = kappa_sum[i]
    new = float(0.0)
    err = float(0.0)
    if mode == DENSITY_SOLVE:
        e = rho - rho0 + dt * rate
        new = old + wp.max(e, 0.0) * factor[i] / (dt * dt)
        err = wp.max(e, 0.0) / rho0
    else:
        e = rate
        if rho < rho0:
            e = wp.min(e, 0.0)  # below rest density (a free surface) the fluid may compress freely
        new = old + wp.max(e, 0.0) * factor[i] / dt
        err = dt * wp.max(e, 0.0) / rho0
    kappa[i] = new - old
    kappa_sum[i] = new
    stripe_add(stats, F_ERR_SUM, tid, err)
    stripe_max(stats, F_ERR_MAX, tid, err)


@wp.kernel
def dfsph_check(params: FluidParams, mode: int, status: wp.array[wp.int32], stats: wp.array[wp.float32]):
    count = wp.max(stats[F_COUNT], 1.0)
    err = stats[F_ERR_SUM] / count
    worst = stats[F_ERR_MAX]
    stats[F_ERR_SUM] = 0.0
    stats[F_ERR_MAX] = 0.0
    it = int(0)
    go = False
    if mode == DENSITY_SOLVE:
        it = status[S_ITER] + 1
        status[S_ITER] = it
        wp.atomic_add(status, S_ITER_TOTAL, 1)
        stats[F_ERR_MEAN] = err
        unconverged = err > params.df_tolerance or worst > params.df_max_error
        go = it < params.df_min_iter or (unconverged and it < params.df_max_iter)
        if not go:
            adapt_dt_to_iterations(params, it, stats)
    else:
        it = status[S_DIV_ITER] + 1
        status[S_DIV_ITER] = it
        wp.atomic_add(status, S_DIV_ITER_TOTAL, 1)
        stats[F_DIV_ERR] = err
        go = it < params.df_div_min_iter or (err > params.df_div_tolerance and it < params.df_div_max_iter)
    if go and not diverged(status):
        status[S_PC_COND] = 1
    else:
        status[S_PC_COND] = 0


@wp.func
def adapt_dt_to_iterations(params: FluidParams, iterations: int, stats: wp.array[wp.float32]):
    """Iteration-count step control (PCISPH and DFSPH): over ``iteration_target`` iterations the next substep
    shrinks (by ``sqrt(target / iterations)``, at most to half); under half the target, or always when the
    target is 0, the cap grows by 10% per substep up to ``dt_max``. The cap starts at the WCSPH step
    (``SolverSPH``), so a fluid starting from rest builds its pressure over many small steps first."""
    target = params.iteration_target
    dt = stats[F_DT]
    cap = stats[F_DT_ITER]
    if target > 0 and iterations > target:
        cap = dt * wp.max(0.5, wp.sqrt(float(target) / float(iterations)))
    elif target <= 0 or 2 * iterations < target:
        cap = wp.min(wp.max(cap, dt) * 1.1, params.dt_max)
    stats[F_DT_ITER] = cap


class DFSPHSolver:
    """Runs DFSPH's divergence and density solves of one substep (launched by :class:`SolverSPH`)."""

    def __init__(self, solver):
        self.solver = solver
        n = max(solver.model.particle_count, 1)
        device = solver.model.device
        self.kappa = wp.zeros(n, dtype=float, device=device)
        self.kappa_density = wp.zeros(n, dtype=float, device=device)
        self.kappa_divergence = wp.zeros(n, dtype=float, device=device)

    def _solve(self, mode: int, kappa_sum: wp.array, v: wp.array, view) -> None:
        s = self.solver
        model = s.model
        n = model.particle_count
        cfg = s.config
        warm = 0.5 if cfg.dfsph_warm_start else 0.0
        x, density = view.x, view.density
        flags, world, mass, rest_density = view.flags, view.tag, view.mass, view.rest_density  # world: the grid tag
        wp.launch(dfsph_begin, dim=n, inputs=[warm, mode, flags, rest_density, s.status, kappa_sum, self.kappa],
                  device=model.device)
        apply_inputs = [s.params, s.neighbors.order, s.neighbor_list, s.neighbor_count,
                        x, mass, flags, world, rest_density, s.wall_grad, self.kappa, s.stats, v]
        if warm > 0.0:
            wp.launch(dfsph_apply, dim=n, inputs=apply_inputs, device=model.device)

        def iteration():
            wp.launch(
                dfsph_error, dim=n,
                inputs=[s.params, mode, s.neighbors.order, s.neighbor_list, s.neighbor_count,
                        x, v, mass, flags, world, rest_density, density, s.wall_grad, s.wall_flux,
                        s.dfsph_factor, s.stats, kappa_sum, self.kappa],
                device=model.device,
            )
            wp.launch(dfsph_apply, dim=n, inputs=apply_inputs, device=model.device)
            launch_fold(s.stats)
            wp.launch(dfsph_check, dim=1, inputs=[s.params, mode, s.status, s.stats], device=model.device)

        wp.capture_while(s.status_pc_cond, iteration)

    def correct_divergence(self, view) -> None:
        """Make ``view.v`` divergence-free where the fluid is at rest density (in place)."""
        self._solve(DIVERGENCE_SOLVE, view.kappa_divergence, view.v, view)

    def correct_density(self, view, v_pred: wp.array) -> None:
        """Correct the predicted velocities ``v_pred`` so the predicted density is at rest (in place)."""
        self._solve(DENSITY_SOLVE, view.kappa_density, v_pred, view)

    def pressure(self, view) -> None:
        """The pressure of the density solve, ``p_i = k_i rho_i^2`` [Pa], into ``view.pressure``."""
        s = self.solver
        wp.launch(dfsph_pressure, dim=s.model.particle_count,
                  inputs=[view.flags, view.rest_density, view.kappa_density, view.density, view.pressure],
                  device=s.model.device)


@wp.kernel
def dfsph_pressure(
    flags: wp.array[wp.int32],
    rest_density: wp.array[float],
    kappa_sum: wp.array[float],
    density: wp.array[float],
    out: wp.array[float],
):
    i = wp.tid()
    if is_fluid(flags, rest_density, i):
        rho = density[i]
        out[i] = kappa_sum[i] * rho * rho


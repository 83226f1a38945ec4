# SPDX-License-Identifier: Apache-2.0
"""The adaptive time step: the CFL bound, the force criterion and the split of a step into substeps, decided
on the device so that a whole step can be captured."""

from __future__ import annotations

import warp as wp

from .diagnostics import (
    F_AMAX,
    F_COUNT,
    F_DT,
    F_DT_CFL,
    F_DT_ITER,
    F_ERR_SUM_DENSITY,
    F_REMAINING,
    F_RHO_MAX,
    F_TIME,
    F_VMAX,
    F_VMAX_LAST,
    S_COND,
    S_DENSITY_MEAN,
    S_DIV_ITER_TOTAL,
    S_DT,
    S_ITER_TOTAL,
    S_NEEDED,
    S_STEP_SUBSTEPS,
    S_SUBSTEP,
    diverged,
    flag_divergence,
    fold_max,
    stripe_max,
)
from .params import FluidParams
from .particles import is_fluid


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
    """Pick the substep: CFL ``lambda l / (c0 + v_max)`` (an explicit equation of state) or ``lambda l / v_max``
    (an iterative method), the force criterion ``0.25 sqrt(l / a_max)``, ``dt_max``, and for iterative methods
    the iteration-count cap; then split what is left of the step evenly (or, for an unrolled step, into the
    ``fixed_left`` substeps still to come)."""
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
    if params.sound_cfl != 0:
        dt = wp.min(dt, params.cfl * ell / (params.c0 + vmax))
    else:
        if vmax > 0.0:
            dt = wp.min(dt, params.cfl * ell / vmax)
    if params.iteration_cap != 0:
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

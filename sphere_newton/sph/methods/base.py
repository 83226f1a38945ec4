# SPDX-License-Identifier: Apache-2.0
"""The interface of a pressure method (:class:`PressureMethod`) and what iterative methods share."""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, fields
from typing import ClassVar

import numpy as np
import warp as wp

from ..checks import check_int, check_range
from ..diagnostics import F_COUNT, F_DT, F_DT_ITER, F_ERR_MAX, F_ERR_SUM, S_PC_COND, diverged
from ..params import FluidParams
from ..particles import FluidParticles, NeighborList, WallTerms, fluid_at
from ..smoothing import kernel_grad


@dataclass(frozen=True)
class MethodOptions:
    """A method's options; each field ``f`` appears as ``SPHConfig.<method>_<f>``."""

    def validate(self, prefix: str) -> None:
        """Raise ``ValueError`` naming ``<prefix>_<field>`` for a bad value."""


@dataclass(frozen=True)
class IterativeOptions(MethodOptions):
    """Stopping rule of an iterative pressure solve: the mean predicted compression below ``tolerance``, the
    largest below ``max_error``, within ``[min_iterations, max_iterations]`` iterations."""

    tolerance: float = 1.0e-3
    max_error: float = 0.01
    min_iterations: int = 2
    max_iterations: int = 100

    def validate(self, prefix: str) -> None:
        check_range(f"{prefix}_tolerance", self.tolerance, 0.0, 0.1, lo_open=True)
        check_range(f"{prefix}_max_error", self.max_error, self.tolerance, 1.0)
        check_int(f"{prefix}_min_iterations", self.min_iterations, 1, 1000)
        check_int(f"{prefix}_max_iterations", self.max_iterations, self.min_iterations, 10000)


@wp.struct
class StopRule:
    """An iterative solve's stopping rule as kernels see it."""

    tolerance: float
    max_error: float
    min_iter: int
    max_iter: int


def stop_rule(tolerance: float, max_error: float, min_iter: int, max_iter: int) -> StopRule:
    r = StopRule()
    r.tolerance = tolerance
    r.max_error = max_error
    r.min_iter = min_iter
    r.max_iter = max_iter
    return r


@wp.func
def adapt_dt_to_iterations(params: FluidParams, iterations: int, stats: wp.array[wp.float32]):
    """Iteration-count step control of iterative methods: over ``iteration_target`` iterations the next
    substep shrinks (by ``sqrt(target / iterations)``, at most to half); under half the target, or always when
    the target is 0, the cap grows by 10% per substep up to ``dt_max``. The cap starts at the WCSPH step
    (``SolverSPH``), so a fluid starting from rest builds its pressure over many small steps first."""
    target = params.iteration_target
    dt = stats[F_DT]
    cap = stats[F_DT_ITER]
    if target > 0 and iterations > target:
        cap = dt * wp.max(0.5, wp.sqrt(float(target) / float(iterations)))
    elif target <= 0 or 2 * iterations < target:
        cap = wp.min(wp.max(cap, dt) * 1.1, params.dt_max)
    stats[F_DT_ITER] = cap


@wp.kernel
def begin_iterations(iter_slot: int, status: wp.array[wp.int32]):
    """Start an iterative solve: zero its iteration counter and open the loop (unless diverged)."""
    status[iter_slot] = 0
    status[S_PC_COND] = 1
    if diverged(status):
        status[S_PC_COND] = 0


@wp.kernel
def check_iterations(
    params: FluidParams,
    rule: StopRule,
    iter_slot: int,
    total_slot: int,
    error_slot: int,
    adapt: int,
    status: wp.array[wp.int32],
    stats: wp.array[wp.float32],
):
    """After an iteration: count it, publish the mean error (``stats[error_slot]``), reset the reductions and
    decide whether to go on; a finished solve with ``adapt`` adjusts the iteration-count step cap."""
    it = status[iter_slot] + 1
    status[iter_slot] = it
    wp.atomic_add(status, total_slot, 1)
    count = wp.max(stats[F_COUNT], 1.0)
    err = stats[F_ERR_SUM] / count
    stats[error_slot] = err
    stats[F_ERR_SUM] = 0.0
    worst = stats[F_ERR_MAX]
    stats[F_ERR_MAX] = 0.0
    unconverged = err > rule.tolerance or worst > rule.max_error
    go = it < rule.min_iter or (unconverged and it < rule.max_iter)
    if not go and adapt != 0:
        adapt_dt_to_iterations(params, it, stats)
    if go and not diverged(status):
        status[S_PC_COND] = 1
    else:
        status[S_PC_COND] = 0


@wp.func
def density_rate(params: FluidParams, fp: FluidParticles, nb: NeighborList, walls: WallTerms, v: wp.array[wp.vec3],
                 i: int) -> float:
    """``Drho_i/Dt = sum_j m_j (v_i - v_j) . grad W_ij + rho0 (grad gamma_i . v_i - flux_i)`` under the
    velocities ``v`` (relative to the walls', moving ones through their flux)."""
    xi = fp.x[i]
    vi = v[i]
    rate = fp.rest_density[i] * (wp.dot(walls.grad[i], vi) - walls.flux[i])
    n = nb.count.shape[0]
    for k in range(nb.count[i]):
        j = nb.ids[k * n + i]
        rate += fp.mass[j] * wp.dot(vi - v[j], kernel_grad(xi - fp.x[j], params.h, params.kernel))
    return rate


@wp.kernel
def pressure_response(
    params: FluidParams, fp: FluidParticles, nb: NeighborList, walls: WallTerms, factor: wp.array[float]
):
    """``1 / D_i`` with ``D_i = |sum_j m_j grad W_ij + rho0 grad gamma_i|^2 + sum_j m_i m_j |grad W_ij|^2``: how
    particle i's density rate answers its own pressure-like unknown (DFSPH's factor; IISPH's diagonal is
    ``-dt^2 D_i / rho_i^2``). 0 where ``D_i`` vanishes (an isolated particle)."""
    tid = wp.tid()
    i = nb.order[tid]
    if not fluid_at(fp, i):
        return
    xi = fp.x[i]
    mi = fp.mass[i]
    grad_sum = wp.vec3(0.0)
    grad2_sum = float(0.0)
    n = nb.count.shape[0]
    for k in range(nb.count[i]):
        j = nb.ids[k * n + i]
        mj = fp.mass[j]
        gw = mj * kernel_grad(xi - fp.x[j], params.h, params.kernel)
        grad_sum += gw
        grad2_sum += mi / mj * wp.dot(gw, gw)
    g = grad_sum + fp.rest_density[i] * walls.grad[i]
    d = wp.dot(g, g) + grad2_sum
    if d > 1.0e-12:
        factor[i] = 1.0 / d
    else:
        factor[i] = 0.0


class PressureMethod(ABC):
    """One pressure method of :class:`~sphere_newton.sph.SolverSPH`.

    The solver runs the shared pipeline of a substep -- the CFL step, the neighbour search, the density pass
    (densities, the boundary model's wall terms, the neighbour list) -- and then calls, in this order:

    1. :meth:`prepare` (after the densities: an equation of state, a factor, a velocity solve);
    2. :meth:`forces` (non-pressure accelerations into ``solver.accel``; the shared kernel by default);
    3. :meth:`solve`, returning the pressure acceleration or the corrected velocities;
    4. XSPH (if configured), the coupling hooks' ``before_advance``, :meth:`finish`, the position update and
       the hooks' ``after_advance``.

    Class attributes describe the method to the rest of the package (nothing outside the registry compares a
    method's name).
    """

    name: ClassVar[str]
    Options: ClassVar[type[MethodOptions]] = MethodOptions
    description: ClassVar[str] = ""
    explicit: ClassVar[bool] = False
    """An explicit equation of state: the CFL step includes the speed of sound; otherwise the step is
    limited by the velocity and the iteration-count cap."""
    two_way_rigid: ClassVar[bool] = False
    """It gives the wall reaction two-way rigid coupling needs (:meth:`wall_pressure_factor`)."""
    hydrostatic_tolerance: ClassVar[float] = 0.001
    """The mean density error it holds in the hydrostatic validation."""
    validation_overrides: ClassVar[dict] = {}
    """Config overrides of the hydrostatic validation case (a tighter tolerance, a fixed iteration cap)."""
    style: ClassVar[tuple[str, str, str]] = ("tab:gray", "o", "-")
    """Colour, marker and line style of its rows in plots."""
    profile_kernels: ClassVar[tuple[str, ...]] = ()
    """Its kernels in a performance profile, besides the shared ones."""
    carried_count: ClassVar[int] = 0
    """Per-particle float arrays carried from step to step (warm starts)."""

    def __init__(self, solver, options: MethodOptions):
        self.solver = solver
        self.options = options
        n = max(solver.model.particle_count, 1)
        self.carried: list[wp.array] = [wp.zeros(n, dtype=float, device=solver.model.device)
                                        for _ in range(self.carried_count)]
        self.carried_global: list[wp.array] = []
        """Other arrays the method carries from step to step, not per particle (saved and restored with
        :attr:`carried`, kept by :meth:`reset`)."""

    @classmethod
    def option_fields(cls) -> list:
        return list(fields(cls.Options))

    def prepare(self, view, body_q) -> None:  # noqa: B027 -- optional step
        """After the density pass, before the non-pressure forces."""

    def equation_of_state(self, view) -> None:  # noqa: B027 -- only for methods that have one
        """The pressures from the densities alone, for a method with an equation of state (frame 0 of a
        recording, :meth:`SolverSPH.compute_density`); iterative methods leave them."""

    def forces(self, view, body_q) -> None:
        """Non-pressure accelerations into ``solver.accel`` (gravity, viscosity)."""
        self.solver.nonpressure_forces(view, wall_support=False)

    @abstractmethod
    def solve(self, view, body_q) -> tuple[wp.array | None, wp.array | None]:
        """The pressure solve: returns ``(accel_p, None)`` (positions advance with ``v + dt (a + a_p)``) or
        ``(None, v_new)`` (the corrected velocities)."""

    def finish(self, view, body_q) -> None:  # noqa: B027 -- optional step
        """After the coupling hooks' ``before_advance``, before positions advance (e.g. write the pressure)."""

    def wall_pressure_factor(self, view) -> wp.array:
        """Per-particle ``kappa_i`` such that the wall's pressure acceleration on particle i in this substep was
        ``-kappa_i rho0 grad gamma_i`` (for two-way rigid coupling). A method without :attr:`two_way_rigid`
        (PCISPH: coupled, it diverged in the Float scene, docs/coupling.md) refuses, naming the field."""
        raise ValueError(f"SPHConfig.method {self.name!r} gives no wall reaction for two-way rigid coupling")

    def reset(self, keep: np.ndarray) -> None:
        """Zero the carried state of the particles where ``keep`` is False (host side)."""
        for arr in self.carried:
            a = arr.numpy()
            a[: len(keep)] *= keep
            arr.assign(a)

# SPDX-License-Identifier: Apache-2.0
"""Fluid <-> rigid bodies, two-way: the reaction of the fluid's wall force goes back into ``state.body_f``.

The fluid already feels body-attached shapes as walls (:mod:`sphere_newton.sph.boundary`, through
``state.body_q``). In every fluid substep, just before positions advance, :class:`FluidRigidCoupling` evaluates
the wall acceleration ``a_ik`` the fluid solver gave particle ``i`` from each body shape ``k`` in that substep
and adds the opposite impulse ``-m_i a_ik dt`` (force at the wall point ``x_i - d n``, torque about the body's
COM) to the body:

- WCSPH: the explicit pressure term ``-p_i/rho_i^2 rho0 grad gamma_k`` plus the hydrostatic wall term;
- DFSPH: the wall part of both velocity solves, ``-(k_i^div + k_i^dens) rho0 grad gamma_k`` (each solve's
  ``k_i`` is the sum of the increments it applied, warm start included, all at the substep's positions),
  plus the hydrostatic wall term of the non-pressure forces (with the pressure they read).

The fluid's last-resort wall contact (``advance_position``) adds what it takes out of particles touching a
body (``SolverSPH.wall_impulse``). After the fluid step the summed impulse divided by the step is the body
wrench for the rigid solver's step (Newton's ``SolverMuJoCo``), so over a coupled step the fluid and the
bodies exchange exactly equal and opposite momentum (the bodies react one step later: a lagged, explicit
coupling).
"""

from __future__ import annotations

import numpy as np
import warp as wp

import newton

from ..sph.boundary import Colliders, collider_terms
from ..sph.diagnostics import F_DT, diverged
from ..sph.params import BOUNDARY_PRESSURE, METHOD_DFSPH, FluidParams, is_fluid, wall_support_accel


@wp.kernel
def accumulate_body_reaction(
    params: FluidParams,
    colliders: Colliders,
    body_q: wp.array[wp.transform],
    x: wp.array[wp.vec3],
    mass: wp.array[float],
    flags: wp.array[wp.int32],
    world: wp.array[wp.int32],
    rest_density: wp.array[float],
    density: wp.array[float],
    pressure: wp.array[float],
    kappa_divergence: wp.array[float],
    kappa_density: wp.array[float],
    gravity: wp.array[wp.vec3],
    status: wp.array[wp.int32],
    stats: wp.array[wp.float32],
    impulse: wp.array[wp.spatial_vector],
):
    """Add ``-m_i a_ik dt`` of every body shape ``k`` near fluid particle ``i`` to its body's impulse."""
    i = wp.tid()
    if not is_fluid(flags, rest_density, i) or diverged(status):
        return
    if params.boundary != BOUNDARY_PRESSURE:
        return
    dt = stats[F_DT]
    xi = x[i]
    w = world[i]
    g = gravity[wp.max(w, 0)]
    rho = density[i]
    p = pressure[i]
    rho0 = rest_density[i]
    mi = mass[i]
    kappa = p / (rho * rho)  # the wall's pressure factor (WCSPH: explicit; DFSPH: what both solves applied)
    if params.method == METHOD_DFSPH:
        kappa = kappa_divergence[i] + kappa_density[i]
    for k in range(colliders.count):
        b = colliders.body[k]
        if b < 0:
            continue
        sw = colliders.world[k]
        if sw >= 0 and sw != w:
            continue
        gs, gv, d, n, sup = collider_terms(colliders, k, body_q, xi, params.h, g)
        if gs <= 0.0 and wp.length(sup) == 0.0:
            continue
        a = -kappa * rho0 * gv + wall_support_accel(p, rho, rho0, sup, g, params.h)
        f = -mi * a  # force of particle i on the body
        com = wp.transform_point(body_q[b], colliders.body_com[b])
        arm = (xi - d * n) - com
        wp.atomic_add(impulse, b, wp.spatial_vector(f * dt, wp.cross(arm, f) * dt))


@wp.kernel
def impulse_to_wrench(
    impulse: wp.array[wp.spatial_vector],
    contact_impulse: wp.array[wp.spatial_vector],
    inv_dt: float,
    body_f: wp.array[wp.spatial_vector],
):
    b = wp.tid()
    body_f[b] = body_f[b] + (impulse[b] + contact_impulse[b]) * inv_dt


class FluidRigidCoupling:
    """Two-way coupling of a :class:`~sphere_newton.sph.SolverSPH` with the bodies of the same model.

    Register it on the fluid (``fluid.substep_hooks``) -- :class:`~sphere_newton.coupling.SceneStepper` does --
    then per coupled step call :meth:`begin`, step the fluid, and :meth:`apply` (adds the fluid's wrench to
    ``state.body_f``) before stepping the rigid solver.

    WCSPH and DFSPH with the pressure boundary are supported (PCISPH would need its iterated wall term per
    iteration: it raises).
    """

    def __init__(self, fluid, model: newton.Model | None = None):
        cfg = fluid.config
        if cfg.method not in ("wcsph", "dfsph"):
            raise ValueError(f"SPHConfig.method must be 'wcsph' or 'dfsph' for two-way rigid coupling; got "
                             f"{cfg.method!r}")
        if cfg.boundary != "pressure":
            raise ValueError(f"SPHConfig.boundary must be 'pressure' for two-way rigid coupling; got {cfg.boundary!r}")
        if cfg.neighbor_search != "hashgrid":
            raise ValueError("SPHConfig.neighbor_search must be 'hashgrid' for coupling (particle order is shared)")
        self.fluid = fluid
        self.model = model = model or fluid.model
        if model.body_count == 0:
            raise ValueError("two-way rigid coupling needs a model with bodies")
        self.impulse = wp.zeros(model.body_count, dtype=wp.spatial_vector, device=model.device)
        self.total_impulse = np.zeros(6)  # host sum over all coupled steps (diagnostic), see :meth:`apply`
        self.track_total = False

    def before_advance(self, solver, view, body_q: wp.array) -> None:
        wp.launch(
            accumulate_body_reaction, dim=self.model.particle_count,
            inputs=[solver.params, solver.colliders, body_q, view.x, view.mass, view.flags,
                    view.world, view.rest_density, view.density, view.pressure, view.kappa_divergence,
                    view.kappa_density, self.model.gravity, solver.status,
                    solver.stats, self.impulse],
            device=self.model.device,
        )

    def after_advance(self, solver, view, body_q: wp.array) -> None:
        pass

    def begin(self) -> None:
        """Start a coupled step: zero the impulse accumulators (ours and the fluid's wall contact's)."""
        self.impulse.zero_()
        self.fluid.wall_impulse.zero_()

    def apply(self, state: newton.State, dt: float) -> None:
        """Add the impulse the fluid gave the bodies during the last fluid step of ``dt`` as the wrench
        ``impulse / dt`` to ``state.body_f`` (world frame, torque about the COM)."""
        wp.launch(impulse_to_wrench, dim=self.model.body_count,
                  inputs=[self.impulse, self.fluid.wall_impulse, 1.0 / float(dt), state.body_f],
                  device=self.model.device)
        if self.track_total:
            self.total_impulse += self.impulse.numpy().sum(axis=0) + self.fluid.wall_impulse.numpy().sum(axis=0)

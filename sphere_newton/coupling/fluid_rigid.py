# SPDX-License-Identifier: Apache-2.0
"""Fluid <-> rigid bodies, two-way: the reaction of the fluid's wall force goes back into ``state.body_f``.

The fluid already feels body-attached shapes as walls (:mod:`sphere_newton.sph.boundary`, through
``state.body_q``). In every fluid substep, just before positions advance, :class:`FluidRigidCoupling` evaluates
the wall acceleration ``a_ik`` the fluid solver gave particle ``i`` from each body shape ``k`` in that substep
and adds the opposite impulse ``-m_i a_ik dt`` (force at the wall point ``x_i - d n``, torque about the body's
COM) to the body:

``a_ik = -kappa_i rho0 grad gamma_k`` plus the hydrostatic wall term, with the pressure method's wall factor
``kappa_i`` (``PressureMethod.wall_pressure_factor``; the solver evaluates it, ``SolverSPH.accumulate_wall_reaction``):

- WCSPH: the explicit ``p_i/rho_i^2``;
- DFSPH: the wall part of both velocity solves, ``k_i^div + k_i^dens`` (each solve's ``k_i`` is the sum of
  the increments it applied, warm start included, all at the substep's positions), with the hydrostatic
  wall term of the non-pressure forces (with the pressure they read);
- IISPH: ``p_i/rho_i^2`` of the converged pressures.

The fluid's last-resort wall contact (``advance_position``) adds what it takes out of particles touching a
body (``SolverSPH.wall_contact_impulse``). After the fluid step the summed impulse divided by the step is the body
wrench for the rigid solver's step (Newton's ``SolverMuJoCo``), so over a coupled step the fluid and the
bodies exchange exactly equal and opposite momentum (the bodies react one step later: a lagged, explicit
coupling).
"""

from __future__ import annotations

import numpy as np
import warp as wp

import newton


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

    The fluid's method and boundary model must give a wall reaction (``SolverSPH.supports_two_way_rigid``:
    WCSPH, DFSPH and IISPH with the pressure boundary; PCISPH would need its iterated wall term per iteration).
    """

    def __init__(self, fluid, model: newton.Model | None = None):
        cfg = fluid.config
        if not fluid.supports_two_way_rigid:
            raise ValueError(f"SPHConfig.method {cfg.method!r} with SPHConfig.boundary {cfg.boundary!r} gives no "
                             "wall reaction for two-way rigid coupling")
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
        solver.accumulate_wall_reaction(view, body_q, self.impulse)

    def after_advance(self, solver, view, body_q: wp.array) -> None:
        pass

    def begin(self) -> None:
        """Start a coupled step: zero the impulse accumulators (ours and the fluid's wall contact's)."""
        self.impulse.zero_()
        self.fluid.reset_wall_contact_impulse()

    def apply(self, state: newton.State, dt: float) -> None:
        """Add the impulse the fluid gave the bodies during the last fluid step of ``dt`` as the wrench
        ``impulse / dt`` to ``state.body_f`` (world frame, torque about the COM)."""
        wp.launch(impulse_to_wrench, dim=self.model.body_count,
                  inputs=[self.impulse, self.fluid.wall_contact_impulse, 1.0 / float(dt), state.body_f],
                  device=self.model.device)
        if self.track_total:
            self.total_impulse += self.impulse.numpy().sum(axis=0) + self.fluid.wall_contact_impulse.numpy().sum(axis=0)

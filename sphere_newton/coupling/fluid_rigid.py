# SPDX-License-Identifier: Apache-2.0
"""Fluid <-> rigid bodies, two-way: the fluid's push on the bodies goes into ``state.body_f``.

The fluid already feels body-attached shapes as walls (:mod:`sphere_newton.sph.boundary`, through
``state.body_q``). In every fluid substep, just before positions advance, :class:`FluidRigidCoupling` evaluates
the wall acceleration ``a_ik`` the fluid solver gave particle ``i`` from each body shape ``k`` in that substep
and sums the opposite impulse ``-m_i a_ik dt`` (force at the wall point ``x_i - d n``, torque about the body's
COM), the **reaction** ``R``:

``a_ik = -kappa_i rho0 grad gamma_k`` plus the hydrostatic wall term, with the pressure method's wall factor
``kappa_i`` (``PressureMethod.wall_pressure_factor``; the solver evaluates it, ``SolverSPH.accumulate_wall_reaction``):

- WCSPH: the explicit ``p_i/rho_i^2``;
- DFSPH: the wall part of both velocity solves, ``k_i^div + k_i^dens`` (each solve's ``k_i`` is the sum of
  the increments it applied, warm start included, all at the substep's positions), with the hydrostatic
  wall term of the non-pressure forces (with the pressure they read);
- IISPH: ``p_i/rho_i^2`` of the converged pressures.

With ``body_force="reaction"`` the bodies get ``R``: over a coupled step the fluid and the bodies exchange exactly
equal and opposite momentum, but how much of the fluid's pressure ``R`` passes on depends on how far the particle
layer next to a face sits from it (a floating box rode 2-35% too deep, docs/validation.md, Buoyancy). With
``body_force="surface"`` (the default) the coupling also integrates the fluid's pressure over each body's surface,
``S`` (:mod:`sphere_newton.sph.body_surface`), and the body gets ``R + s C0`` (below): the correction ``C = S -
R`` is the wall force's discretisation error, which the fluid does not take back, so it is kept **passive** by an energy
tank per body (as in haptics' passivity control): the work ``W = C0 . v dt`` it would do on the body over
the coming step (``v`` the body's twist now) is paid from what it has taken out before (``s = 1`` while ``W <= 0``,
the tank filled by ``-W``; ``s = min(1, tank / W)`` otherwise). So the correction never adds energy to the scene
(a box dropped on water gained 1.2% with it unchecked); at rest it applies in full. ``C0`` is the correction
without its part that follows the body's twist: ``R`` damps a moving body far more than ``S`` does (the particle
layer at a face lags it), so ``C`` grows with the speed away from the water (``C = C0 + k v``, ``k`` 1.1-2.2
times the weight per m/s, docs/validation.md, Buoyancy), and that part, undoing the fluid's damping, would drain
the tank on every stroke until a box that sank too deep could not rise. ``k`` is found per body and component by
an exponentially weighted regression of ``C`` on ``v`` over ``speed_window`` seconds (only where positive, and
never so far that ``C0`` takes the other sign than ``C``: unbounded, a body struck by a blob got a braking
correction that broke the momentum balance by 32% of what was exchanged).
The fluid keeps ``-R``: the momentum it gives a body differs from the body's gain by the applied correction
(docs/coupling.md).

The fluid's last-resort wall contact (``advance_position``) adds what it takes out of particles touching a
body (``SolverSPH.wall_contact_impulse``). After the fluid step the summed impulse divided by the step is the body
wrench for the rigid solver's step (Newton's ``SolverMuJoCo``; the bodies react one step later: a lagged,
explicit coupling).
"""

from __future__ import annotations

import math

import numpy as np
import warp as wp

import newton

SPEED_VARIANCE_FLOOR = wp.constant(1.0e-8)
"""Added to the twist's variance in the regression [(m/s)^2, (rad/s)^2]: a body at rest has no speed to follow."""


@wp.kernel
def impulse_to_wrench(
    impulse: wp.array[wp.spatial_vector],
    contact_impulse: wp.array[wp.spatial_vector],
    inv_dt: float,
    applied: wp.array[wp.spatial_vector],
    body_f: wp.array[wp.spatial_vector],
):
    b = wp.tid()
    applied[b] = impulse[b] + contact_impulse[b]
    body_f[b] = body_f[b] + applied[b] * inv_dt


@wp.kernel
def passive_surface_wrench(
    reaction: wp.array[wp.spatial_vector],
    surface: wp.array[wp.spatial_vector],
    contact_impulse: wp.array[wp.spatial_vector],
    body_qd: wp.array[wp.spatial_vector],
    inv_dt: float,
    blend: float,
    speed_mean: wp.array[wp.spatial_vector],
    correction_mean: wp.array[wp.spatial_vector],
    speed_square_mean: wp.array[wp.spatial_vector],
    speed_correction_mean: wp.array[wp.spatial_vector],
    tank: wp.array[float],
    applied: wp.array[wp.spatial_vector],
    body_f: wp.array[wp.spatial_vector],
):
    """The body's impulse ``R + s C0`` (plus the wall contact's): ``C0`` the correction ``C = S - R`` without its
    part that follows the body's twist (per component ``k v``, ``k > 0`` from an exponentially weighted regression
    of the correction on the twist, ``blend`` = step / window; ``C0`` never of the other sign than ``C``), ``s``
    from the body's energy tank: the correction may do positive work on the body only out of what it has taken
    out before."""
    b = wp.tid()
    qd = body_qd[b]
    force = (surface[b] - reaction[b]) * inv_dt
    speed_mean[b] = speed_mean[b] + blend * (qd - speed_mean[b])
    correction_mean[b] = correction_mean[b] + blend * (force - correction_mean[b])
    speed_square_mean[b] = speed_square_mean[b] + blend * (wp.cw_mul(qd, qd) - speed_square_mean[b])
    speed_correction_mean[b] = speed_correction_mean[b] + blend * (wp.cw_mul(qd, force) - speed_correction_mean[b])
    mean = speed_mean[b]
    variance = speed_square_mean[b] - wp.cw_mul(mean, mean)
    covariance = speed_correction_mean[b] - wp.cw_mul(mean, correction_mean[b])
    static = force
    for i in range(6):
        follows = wp.max(covariance[i] / (variance[i] + SPEED_VARIANCE_FLOOR), 0.0)
        # never past zero: what is left out may not turn the correction around
        static[i] = force[i] - follows * qd[i]
        static[i] = wp.where(force[i] >= 0.0, wp.max(static[i], 0.0), wp.min(static[i], 0.0))
    correction = static / inv_dt
    work = wp.dot(wp.spatial_top(correction), wp.spatial_top(qd)) + wp.dot(wp.spatial_bottom(correction),
                                                                          wp.spatial_bottom(qd))
    s = float(1.0)
    if work <= tank[b]:  # taking energy out (work <= 0) always qualifies: the tank is never negative
        tank[b] = tank[b] - work
    else:
        s = tank[b] / work
        tank[b] = 0.0
    applied[b] = reaction[b] + s * correction + contact_impulse[b]
    body_f[b] = body_f[b] + applied[b] * inv_dt


@wp.kernel
def reset_tanks(body_world: wp.array[wp.int32], mask: wp.array[wp.int32], tank: wp.array[float],
                speed_mean: wp.array[wp.spatial_vector], correction_mean: wp.array[wp.spatial_vector],
                speed_square_mean: wp.array[wp.spatial_vector], speed_correction_mean: wp.array[wp.spatial_vector]):
    b = wp.tid()
    w = body_world[b]
    if w < 0 or mask[w] != 0:
        tank[b] = 0.0
        speed_mean[b] = wp.spatial_vector()
        correction_mean[b] = wp.spatial_vector()
        speed_square_mean[b] = wp.spatial_vector()
        speed_correction_mean[b] = wp.spatial_vector()


class FluidRigidCoupling:
    """Two-way coupling of a :class:`~sphere_newton.sph.SolverSPH` with the bodies of the same model.

    Register it on the fluid (``fluid.substep_hooks``) -- :class:`~sphere_newton.coupling.SceneStepper` does --
    then per coupled step call :meth:`begin`, step the fluid, and :meth:`apply` (adds the fluid's wrench to
    ``state.body_f``) before stepping the rigid solver.

    The fluid's method and boundary model must give a wall reaction (``SolverSPH.supports_two_way_rigid``:
    WCSPH, DFSPH and IISPH with the pressure or no-slip boundary; PCISPH, coupled, diverged in the Float scene:
    docs/coupling.md).
    """

    BODY_FORCES = ("surface", "reaction")

    SPEED_WINDOW = 0.5
    """Default time constant [s] of the regression that finds the correction's part following the body's twist."""

    def __init__(self, fluid, model: newton.Model | None = None, body_force: str = "surface",
                 speed_window: float = SPEED_WINDOW):
        cfg = fluid.config
        if body_force not in self.BODY_FORCES:
            raise ValueError(f"body_force must be one of {self.BODY_FORCES}; got {body_force!r}")
        if not (isinstance(speed_window, (int, float)) and not isinstance(speed_window, bool)
                and math.isfinite(speed_window) and speed_window > 0.0):
            raise ValueError(f"speed_window must be a positive number of seconds; got {speed_window!r}")
        self.speed_window = float(speed_window)
        if not fluid.supports_two_way_rigid:
            raise ValueError(f"SPHConfig.method {cfg.method!r} with SPHConfig.boundary {cfg.boundary!r} gives no "
                             "wall reaction for two-way rigid coupling")
        if cfg.neighbor_search != "hashgrid":
            raise ValueError("SPHConfig.neighbor_search must be 'hashgrid' for coupling (particle order is shared)")
        self.fluid = fluid
        self.body_force = body_force
        self.model = model = model or fluid.model
        if model.body_count == 0:
            raise ValueError("two-way rigid coupling needs a model with bodies")
        device = model.device
        self.impulse = wp.zeros(model.body_count, dtype=wp.spatial_vector, device=device)
        """The reaction ``R`` of this coupled step so far (per body: force and torque about the COM, times dt)."""
        self.surface_impulse = wp.zeros(model.body_count, dtype=wp.spatial_vector, device=device)
        """The surface pressure's impulse ``S`` of this coupled step so far (``body_force="surface"``)."""
        self.tank = wp.zeros(model.body_count, dtype=float, device=device)
        """Per body: the energy [J] the surface correction has taken out and may give back."""
        self.applied = wp.zeros(model.body_count, dtype=wp.spatial_vector, device=device)
        """What the bodies got in the last coupled step (impulse, wall contact included)."""
        self.speed_moments = [wp.zeros(model.body_count, dtype=wp.spatial_vector, device=device) for _ in range(4)]
        """Per body, exponentially weighted over ``speed_window``: the means of the twist ``v``, the correction
        ``C = S - R`` (as a force), ``v * v`` and ``v * C`` (per component), the regression's sums."""
        self.total_impulse = np.zeros(6)  # host sum over all coupled steps (diagnostic), see :meth:`apply`
        self.track_total = False
        if body_force == "surface":
            fluid.body_surface()  # host side, before any capture

    def before_advance(self, solver, view, body_q: wp.array) -> None:
        solver.accumulate_wall_reaction(view, body_q, self.impulse,
                                        self.surface_impulse if self.body_force == "surface" else None)

    def after_advance(self, solver, view, body_q: wp.array) -> None:
        pass

    def begin(self) -> None:
        """Start a coupled step: zero the impulse accumulators (ours and the fluid's wall contact's)."""
        self.impulse.zero_()
        self.surface_impulse.zero_()
        self.fluid.reset_wall_contact_impulse()

    def apply(self, state: newton.State, dt: float) -> None:
        """Add the impulse the fluid gave the bodies during the last fluid step of ``dt`` as the wrench
        ``impulse / dt`` to ``state.body_f`` (world frame, torque about the COM): ``R``, or with the surface
        body force ``R + s (S - R)`` (the module doc)."""
        device = self.model.device
        if self.body_force == "surface":
            wp.launch(passive_surface_wrench, dim=self.model.body_count,
                      inputs=[self.impulse, self.surface_impulse, self.fluid.wall_contact_impulse, state.body_qd,
                              1.0 / float(dt), min(1.0, float(dt) / self.speed_window), *self.speed_moments,
                              self.tank, self.applied, state.body_f], device=device)
        else:
            wp.launch(impulse_to_wrench, dim=self.model.body_count,
                      inputs=[self.impulse, self.fluid.wall_contact_impulse, 1.0 / float(dt), self.applied,
                              state.body_f], device=device)
        if self.track_total:
            self.total_impulse += self.applied.numpy().sum(axis=0)

    def save_state(self) -> list[wp.array]:
        """Device copies of the energy tanks and the regression's sums (for :meth:`restore_state`)."""
        return [wp.clone(a) for a in (self.tank, *self.speed_moments)]

    def restore_state(self, saved: list[wp.array]) -> None:
        for dst, src in zip((self.tank, *self.speed_moments), saved, strict=True):
            wp.copy(dst, src)

    def reset_worlds(self, mask: wp.array) -> None:
        """Empty the energy tanks of the bodies in the worlds where ``mask`` (device int32, one per world) is set
        (and of the bodies of every world)."""
        wp.launch(reset_tanks, dim=self.model.body_count,
                  inputs=[self.model.body_world, mask, self.tank, *self.speed_moments], device=self.model.device)

# SPDX-License-Identifier: Apache-2.0
"""SceneStepper: advances a whole scene (fluid, cloth, rigid bodies, emitters) frame by frame, optionally as
one captured graph per frame."""

from __future__ import annotations

import math
import time

import numpy as np
import warp as wp

import newton

from ..sph.diagnostics import SimulationDivergedError
from .fluid_cloth import FluidClothCoupling
from .fluid_rigid import FluidRigidCoupling


def step_rigid(solver, state: newton.State, scratch: newton.State, control: newton.Control, dt: float) -> None:
    """One rigid-solver step on a scene's single state: Newton's solvers step ``state`` into another state, so
    ``solver`` writes ``scratch`` and the bodies (and joints, if any) are copied back into ``state``."""
    solver.step(state, scratch, control, None, dt)
    wp.copy(state.body_q, scratch.body_q)
    wp.copy(state.body_qd, scratch.body_qd)
    if state.joint_q is not None and scratch.joint_q is not None and len(state.joint_q):
        wp.copy(state.joint_q, scratch.joint_q)
        wp.copy(state.joint_qd, scratch.joint_qd)


class SceneStepper:
    """Runs the solvers a scene has, in place on one :class:`newton.State`.

    Only the parts present are stepped: a fluid-only scene launches nothing but the fluid solver; cloth,
    rigid bodies, their couplings and emitters run only when given. One coupled step of
    ``frame_dt / substeps`` is, in this order (the seed's): emitters switch on their due particles; the fluid
    steps, and inside each of its substeps the fluid-cloth contact corrects the fluid's predicted positions
    and moves the cloth by the reaction (:class:`FluidClothCoupling`) while the fluid's push on the bodies is
    accumulated (:class:`FluidRigidCoupling`); the cloth steps (and the contacts are resolved for its motion);
    the bodies step under the fluid's wrench. With fluid-cloth coupling the coupled step is cut into pieces of
    the fluid's last CFL step (lock-step: one cloth step per fluid substep, host-scheduled).

    Args:
        model: The Newton model.
        fluid: The fluid solver (``None`` for a scene without fluid).
        frame_dt: Simulated time per frame [s].
        capture: Capture each frame's step in a graph (CUDA graph on GPUs; Warp's CPU capture on CPU) and
            replay it; results equal the uncaptured step. Not with emitters or fluid-cloth coupling (both are
            scheduled on the host).
        substeps: Coupled steps per frame, each of ``frame_dt / substeps`` (with
            ``SPHConfig.adaptive_dt=False`` this is the fixed fluid time step).
        cloth: The cloth solver (:class:`~sphere_newton.cloth.SolverClothXPBD`) or ``None``.
        rigid: The rigid-body solver (e.g. ``newton.solvers.SolverMuJoCo``) or ``None``.
        emitters: :class:`~sphere_newton.scene.emitter.Emitter` objects to run before each step.
        two_way: Couple the fluid with cloth and bodies both ways (False: the fluid sees bodies one way and
            ignores the cloth).
        contact_iterations: Fluid-cloth contact iterations per fluid substep.
        rigid_substeps: Rigid-solver ``step`` calls per frame (spread over the coupled steps, at least one each).
    """

    def __init__(self, model: newton.Model, fluid=None, frame_dt: float = 1.0 / 60.0, capture: bool = False,
                 substeps: int = 1, cloth=None, rigid=None, emitters=(), two_way: bool = True,
                 contact_iterations: int = 3, rigid_substeps: int = 1):
        if not frame_dt > 0.0:
            raise ValueError(f"frame_dt must be positive; got {frame_dt!r}")
        for name, value in (("substeps", substeps), ("rigid_substeps", rigid_substeps)):
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} must be a positive integer; got {value!r}")
        self.rigid_substeps = rigid_substeps
        self.substeps = substeps
        self.model = model
        self.fluid = fluid
        self.cloth = cloth
        self.rigid = rigid
        self.emitters = list(emitters)
        if capture and self.emitters:
            raise ValueError("capture cannot be used with emitters (they schedule layers on the host)")
        self.frame_dt = float(frame_dt)
        self.state = model.state()
        self.control = model.control()
        self.frame = 0
        self.time = 0.0
        self.step_time = 0.0  # wall-clock seconds of the last frame
        self.graph = None
        self.capture = capture
        self.fluid_cloth: FluidClothCoupling | None = None
        self.fluid_rigid: FluidRigidCoupling | None = None
        self._rigid_out = None
        self._dt_cfl = 0.0
        if fluid is not None and two_way:
            if cloth is not None and cloth.triangle_count:
                if capture:
                    raise ValueError("capture cannot be used with fluid-cloth coupling (lock-step on the host)")
                self.fluid_cloth = FluidClothCoupling(fluid, cloth, iterations=contact_iterations)
                fluid.substep_hooks.append(self.fluid_cloth)
                self._dt_cfl = fluid.cfl_dt()
            if rigid is not None and model.body_count:
                self.fluid_rigid = FluidRigidCoupling(fluid, model)
                fluid.substep_hooks.append(self.fluid_rigid)
        if rigid is not None:
            self._rigid_out = model.state()

    @property
    def solvers(self) -> list:
        return [s for s in (self.fluid, self.cloth, self.rigid) if s is not None]

    def _check_finite(self) -> None:
        """Cloth and bodies have no divergence flags of their own: raise if their state is not finite."""
        if self.cloth is not None and self.cloth.cloth_count:
            x = self.state.particle_q.numpy()[self.cloth.cloth_particles.numpy()]
            if not np.all(np.isfinite(x)):
                raise SimulationDivergedError(self.frame, "non-finite cloth positions (NaN/inf)",
                                              f"frame {self.frame}", ("nan",))
        if self.rigid is not None and self.model.body_count:
            if not np.all(np.isfinite(self.state.body_q.numpy())):
                raise SimulationDivergedError(self.frame, "non-finite body poses (NaN/inf)", f"frame {self.frame}",
                                              ("nan",))

    def _coupled_step(self, dt: float) -> None:
        state = self.state
        for e in self.emitters:
            e.emit(self.model, state, self.time + dt)
        if self.fluid_rigid is not None:
            self.fluid_rigid.begin()
        if self.fluid is not None:
            self.fluid.step(state, state, self.control, None, dt)
        if self.cloth is not None:
            if self.fluid_cloth is not None:
                self.fluid_cloth.before_cloth(state)
            self.cloth.step(state, state, self.control, None, dt)
            if self.fluid_cloth is not None:
                self.fluid_cloth.after_cloth(state, dt)
        if self.rigid is not None:
            if state.body_f is not None:
                state.body_f.zero_()
            if self.fluid_rigid is not None:
                self.fluid_rigid.apply(state, dt)
            out = self._rigid_out
            parts = max(1, math.ceil(self.rigid_substeps / self.substeps))
            for _ in range(parts):
                step_rigid(self.rigid, state, out, self.control, dt / parts)
        self.time += dt

    def _simulate(self) -> None:
        for _ in range(self.substeps):
            dt = self.frame_dt / self.substeps
            if self.fluid_cloth is None:
                self._coupled_step(dt)
                continue
            # lock-step: the cloth steps after every fluid substep (the cloth must move with the velocity the
            # contacts gave it before the fluid touches it again), each piece the fluid's last CFL step
            remaining = dt
            while remaining > 0.0:
                h = min(remaining, max(self._dt_cfl, 1.0e-6))
                if remaining - h < 0.25 * h:
                    h = remaining
                self._coupled_step(h)
                remaining -= h
                self._dt_cfl = self.fluid.cfl_dt()

    def _capture(self) -> None:
        t = self.time
        with wp.ScopedCapture(device=self.model.device) as cap:
            self._simulate()
        self.time = t
        self.graph = cap.graph

    def step(self) -> None:
        """Advance one frame; raises :class:`~sphere_newton.sph.SimulationDivergedError` on blow-up.

        On CUDA a captured frame unrolls the fluid's substeps (``SolverSPH.fixed_substeps``, 25% above what
        the last frame needed, Warp 1.19 cannot rebuild a hash grid inside a captured device loop there); the
        first frame runs uncaptured to measure it, and the graph is captured again when the CFL limit asks
        for more substeps. On CPU the device loop itself is captured."""
        t0 = time.perf_counter()
        unroll = self.capture and self.model.device.is_cuda and self.fluid is not None
        if self.capture and not (unroll and self.fluid.fixed_substeps is None):
            if self.graph is None:
                self._capture()
            wp.capture_launch(self.graph)
            self.time += self.frame_dt
        else:
            self._simulate()
        wp.synchronize_device(self.model.device)
        self.step_time = time.perf_counter() - t0
        self.frame += 1
        for solver in self.solvers:
            check = getattr(solver, "raise_if_diverged", None)
            if check is not None:
                check()
        self._check_finite()
        if unroll:
            d = self.fluid.diagnostics()
            wanted = max(d["substeps"], d["substeps_needed"])
            if self.fluid.fixed_substeps is None or d["substeps_needed"] > self.fluid.fixed_substeps:
                self.fluid.fixed_substeps = int(math.ceil(1.25 * wanted)) + 1
                self.graph = None

# SPDX-License-Identifier: Apache-2.0
"""SceneStepper: advances a whole scene (fluid, cloth, rigid bodies, emitters) frame by frame, optionally as
one captured graph per frame."""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np
import warp as wp

import newton

from ..sph.diagnostics import SimulationDivergedError
from .energy import EnergyCheck, inflow_reason
from .fluid_cloth import FluidClothCoupling
from .fluid_rigid import FluidRigidCoupling
from .lockstep import LockStep


@wp.kernel
def advance_clocks(dt: float, clock: wp.array[float]):
    clock[wp.tid()] += dt


@wp.kernel
def reset_clocks(mask: wp.array[wp.int32], clock: wp.array[float]):
    w = wp.tid()
    if mask[w] != 0:
        clock[w] = 0.0


def step_rigid(solver, state: newton.State, scratch: newton.State, control: newton.Control, dt: float) -> None:
    """One rigid-solver step on a scene's single state: Newton's solvers step ``state`` into another state, so
    ``solver`` writes ``scratch`` and the bodies (and joints, if any) are copied back into ``state``."""
    solver.step(state, scratch, control, None, dt)
    wp.copy(state.body_q, scratch.body_q)
    wp.copy(state.body_qd, scratch.body_qd)
    if state.joint_q is not None and scratch.joint_q is not None and len(state.joint_q):
        wp.copy(state.joint_q, scratch.joint_q)
        wp.copy(state.joint_qd, scratch.joint_qd)


MAX_GRAPHS = 8  # captured frames kept, one per lock-step piece count


class SceneStepper:
    """Runs the solvers a scene has, in place on one :class:`newton.State`.

    Only the parts present are stepped: a fluid-only scene launches nothing but the fluid solver; cloth,
    rigid bodies, their couplings and emitters run only when given. One coupled step of
    ``frame_dt / substeps`` is, in this order (the seed's): emitters switch on their due particles; the fluid
    steps, and inside each of its substeps the fluid-cloth contact corrects the fluid's predicted positions
    and moves the cloth by the reaction (:class:`FluidClothCoupling`) while the fluid's push on the bodies is
    accumulated (:class:`FluidRigidCoupling`); the cloth steps (and the contacts are resolved for its motion);
    the bodies step under the fluid's wrench. With fluid-cloth coupling the frame is cut into equal pieces
    instead, each a coupled step of about one fluid CFL substep, and at least ``substeps`` of them (lock-step:
    the cloth steps after every fluid substep, :class:`~.lockstep.LockStep`); the piece count is recorded with
    the frame and chosen again between frames from what the device saw. Emitters run on a device clock. So every
    frame, coupled and emitting ones included, can be captured: nothing inside a frame reads the device from the
    host.

    :meth:`step` advances a frame; :meth:`advance` a given time in a given number of coupled steps (a batch of
    worlds on fixed steps, as the Gymnasium environments run), with a hook before each step (kinematic
    handles, body targets); :meth:`snapshot`/:meth:`restore` roll the scene back and :meth:`reset_worlds`
    starts some worlds over.

    Args:
        model: The Newton model.
        fluid: The fluid solver (``None`` for a scene without fluid).
        frame_dt: Simulated time per frame [s].
        capture: Capture each frame's step in a graph (CUDA graph on GPUs; Warp's CPU capture on CPU) and
            replay it; results equal the uncaptured step.
        substeps: Coupled steps per frame, each of ``frame_dt / substeps`` (with
            ``SPHConfig.adaptive_dt=False`` this is the fixed fluid time step); with lock-step the fewest pieces
            a frame (each piece is a coupled step: the bodies step at least this often).
        cloth: The cloth solver (:class:`~sphere_newton.cloth.SolverClothXPBD`) or ``None``.
        rigid: The rigid-body solver (e.g. ``newton.solvers.SolverMuJoCo``) or ``None``.
        emitters: :class:`~sphere_newton.scene.emitter.Emitter` objects to run before each step, all on the
            device: one-world ones from the stepper's device clock, replicated ones (``Emitter.replicate``) from
            the per-world clocks.
        two_way: Couple the fluid with cloth and bodies both ways (False: the fluid sees bodies one way and
            ignores the cloth).
        contact_iterations: Fluid-cloth contact iterations per fluid substep.
        rigid_substeps: Rigid-solver ``step`` calls per frame (spread over the coupled steps, at least one each).
        world_clocks: Keep a clock per world (:attr:`world_time`, reset by :meth:`reset_worlds`); replicated
            emitters need them.
        energy_bound: Largest rise of a world's energy over its start, as a fraction (0.01 = 1%), checked after
            every frame (:class:`~sphere_newton.coupling.energy.EnergyCheck`, :attr:`energy`; None or 0: off; off
            by itself with emitters or driven joints).
        fixed_cloth_substep: With lock-step, the cloth keeps one substep length whatever the piece count: an
            inextensible cloth solved by a fixed number of sweeps is as stiff as its substep is short, and a
            piece count rising while it is loaded released more energy than loading stored (docs/coupling.md,
            the sheet). An int ``M``: ``M`` cloth substeps per ``frame_dt / substeps`` (choose at least the most
            pieces the fluid will take; a frame with more pieces gives each piece one substep). True: ``M`` =
            ``config.substeps`` x the first frame's pieces per coupled step (the WCSPH bound: safe, but for an
            incompressible fluid several times the pieces it later takes, and as many times the cloth's cost).
            False or 0: ``config.substeps`` a piece.
        contact_approach_only: :class:`FluidClothCoupling`'s ``approach_only`` (default on: a contact's
            correction gives only the velocity that stops the approach).
        body_force: How the bodies feel the fluid (:class:`FluidRigidCoupling`): ``"surface"``, the reaction of
            the fluid's wall force corrected towards its pressure integrated over their surfaces (passively), or
            ``"reaction"``, the reaction alone (exactly equal and opposite momentum).
    """

    def __init__(self, model: newton.Model, fluid=None, frame_dt: float = 1.0 / 60.0, capture: bool = False,
                 substeps: int = 1, cloth=None, rigid=None, emitters=(), two_way: bool = True,
                 contact_iterations: int = 3, rigid_substeps: int = 1, world_clocks: bool = False,
                 energy_bound: float | None = 0.01, fixed_cloth_substep: bool | int = False,
                 contact_approach_only: bool = True, body_force: str = "surface"):
        if not frame_dt > 0.0:
            raise ValueError(f"frame_dt must be positive; got {frame_dt!r}")
        for name, value in (("substeps", substeps), ("rigid_substeps", rigid_substeps)):
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} must be a positive integer; got {value!r}")
        if not isinstance(fixed_cloth_substep, (bool, int)) or fixed_cloth_substep < 0:
            raise ValueError(f"fixed_cloth_substep must be a bool or a non-negative integer (cloth substeps per "
                             f"coupled step); got {fixed_cloth_substep!r}")
        if body_force not in FluidRigidCoupling.BODY_FORCES:
            raise ValueError(f"body_force must be one of {FluidRigidCoupling.BODY_FORCES}; got {body_force!r}")
        self.rigid_substeps = rigid_substeps
        self.substeps = substeps
        self.model = model
        self.fluid = fluid
        self.cloth = cloth
        self.rigid = rigid
        self.emitters = list(emitters)
        for e in self.emitters:
            e.prepare(model.device)  # no allocation left for a captured frame
        if any(e.worlds for e in self.emitters) and not world_clocks:
            raise ValueError("replicated emitters (Emitter.replicate) run on per-world clocks: pass world_clocks=True")
        self.frame_dt = float(frame_dt)
        self.state = model.state()
        self.control = model.control()
        self.frame = 0
        self.time = 0.0
        self.world_time = wp.zeros(model.world_count, dtype=float, device=model.device) if world_clocks else None
        """Simulated time of each world since its reset [s] (``world_clocks``), else None."""
        self.clock = wp.zeros(1, dtype=float, device=model.device)
        """:attr:`time` on the device (the one-world emitters' clock; advanced only if there are such emitters)."""
        self._clocked = any(not e.worlds for e in self.emitters)
        self.step_time = 0.0  # wall-clock seconds of the last frame
        self._graphs: dict = {}
        self._graph = None
        self.capture = capture
        self.fluid_cloth: FluidClothCoupling | None = None
        self.fluid_rigid: FluidRigidCoupling | None = None
        self._rigid_out = None
        self.lockstep: LockStep | None = None
        """The lock-step piece count (fluid-cloth coupling only)."""
        self.cloth_substeps = 0
        """With lock-step: cloth substeps per coupled step, all of the same length whatever the piece count."""
        self.frame_substeps = 0
        """Fluid substeps of the last frame (one host read after it; 0 without fluid)."""
        self._substeps_seen = 0
        if fluid is not None and two_way:
            if cloth is not None and cloth.triangle_count:
                self.fluid_cloth = FluidClothCoupling(fluid, cloth, iterations=contact_iterations,
                                                      approach_only=contact_approach_only)
                fluid.substep_hooks.append(self.fluid_cloth)
                self.lockstep = LockStep(fluid, self.frame_dt, min_pieces=substeps)
                if fixed_cloth_substep is True:
                    # the cloth's substep is fixed for the run (see _simulate): config.substeps per piece of the
                    # first frame's count (the WCSPH bound, above what an incompressible fluid later asks for)
                    self.cloth_substeps = cloth.config.substeps * math.ceil(self.lockstep.pieces / substeps)
                elif fixed_cloth_substep:
                    self.cloth_substeps = int(fixed_cloth_substep)
                if capture and model.device.is_cuda:
                    fluid.fixed_substeps = 1  # CUDA: one unrolled fluid substep per piece (no device loop)
            if rigid is not None and model.body_count:
                self.fluid_rigid = FluidRigidCoupling(fluid, model, body_force=body_force)
                fluid.substep_hooks.append(self.fluid_rigid)
        if rigid is not None:
            self._rigid_out = model.state()
        self.energy = EnergyCheck(model, fluid, cloth, energy_bound, inflow_reason(model, self.emitters))
        """The energy check (``energy.bound`` sets the bound; ``energy.diagnostics()``)."""
        if self.lockstep is not None and not self.cloth_substeps and cloth.config.tolerance <= 0.0:
            self.energy.hint = (
                "The cloth takes a fixed number of sweeps a substep and its substep follows the lock-step pieces: "
                "an inextensible cloth stiffens as the pieces shorten and can give back more energy than it took "
                "(docs/coupling.md, the sheet). Keep its substep with SceneStepper(fixed_cloth_substep=M), M at "
                "least the most pieces a frame, or let it converge with ClothConfig(tolerance=1e-4)")

    def diagnostics(self) -> dict:
        """The fluid's diagnostics (if any) and the scene's energy now (synchronises the device)."""
        d = self.fluid.diagnostics() if self.fluid is not None else {}
        return {**d, **self.energy.diagnostics(self.state)}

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

    def _coupled_step(self, dt: float, stop: Callable[[], bool] | None = None,
                      cloth_steps: tuple[int, float] | None = None) -> bool:
        """One coupled step of ``dt`` (the order in the class doc); with ``stop``, asked right after the fluid
        stepped, True ends the step there (cloth, bodies and clocks not advanced) and returns False.
        ``cloth_steps`` = (n, h): the cloth takes n substeps of h instead (lock-step, :meth:`_simulate`)."""
        state = self.state
        for e in self.emitters:
            e.emit_clock(self.model, state, self.world_time if e.worlds else self.clock, dt)
        if self.fluid_rigid is not None:
            self.fluid_rigid.begin()
        if self.fluid is not None:
            self.fluid.step(state, state, self.control, None, dt)
            if stop is not None and stop():
                return False
        if self.cloth is not None:
            if self.fluid_cloth is not None:
                self.fluid_cloth.before_cloth(state)
            if cloth_steps is None:
                self.cloth.step(state, state, self.control, None, dt)
                cloth_dt = dt
            else:
                cloth_dt = cloth_steps[0] * cloth_steps[1]
                self.cloth.step(state, state, self.control, None, cloth_dt, substeps=cloth_steps[0])
            if self.fluid_cloth is not None:
                self.fluid_cloth.after_cloth(state, cloth_dt)
        if self.rigid is not None:
            if state.body_f is not None:
                state.body_f.zero_()
            if self.fluid_rigid is not None:
                self.fluid_rigid.apply(state, dt)
            out = self._rigid_out
            parts = max(1, math.ceil(self.rigid_substeps / self.substeps))
            for _ in range(parts):
                step_rigid(self.rigid, state, out, self.control, dt / parts)
        if self.world_time is not None:
            wp.launch(advance_clocks, dim=len(self.world_time), inputs=[dt, self.world_time], device=self.model.device)
        if self._clocked:
            wp.launch(advance_clocks, dim=1, inputs=[dt, self.clock], device=self.model.device)
        self.time += dt
        return True

    def advance(self, dt: float, steps: int = 1, before_step: Callable[[int], None] | None = None,
                stop: Callable[[], bool] | None = None) -> bool:
        """Advance ``dt`` [s] in ``steps`` coupled steps of exactly ``dt / steps`` each (no CFL pieces: with
        ``SPHConfig.adaptive_dt`` off and ``fluid.fixed_substeps = 1`` each is one fluid substep, lock-step with
        the cloth). ``before_step(k)`` runs before step ``k`` (e.g. moves kinematic handles and body targets);
        ``stop()``, if given, is asked after each fluid substep, and True ends the advance there (returns
        False). Unlike :meth:`step` it neither counts a frame nor checks for divergence: the caller does."""
        if isinstance(steps, bool) or not isinstance(steps, int) or steps < 1:
            raise ValueError(f"steps must be a positive integer; got {steps!r}")
        h = float(dt) / steps
        for k in range(steps):
            if before_step is not None:
                before_step(k)
            if not self._coupled_step(h, stop):
                return False
        return True

    def snapshot(self) -> dict:
        """Device copies of everything a coupled step changes (particles and their flags, bodies and joints,
        the fluid's warm start and the state's densities and pressures, the fluid-cloth contact's kept
        candidates, emitters, clocks), for :meth:`restore`."""
        s = self.state
        snap = {"particles": [wp.clone(a) for a in (s.particle_q, s.particle_qd, self.model.particle_flags)],
                "emitters": [e.save_state() for e in self.emitters], "time": self.time,
                "clock": wp.clone(self.clock)}
        if self.rigid is not None:
            snap["bodies"] = [wp.clone(getattr(s, a)) for a in ("body_q", "body_qd", "joint_q", "joint_qd")
                              if getattr(s, a) is not None]
        if self.world_time is not None:
            snap["world_time"] = wp.clone(self.world_time)
        if self.fluid is not None:
            snap["fluid"] = self.fluid.save_particle_state(s)
        if self.fluid_cloth is not None:
            snap["fluid_cloth"] = self.fluid_cloth.save_state()
        if self.fluid_rigid is not None:
            snap["fluid_rigid"] = self.fluid_rigid.save_state()
        return snap

    def restore(self, snap: dict) -> None:
        """Put the scene back as :meth:`snapshot` saw it: the steps after it repeat exactly."""
        s = self.state
        for dst, src in zip((s.particle_q, s.particle_qd, self.model.particle_flags), snap["particles"], strict=True):
            wp.copy(dst, src)
        for e, saved in zip(self.emitters, snap["emitters"], strict=True):
            e.restore_state(saved)
        self.time = snap["time"]
        wp.copy(self.clock, snap["clock"])
        if "bodies" in snap:
            names = [a for a in ("body_q", "body_qd", "joint_q", "joint_qd") if getattr(s, a) is not None]
            for a, saved in zip(names, snap["bodies"], strict=True):
                wp.copy(getattr(s, a), saved)
        if "world_time" in snap:
            wp.copy(self.world_time, snap["world_time"])
        if "fluid" in snap:
            self.fluid.restore_particle_state(snap["fluid"], s)
        self._sync_contacts()
        if "fluid_cloth" in snap:
            self.fluid_cloth.restore_state(snap["fluid_cloth"])
        if "fluid_rigid" in snap:
            self.fluid_rigid.restore_state(snap["fluid_rigid"])

    def reset_worlds(self, mask, emitter_offsets=None) -> None:
        """Start the worlds where ``mask`` (host, one per world) is true over, after the caller has put their
        particles and bodies back: their clocks to 0, their replicated emitters to no layer out (nozzles moved
        by ``emitter_offsets``, worlds x 3, if given), the fluid's warm start of their particles forgotten
        (``SolverSPH.reset_particles``), and the fluid-cloth contact's reference taken from the state now."""
        mask = np.asarray(mask, bool).reshape(-1)
        if not mask.any():
            return
        device = self.model.device
        mask_wp = wp.array(mask.astype(np.int32), dtype=wp.int32, device=device)
        if self.world_time is not None:
            wp.launch(reset_clocks, dim=len(self.world_time), inputs=[mask_wp, self.world_time], device=device)
        for e in self.emitters:
            if e.worlds:
                e.reset_worlds(mask_wp, emitter_offsets)
        if self.fluid is not None:
            world = self.model.particle_world.numpy()
            self.fluid.reset_particles((world >= 0) & mask[np.maximum(world, 0)])
        if self.fluid_rigid is not None:
            self.fluid_rigid.reset_worlds(mask_wp)
        self._sync_contacts()

    def _sync_contacts(self) -> None:
        """The fluid-cloth contact's reference positions (where the cloth was after its last step) = now."""
        if self.fluid_cloth is not None:
            self.fluid_cloth.reset_reference(self.state)

    def _simulate(self) -> None:
        """One frame, host read free (what :meth:`_capture` records)."""
        dt = self.frame_dt / self.substeps
        lock = self.lockstep
        if lock is None:
            for _ in range(self.substeps):
                self._coupled_step(dt)
            return
        # lock-step: the cloth steps after every fluid substep (the cloth must move with the velocity the
        # contacts gave it before the fluid touches it again): equal pieces of about one CFL substep, at least
        # one a coupled step, each a whole coupled step (fluid, cloth, bodies)
        # With fixed_cloth_substep the cloth keeps one substep length, dt / cloth_substeps, whatever the piece
        # count: an XPBD cloth with
        # inextensible (zero-compliance) constraints and a fixed number of sweeps is as stiff as its substep is
        # short (the sweeps' correction per substep, over h^2), so a piece count that rises while the cloth is
        # loaded (the fluid speeds up, the CFL bound falls) would stiffen a stretched cloth and release more
        # energy than loading it stored (docs/coupling.md). Piece k takes floor((k + 1) M / p) - floor(k M / p)
        # substeps (M cloth substeps a frame, p pieces): the cloth is within one substep of the fluid and meets
        # it exactly at the end of the frame. More pieces than M: one substep per piece.
        lock.begin_frame(self.frame_dt, self.substeps)
        h = lock.piece_dt
        p = lock.pieces
        if not self.cloth_substeps:
            for _ in range(p):
                self._coupled_step(h)
                lock.after_piece()
            return
        m = max(self.cloth_substeps * self.substeps, p)
        hc = self.frame_dt / m
        for k in range(p):
            n = (k + 1) * m // p - k * m // p
            self._coupled_step(h, cloth_steps=(n, hc))  # n >= 1: m >= p
            lock.after_piece()

    @property
    def graph(self):
        """The captured frame being replayed (``None``: the next frame is captured again; setting ``None`` also
        forgets the frames kept for other lock-step piece counts)."""
        return self._graph

    @graph.setter
    def graph(self, graph) -> None:
        self._graph = graph
        if graph is None:
            self._graphs.clear()

    def _graph_key(self) -> tuple:
        pieces = self.lockstep.pieces if self.lockstep is not None else 0
        fixed = self.fluid.fixed_substeps if self.fluid is not None else None
        return pieces, fixed, self.substeps, self.frame_dt

    def _capture(self) -> None:
        t = self.time
        with wp.ScopedCapture(device=self.model.device) as cap:
            self._simulate()
        self.time = t
        self._graph = cap.graph
        if len(self._graphs) >= MAX_GRAPHS:
            self._graphs.pop(next(iter(self._graphs)))
        self._graphs[self._graph_key()] = cap.graph

    def step(self) -> None:
        """Advance one frame; raises :class:`~sphere_newton.sph.SimulationDivergedError` on blow-up.

        On CUDA a captured frame unrolls the fluid's substeps (``SolverSPH.fixed_substeps``, 25% above what
        the last frame needed, Warp 1.19 cannot rebuild a hash grid inside a captured device loop there); the
        first frame runs uncaptured to measure it, and the graph is captured again when the CFL limit asks
        for more substeps. With fluid-cloth coupling the frame is its lock-step pieces instead, one unrolled
        fluid substep each on CUDA. On CPU the device loop itself is captured. Between frames (host side):
        pending emitter rate changes are applied, and the lock-step piece count is chosen again (a captured
        frame is recorded again when it changes)."""
        self.energy.begin(self.state)  # the reference: the state at the start of the first frame
        for e in self.emitters:
            if e.rate_change_pending:
                e.apply_rate_change(self.time)
        t0 = time.perf_counter()
        unroll = self.capture and self.model.device.is_cuda and self.fluid is not None and self.lockstep is None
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
        if self.fluid is not None:
            total = self.fluid.diagnostics()["substeps_total"]
            self.frame_substeps, self._substeps_seen = total - self._substeps_seen, total
        if self.lockstep is not None and self.lockstep.update():
            # a frame of the new piece count: the one captured before, if any (a capture costs more than a
            # host-stepped frame on the CPU, and a scene whose CFL bound moves comes back to earlier counts)
            self._graph = self._graphs.get(self._graph_key())
        self.energy.check(self.state, self.frame)
        if unroll:
            d = self.fluid.diagnostics()
            wanted = max(d["substeps"], d["substeps_needed"])
            if self.fluid.fixed_substeps is None or d["substeps_needed"] > self.fluid.fixed_substeps:
                self.fluid.fixed_substeps = int(math.ceil(1.25 * wanted)) + 1
                self.graph = None

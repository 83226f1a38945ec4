# SPDX-License-Identifier: Apache-2.0
"""The physics behind the environments: one Newton model holding N copies (worlds) of a task's scene.

This module is the only place the environments touch the simulation. It uses the public ``sphere_newton``
API: ``SolverSPH`` (fluid), ``SolverClothXPBD`` (cloth), ``SceneStepper`` (the coupled step), the scene
builders (``add_fluid_block``, ``add_emitter``), Newton's ``Model``/``State`` arrays.

What it provides, for all worlds at once and on the model's device:

- building: a task adds one world to a :class:`WorldBuilder` (fluid blocks, an emitter, a cloth with handles,
  an actuated body, colliders); :class:`BatchedSim` replicates it ``num_worlds`` times
  (``ModelBuilder.replicate``) and finalizes the model;
- stepping: ``step(handle_targets, body_targets)`` moves handles linearly to their targets over the control
  step, and ramps the body's actuator targets the same way, while ``SceneStepper.advance`` runs the coupled
  step (emitter, fluid, fluid-cloth contact, cloth, body) in fixed substeps. The body is a MuJoCo body
  (Newton's ``SolverMuJoCo``) on a joint with three driven degrees of freedom (x, z, angle about y;
  position-velocity actuators), two-way coupled to the fluid (``FluidRigidCoupling``: the fluid's wall force
  on it goes into ``state.body_f``); the emitter (``Emitter.replicate``) runs on each world's clock;
- per-world reset (``reset_worlds(mask)``): the world's particles, flags, bodies, emitter and clock back to
  their initial values, and the fluid's per-particle warm start cleared (``SolverSPH.reset_particles``);
- per-world health: after each control step a world whose particles are non-finite or faster than
  ``max_speed`` is reported; if the fluid solver's (model-wide) divergence flag fired, every world is rolled
  back to the start of the control step (``SceneStepper.snapshot``/``restore``: particles, flags, bodies,
  emitter, clocks and the fluid's warm start), the flag is cleared
  (``SolverSPH.clear_divergence``), the step is run again up to the substep that flags (checking after each
  substep) to find the world(s) nearest the solver's limits then, those are reset, and after one more
  rollback the control step is run again for the others;
- per-world reads: a gather kernel copies chosen particles of every world (the fluid, the cloth, a point
  cloud) into one small array that comes back to the host.

Fluid-cloth contact: ``FluidClothCoupling`` (swept particle-triangle XPBD contacts, two-way), which
``SceneStepper`` registers in ``SolverSPH.substep_hooks`` so it runs inside every fluid substep, with
``before_cloth``/``after_cloth`` around the cloth's step, lock-step (one cloth step per fluid substep).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import warp as wp

import newton
from sphere_newton import SimulationDivergedError, SolverSPH, SPHConfig
from sphere_newton.cloth import ClothConfig, SolverClothXPBD
from sphere_newton.coupling import SceneStepper
from sphere_newton.scene import Emitter, add_emitter, add_fluid_block, make_rigid_solver

ACTIVE = int(newton.ParticleFlags.ACTIVE)


# ---------------------------------------------------------------------------------------------------- kernels
@wp.kernel
def set_handles(
    particles: wp.array[wp.int32],  # [N * H_p] global particle index of each handle vertex
    handle_of: wp.array[wp.int32],  # [H_p] which handle (0..H-1) a handle vertex belongs to
    local: wp.array[wp.vec3],  # [H_p] offset of the vertex from its handle's point
    prev: wp.array[wp.vec3],  # [N * H] handle point at the start of the control step
    target: wp.array[wp.vec3],  # [N * H] ... at its end
    handles: int,
    alpha: float,
    inv_dt: float,
    mask: wp.array[wp.int32],  # [N] worlds to move
    x: wp.array[wp.vec3],
    v: wp.array[wp.vec3],
):
    k = wp.tid()
    per_world = local.shape[0]
    w = k / per_world
    e = k % per_world
    if mask[w] == 0:
        return
    h = w * handles + handle_of[e]
    p = prev[h] + (target[h] - prev[h]) * alpha
    i = particles[k]
    xn = p + local[e]
    v[i] = (xn - x[i]) * inv_dt
    x[i] = xn


@wp.kernel
def set_body_targets(
    prev: wp.array[wp.float32],  # [N * 3] actuator targets (x, z, angle) at the start of the control step
    target: wp.array[wp.float32],  # [N * 3] ... at its end
    alpha: float,
    inv_control_dt: float,
    mask: wp.array[wp.int32],
    target_q: wp.array[wp.float32],  # Control.joint_target_q
    target_qd: wp.array[wp.float32],  # Control.joint_target_qd
):
    k = wp.tid()
    if mask[k / 3] == 0:
        return
    target_q[k] = prev[k] + (target[k] - prev[k]) * alpha
    target_qd[k] = (target[k] - prev[k]) * inv_control_dt


@wp.kernel
def world_health(
    fluid: wp.array[wp.int32],
    fluid_per_world: int,
    flags: wp.array[wp.int32],
    x: wp.array[wp.vec3],
    v: wp.array[wp.vec3],
    density: wp.array[float],
    rest_density: wp.array[float],
    bad: wp.array[wp.int32],  # [N] non-finite seen
    speed: wp.array[float],  # [N] largest speed
    ratio: wp.array[float],  # [N] largest density ratio
):
    k = wp.tid()
    i = fluid[k]
    w = k / fluid_per_world
    if (flags[i] & 1) == 0:
        return
    xi = x[i]
    vi = v[i]
    ok = wp.isfinite(xi[0]) and wp.isfinite(xi[1]) and wp.isfinite(xi[2])
    ok = ok and wp.isfinite(vi[0]) and wp.isfinite(vi[1]) and wp.isfinite(vi[2]) and wp.isfinite(density[i])
    if not ok:
        bad[w] = 1
        return
    wp.atomic_max(speed, w, wp.length(vi))
    wp.atomic_max(ratio, w, density[i] / rest_density[i])


@wp.kernel
def cloth_health(
    cloth: wp.array[wp.int32],
    cloth_per_world: int,
    x: wp.array[wp.vec3],
    v: wp.array[wp.vec3],
    bad: wp.array[wp.int32],
    speed: wp.array[float],
):
    k = wp.tid()
    i = cloth[k]
    w = k / cloth_per_world
    xi = x[i]
    vi = v[i]
    ok = wp.isfinite(xi[0]) and wp.isfinite(xi[1]) and wp.isfinite(xi[2])
    ok = ok and wp.isfinite(vi[0]) and wp.isfinite(vi[1]) and wp.isfinite(vi[2])
    if not ok:
        bad[w] = 1
        return
    wp.atomic_max(speed, w, wp.length(vi))


@wp.kernel
def gather_points(
    ids: wp.array[wp.int32],  # [N * K] global particle indices
    flags: wp.array[wp.int32],
    x: wp.array[wp.vec3],
    fill: wp.vec3,
    out: wp.array[wp.vec3],
):
    k = wp.tid()
    i = ids[k]
    if (flags[i] & 1) != 0:
        out[k] = x[i]
    else:
        out[k] = fill


@wp.kernel
def reset_particles(
    mask: wp.array[wp.int32],  # [N]
    world: wp.array[wp.int32],
    q0: wp.array[wp.vec3],
    qd0: wp.array[wp.vec3],
    flags0: wp.array[wp.int32],
    rest_density: wp.array[float],
    shift: wp.array[wp.vec3],  # [N] offset of the world's fluid
    x: wp.array[wp.vec3],
    v: wp.array[wp.vec3],
    flags: wp.array[wp.int32],
    density: wp.array[float],
    pressure: wp.array[float],
):
    i = wp.tid()
    w = world[i]
    if w < 0 or mask[w] == 0:
        return
    x[i] = q0[i]
    if rest_density[i] > 0.0:
        x[i] = q0[i] + shift[w]
    v[i] = qd0[i]
    flags[i] = flags0[i]
    density[i] = 0.0
    pressure[i] = 0.0


# ---------------------------------------------------------------------------------------------------- building
@dataclass
class WorldBuilder:
    """What a task adds to one world; ``builder`` is a Newton ``ModelBuilder`` for that world alone."""

    builder: newton.ModelBuilder
    spacing: float
    fluid: list[int] = field(default_factory=list)
    emitter: Emitter | None = None
    cloth: list[int] = field(default_factory=list)
    cloth_shape: tuple[int, int] | None = None  # grid vertices (nx, ny), row-major
    handles: list[list[int]] = field(default_factory=list)  # handle -> cloth particle indices it holds
    handle_points: list[tuple[float, float, float]] = field(default_factory=list)
    body: int | None = None  # one actuated body (x, z, angle about y), see add_actuated_body
    body_pose: tuple[float, float, float] = (0.0, 0.0, 0.0)
    boxes: list[tuple[str, tuple, tuple]] = field(default_factory=list)  # static/body boxes to draw: name, c, h

    def add_actuated_body(self, pose, stiffness: tuple[float, float], damping: tuple[float, float],
                          label: str = "body") -> int:
        """A body on a joint to the world with three driven degrees of freedom -- x, z (linear) and the angle
        about y -- each with a MuJoCo position-velocity actuator (``stiffness``/``damping``: linear [N/m,
        N s/m], angular [N m/rad, N m s/rad]) that tracks the commanded pose. The body starts at ``pose``
        (x, z, angle); add its shapes (which give its mass) to the returned body index."""
        x0, z0, a0 = (float(v) for v in pose)
        b = self.builder
        body = b.add_link(xform=wp.transform(wp.vec3(x0, 0.0, z0), wp.quat_from_axis_angle(wp.vec3(0.0, 1.0, 0.0),
                                                                                           a0)), label=label)
        mode = newton.JointTargetMode.POSITION_VELOCITY

        def axis(a, q0, ke, kd):
            return newton.ModelBuilder.JointDofConfig(axis=a, target_q=q0, target_ke=ke, target_kd=kd,
                                                      actuator_mode=mode, armature=1.0e-3)

        (ke_lin, ke_rot), (kd_lin, kd_rot) = stiffness, damping
        joint = b.add_joint_d6(-1, body, linear_axes=[axis(newton.Axis.X, x0, ke_lin, kd_lin),
                                                      axis(newton.Axis.Z, z0, ke_lin, kd_lin)],
                               angular_axes=[axis(newton.Axis.Y, a0, ke_rot, kd_rot)], label=f"{label}_joint")
        b.add_articulation([joint], label=f"{label}_articulation")
        start = b.joint_q_start[joint]
        b.joint_q[start:start + 3] = [x0, z0, a0]
        self.body = body
        self.body_pose = (x0, z0, a0)
        return body

    def add_fluid_lattice(self, lower, upper, density: float = 1000.0) -> range:
        r = add_fluid_block(self.builder, lower, upper, self.spacing, density=density)
        self.fluid.extend(r)
        return r

    def add_emitter(self, origin, velocity, radius: float, duration: float, start: float = 0.0,
                    density: float = 1000.0) -> Emitter:
        """A round nozzle at ``origin`` shooting ``velocity`` for ``duration`` s (particles pre-allocated, a
        lattice point on the nozzle's centre; :func:`sphere_newton.scene.add_emitter`)."""
        e = add_emitter(self.builder, origin, velocity, radius, self.spacing, duration, start=start, density=density,
                        centred=True)
        self.fluid.extend(range(e.first, e.first + e.count))
        self.emitter = e
        return e

    def add_cloth(self, center, size: tuple[float, float], cells: tuple[int, int], areal_density: float,
                  radius: float) -> list[int]:
        """A horizontal cloth grid of ``cells`` (nx, ny) centred at ``center``; returns its particle indices."""
        b = self.builder
        nx, ny = cells
        cx, cy = size[0] / nx, size[1] / ny
        first = b.particle_count
        mass = areal_density * cx * cy
        b.add_cloth_grid(pos=wp.vec3(center[0] - 0.5 * size[0], center[1] - 0.5 * size[1], center[2]),
                         rot=wp.quat_identity(), vel=wp.vec3(0.0), dim_x=nx, dim_y=ny, cell_x=cx, cell_y=cy,
                         mass=mass, particle_radius=radius)
        ids = list(range(first, b.particle_count))
        self.cloth.extend(ids)
        self.cloth_shape = (nx + 1, ny + 1)
        return ids

    def relax_cloth(self, config: ClothConfig, seconds: float = 1.0, dt: float = 1.0 / 400.0) -> None:
        """Let the cloth hang from its handles (alone, under gravity, with extra damping) for ``seconds`` and
        make where it comes to rest its initial state: a cloth whose start shape is not its rest shape then
        starts in equilibrium instead of snapping."""
        tmp = newton.ModelBuilder(up_axis=newton.Axis.Z, gravity=(0.0, 0.0, -9.81))
        SolverSPH.register_custom_attributes(tmp)
        tmp.add_builder(self.builder)
        model = tmp.finalize(device="cpu")
        solver = SolverClothXPBD(model, config.replace(damping=max(config.damping, 20.0)))
        state = model.state()
        for _ in range(int(round(seconds / dt))):
            solver.step(state, state, None, None, dt)
        q = state.particle_q.numpy()
        for i in self.cloth:
            self.builder.particle_q[i] = tuple(float(a) for a in q[i])

    def add_handle(self, particles: list[int]) -> int:
        """Make ``particles`` (cloth) one kinematic handle: massless for the cloth solver, moved by actions.
        The handle's point is their mean position."""
        b = self.builder
        for i in particles:
            b.particle_mass[i] = 0.0
        pts = np.array([b.particle_q[i] for i in particles], np.float64)
        self.handles.append(list(particles))
        self.handle_points.append(tuple(float(a) for a in pts.mean(axis=0)))
        return len(self.handles) - 1


@dataclass
class Health:
    """Per-world health after a control step."""

    bad: np.ndarray  # [N] bool: the world was reset because it diverged
    cause: list[str]  # per world: "" or why
    fluid_speed: np.ndarray  # [N] largest fluid speed [m/s]
    density_ratio: np.ndarray  # [N] largest density ratio rho / rho0
    solver_flag: bool  # the fluid solver's model-wide divergence flag fired this control step


class BatchedSim:
    """``num_worlds`` copies of one world in one Newton model, stepped together (see the module docstring).

    Args:
        build_world: ``fn(world: WorldBuilder) -> None`` adding one world's content.
        num_worlds: Number of worlds.
        spacing: Fluid particle spacing [m].
        control_dt: Simulated time per :meth:`step` [s].
        substeps: Fixed substeps per control step (fluid, cloth and contact each take one per substep).
        fluid_config: ``SPHConfig`` (``adaptive_dt`` is turned off: every world steps the same fixed substep,
            so no world's CFL limit shortens another's steps; worlds still share the pressure solver's stopping
            test, which is over all fluid particles, so a world's result depends on the others' within the
            solver's tolerance).
        cloth_config: ``ClothConfig`` for the cloth (if the world has one).
        contact_iterations: Jacobi iterations of the fluid-cloth contact (``FluidClothCoupling``) per substep.
        max_speed: A world whose fluid is faster than this [m/s] counts as diverged.
        max_cloth_speed: ... or whose cloth is faster than this [m/s] (cloth vertices are 60 x lighter than
            fluid particles here: the splitting of fluid, contact and cloth gives them brief fast jolts).
        device: Warp device.
    """

    def __init__(self, build_world, num_worlds: int, spacing: float, control_dt: float, substeps: int,
                 fluid_config: SPHConfig, cloth_config: ClothConfig | None = None,
                 contact_iterations: int = 3, max_speed: float = 10.0, max_cloth_speed: float = 50.0,
                 device=None):
        if isinstance(num_worlds, bool) or not isinstance(num_worlds, int) or num_worlds < 1:
            raise ValueError(f"num_worlds must be a positive integer; got {num_worlds!r}")
        self.num_worlds = N = num_worlds
        self.device = wp.get_device(device)
        self.control_dt = float(control_dt)
        self.substeps = int(substeps)
        self.max_speed = float(max_speed)
        self.max_cloth_speed = float(max_cloth_speed)
        self.cloth_speed = np.zeros(num_worlds, np.float32)
        wb = WorldBuilder(newton.ModelBuilder(up_axis=newton.Axis.Z, gravity=(0.0, 0.0, -9.81)), spacing)
        SolverSPH.register_custom_attributes(wb.builder)
        build_world(wb)
        self.world = wb
        main = newton.ModelBuilder(up_axis=newton.Axis.Z, gravity=(0.0, 0.0, -9.81))
        SolverSPH.register_custom_attributes(main)
        main.replicate(wb.builder, N)
        self.model = model = main.finalize(device=self.device)
        P = wb.builder.particle_count
        self.particles_per_world = P
        self.bodies_per_world = wb.builder.body_count
        pw = model.particle_world.numpy()
        if model.particle_count != N * P or not np.array_equal(pw, np.repeat(np.arange(N), P)):
            raise RuntimeError("unexpected particle layout after replicate (worlds must be contiguous)")
        dev = self.device

        def per_world(local) -> np.ndarray:
            local = np.asarray(local, np.int64)
            return (np.arange(N)[:, None] * P + local[None, :]).reshape(-1).astype(np.int32)

        self.fluid_local = np.asarray(wb.fluid, np.int32)
        self.fluid_per_world = len(self.fluid_local)
        self.fluid_ids = wp.array(per_world(self.fluid_local), dtype=wp.int32, device=dev)
        self.fluid = SolverSPH(model, fluid_config.replace(adaptive_dt=False, check_interval=2**30))
        # a fixed-dt step is one substep: run it unrolled, without the device loop (whose condition a CUDA
        # device reads back to the host each pass when not captured)
        self.fluid.fixed_substeps = 1
        self.fluid_config = self.fluid.config
        self.cloth = None
        self.cloth_per_world = len(wb.cloth)
        if wb.cloth:
            self.cloth = SolverClothXPBD(model, cloth_config or ClothConfig())
            self.cloth_local = np.asarray(wb.cloth, np.int32)
            first = self.cloth_local[0]
            if not np.array_equal(self.cloth_local, np.arange(first, first + len(wb.cloth))):
                raise RuntimeError("cloth particles must be contiguous in a world")
            self.cloth_ids = wp.array(per_world(self.cloth_local), dtype=wp.int32, device=dev)
        # handles
        self.num_handles = H = len(wb.handles)
        if H:
            hp = [i for h in wb.handles for i in h]
            handle_of = [k for k, h in enumerate(wb.handles) for _ in h]
            pts = np.array(wb.builder.particle_q, np.float64)
            local = [pts[i] - np.asarray(wb.handle_points[k]) for k, h in enumerate(wb.handles) for i in h]
            self._handle_ids = wp.array(per_world(hp), dtype=wp.int32, device=dev)
            self._handle_of = wp.array(np.asarray(handle_of, np.int32), dtype=wp.int32, device=dev)
            self._handle_local = wp.array(np.asarray(local, np.float32), dtype=wp.vec3, device=dev)
            self.handle_home = np.tile(np.asarray(wb.handle_points, np.float32), (N, 1)).reshape(N, H, 3)
            self.handle_pos = self.handle_home.copy()
            self._handle_prev = wp.array(self.handle_pos.reshape(-1, 3), dtype=wp.vec3, device=dev)
            self._handle_target = wp.array(self.handle_pos.reshape(-1, 3), dtype=wp.vec3, device=dev)
        # the actuated body (one per world): SolverMuJoCo steps it, FluidRigidCoupling gives it the fluid's force
        self.has_body = wb.body is not None
        self.rigid = None
        if self.has_body:
            if self.bodies_per_world != 1 or model.joint_coord_count != 3 * N:
                raise RuntimeError("one actuated body per world (WorldBuilder.add_actuated_body) is supported")
            self.body_home = np.tile(np.asarray(wb.body_pose, np.float32), (N, 1))
            self.body_pose = self.body_home.copy()  # the commanded pose (actuator targets at the step's end)
            self.body_start = self.body_home.copy()  # the pose a reset puts it at (home + shift)
            self._body_prev = wp.array(self.body_pose.reshape(-1), dtype=wp.float32, device=dev)
            self._body_target = wp.array(self.body_pose.reshape(-1), dtype=wp.float32, device=dev)
            # MuJoCo-Warp on every device: MuJoCo's C library (use_mujoco_cpu) simulates one world only
            self.rigid = make_rigid_solver(model, disable_contacts=True, use_mujoco_cpu=False)
        # the emitter: one nozzle in every world, on the world's own clock
        self.emitter = wb.emitter.replicate(N, P, device=dev) if wb.emitter is not None else None
        # SceneStepper runs the coupled step: two-way swept fluid-cloth contact inside every fluid substep (the
        # fluid's hook) and around each cloth step, the fluid's wrench on the body, the emitter, the clocks
        self.stepper = SceneStepper(model, fluid=self.fluid, frame_dt=self.control_dt, substeps=self.substeps,
                                    cloth=self.cloth, rigid=self.rigid,
                                    emitters=[self.emitter] if self.emitter is not None else [],
                                    contact_iterations=int(contact_iterations), world_clocks=True)
        self.coupling = self.stepper.fluid_cloth
        self.control = self.stepper.control
        self._shift = wp.zeros(N, dtype=wp.vec3, device=dev)
        if self.has_body:
            newton.eval_fk(model, self.state.joint_q, self.state.joint_qd, self.state)
        self._q0 = wp.clone(self.state.particle_q)
        self._qd0 = wp.clone(self.state.particle_qd)
        self._flags0 = wp.clone(model.particle_flags)
        self._health_bad = wp.zeros(N, dtype=wp.int32, device=dev)
        self._health_speed = wp.zeros(N, dtype=float, device=dev)
        self._health_ratio = wp.zeros(N, dtype=float, device=dev)
        self._cloth_bad = wp.zeros(N, dtype=wp.int32, device=dev)
        self._cloth_speed = wp.zeros(N, dtype=float, device=dev)
        self.steps = 0
        self.resets = np.zeros(N, np.int64)
        self.divergences = np.zeros(N, np.int64)
        self._mask = wp.zeros(N, dtype=wp.int32, device=dev)
        self._all = wp.ones(N, dtype=wp.int32, device=dev)
        self._set_kinematics(1.0)

    # ------------------------------------------------------------------ reset
    def reset_worlds(self, mask, fluid_shift=None, body_shift=None) -> None:
        """Put the worlds where ``mask`` is true back to their initial state (particles, flags, handles, body,
        emitter, clock, the fluid's per-particle warm start). ``fluid_shift`` (N x 3) offsets those worlds'
        fluid (blocks and emitter nozzle), ``body_shift`` (N x 3: x, z, angle) their body's pose."""
        mask = np.asarray(mask, bool).reshape(self.num_worlds)
        if not mask.any():
            return
        m = self._mask
        m.assign(mask.astype(np.int32))
        if fluid_shift is not None:
            shift = self._shift.numpy()
            shift[mask] = np.asarray(fluid_shift, np.float32).reshape(self.num_worlds, 3)[mask]
            self._shift.assign(shift)
        if body_shift is not None and self.has_body:
            self.body_start[mask] = self.body_home[mask] + np.asarray(body_shift, np.float32).reshape(-1, 3)[mask]
        model, state = self.model, self.state
        wp.launch(reset_particles, dim=model.particle_count,
                  inputs=[m, model.particle_world, self._q0, self._qd0, self._flags0, model.sph.rest_density,
                          self._shift, state.particle_q,
                          state.particle_qd, model.particle_flags, state.sph.density, state.sph.pressure],
                  device=self.device)
        if self.num_handles:
            self.handle_pos[mask] = self.handle_home[mask]
            for arr in (self._handle_prev, self._handle_target):
                a = arr.numpy().reshape(self.num_worlds, self.num_handles, 3)
                a[mask] = self.handle_home[mask]
                arr.assign(a.reshape(-1, 3))
        if self.has_body:
            self.body_pose[mask] = self.body_start[mask]
            for arr in (self._body_prev, self._body_target):
                a = arr.numpy().reshape(-1, 3)
                a[mask] = self.body_start[mask]
                arr.assign(a.reshape(-1))
            q = state.joint_q.numpy().reshape(-1, 3)
            qd = state.joint_qd.numpy().reshape(-1, 3)
            q[mask] = self.body_start[mask]
            qd[mask] = 0.0
            state.joint_q.assign(q.reshape(-1))
            state.joint_qd.assign(qd.reshape(-1))
            newton.eval_fk(self.model, state.joint_q, state.joint_qd, state)
        self.resets += mask
        self._set_kinematics(1.0, m)
        # clocks, emitter (its nozzle shifted with the fluid), the fluid's warm start, the contact's reference
        self.stepper.reset_worlds(mask, self._shift.numpy())

    # ------------------------------------------------------------------ stepping
    def _set_kinematics(self, alpha: float, mask: wp.array | None = None) -> None:
        """Handles (and the body's actuator targets) of the worlds in ``mask`` (all if None) to
        ``prev + alpha (target - prev)``."""
        h = self.control_dt / self.substeps
        mask = self._all if mask is None else mask
        if self.num_handles:
            wp.launch(set_handles, dim=self._handle_ids.shape[0],
                      inputs=[self._handle_ids, self._handle_of, self._handle_local, self._handle_prev,
                              self._handle_target, self.num_handles, float(alpha), 1.0 / h, mask,
                              self.state.particle_q, self.state.particle_qd], device=self.device)
        if self.has_body:
            wp.launch(set_body_targets, dim=3 * self.num_worlds,
                      inputs=[self._body_prev, self._body_target, float(alpha), 1.0 / self.control_dt, mask,
                              self.control.joint_target_q, self.control.joint_target_qd], device=self.device)

    def _fluid_flagged(self) -> bool:
        try:
            self.fluid.raise_if_diverged()
        except SimulationDivergedError:
            return True
        return False

    def _substeps(self, stop_on_flag: bool = False) -> None:
        """One control step: ``substeps`` coupled steps of the stepper, the handles and body targets moved before
        each. With ``stop_on_flag`` (diagnosis of a blow-up: one host read per substep) it stops right after the
        fluid substep in which the solver flags divergence, so the worlds can be judged as they were then (the
        fluid freezes once flagged, while cloth and bodies would go on)."""
        n = self.substeps
        self.stepper.advance(self.control_dt, n, before_step=lambda k: self._set_kinematics((k + 1) / n),
                             stop=self._fluid_flagged if stop_on_flag else None)

    @property
    def state(self) -> newton.State:
        return self.stepper.state

    @property
    def world_time(self) -> wp.array:
        """Simulated time of each world since its reset [s] (device array; :meth:`time` reads it)."""
        return self.stepper.world_time

    def _measure(self):
        for a in (self._health_bad, self._health_speed, self._health_ratio, self._cloth_bad, self._cloth_speed):
            a.zero_()
        s = self.state
        wp.launch(world_health, dim=self.fluid_ids.shape[0],
                  inputs=[self.fluid_ids, self.fluid_per_world, self.model.particle_flags, s.particle_q,
                          s.particle_qd, s.sph.density, self.model.sph.rest_density, self._health_bad,
                          self._health_speed, self._health_ratio], device=self.device)
        if self.cloth is not None:
            wp.launch(cloth_health, dim=self.cloth_ids.shape[0],
                      inputs=[self.cloth_ids, self.cloth_per_world, s.particle_q, s.particle_qd, self._cloth_bad,
                              self._cloth_speed], device=self.device)
        bad = (self._health_bad.numpy() != 0) | (self._cloth_bad.numpy() != 0)
        if self.has_body:
            bad |= ~np.all(np.isfinite(s.joint_q.numpy().reshape(self.num_worlds, -1)), axis=1)
        self.cloth_speed = self._cloth_speed.numpy()
        return bad, self._health_speed.numpy(), self._health_ratio.numpy()

    def step(self, handle_targets: np.ndarray | None = None, body_targets: np.ndarray | None = None) -> Health:
        """Advance every world one control step; handles (N x H x 3) and bodies (N x 3: x, z, angle) move
        linearly to their targets over it. Diverged worlds are reset (see the module docstring)."""
        N = self.num_worlds
        if self.num_handles:
            self._handle_prev.assign(self.handle_pos.reshape(-1, 3))
            if handle_targets is not None:
                self.handle_pos = np.asarray(handle_targets, np.float32).reshape(N, self.num_handles, 3).copy()
            self._handle_target.assign(self.handle_pos.reshape(-1, 3))
        if self.has_body:
            self._body_prev.assign(self.body_pose.reshape(-1))
            if body_targets is not None:
                self.body_pose = np.asarray(body_targets, np.float32).reshape(N, 3).copy()
            self._body_target.assign(self.body_pose.reshape(-1))
        snap = self.stepper.snapshot()
        handles_before = self.handle_pos.copy() if self.num_handles else None
        prev_before = self._handle_prev.numpy() if self.num_handles else None
        body_before = self.body_pose.copy() if self.has_body else None
        body_prev_before = self._body_prev.numpy() if self.has_body else None
        reset = np.zeros(N, bool)
        cause = [""] * N
        solver_flag = False
        for _attempt in range(N + 1):
            self._substeps()
            try:
                self.fluid.raise_if_diverged()
                fired = None
            except SimulationDivergedError as e:
                fired = e
            bad, speed, ratio = first = self._measure()
            fast = (speed > self.max_speed) | (self.cloth_speed > self.max_cloth_speed)
            if fired is None:
                for w in np.nonzero(bad | fast)[0]:
                    cause[w] = "non-finite state" if bad[w] else (
                        f"fluid speed {speed[w]:.3g} m/s above {self.max_speed:g}" if speed[w] > self.max_speed else
                        f"cloth speed {self.cloth_speed[w]:.3g} m/s above {self.max_cloth_speed:g}")
                reset |= bad | fast
                break
            # the solver's model-wide flag: roll every world back, run the step again up to the flagged substep
            # to see which world(s) blew up, reset them, roll back again and run the step for the others
            solver_flag = True
            self.stepper.restore(snap)
            self.fluid.clear_divergence()
            self._restore_targets(handles_before, prev_before, body_before, body_prev_before)
            self._substeps(stop_on_flag=True)
            bad, speed, ratio = self._measure()
            if not self._fluid_flagged():  # did not repeat: judge by the first run's end state
                bad, speed, ratio = first
            limit_speed = self.fluid_config.max_speed or self.fluid.speed_of_sound
            # how near each world is to the solver's limits: speed over the speed limit, compression over the
            # allowed compression (a world at rest scores ~0.05 on both)
            compression = (np.nan_to_num(ratio, nan=np.inf) - 1.0) / (self.fluid_config.max_density_ratio - 1.0)
            score = np.maximum(np.nan_to_num(speed, nan=np.inf) / limit_speed, compression)
            score[bad] = np.inf
            score[reset] = -np.inf
            culprit = bad | (score >= 0.5 * np.max(score[~reset])) if (~reset).any() else bad
            culprit &= ~reset
            if not culprit.any():
                culprit[int(np.argmax(score))] = True
            for w in np.nonzero(culprit)[0]:
                cause[w] = f"fluid solver: {fired.cause} (world nearest the limits)" if not bad[w] else \
                    f"fluid solver: {fired.cause} (non-finite state)"
            reset |= culprit
            self.stepper.restore(snap)
            self.fluid.clear_divergence()
            self._restore_targets(handles_before, prev_before, body_before, body_prev_before)
            self._reset_in_step(reset)
            if reset.all():
                break
        if reset.any():
            self.reset_worlds(reset)
            self.divergences += reset
        self.steps += 1
        return Health(reset, cause, speed, ratio, solver_flag)

    def _restore_targets(self, handles, handles_prev, body, body_prev) -> None:
        """The handle and body targets of the control step being repeated."""
        if self.num_handles:
            self.handle_pos = handles.copy()
            self._handle_prev.assign(handles_prev)
            self._handle_target.assign(self.handle_pos.reshape(-1, 3))
        if self.has_body:
            self.body_pose = body.copy()
            self._body_prev.assign(body_prev)
            self._body_target.assign(self.body_pose.reshape(-1))

    def _reset_in_step(self, mask: np.ndarray) -> None:
        """Reset ``mask``'s worlds before a repeated control step (the others keep their targets)."""
        self.reset_worlds(mask)
        self.resets -= mask  # counted once, by the caller

    # ------------------------------------------------------------------ reading
    def gather(self, local_ids: np.ndarray, fill=(0.0, 0.0, 0.0)) -> np.ndarray:
        """Positions (N x K x 3) of the particles with world-local indices ``local_ids`` in every world
        (inactive ones as ``fill``)."""
        N, P = self.num_worlds, self.particles_per_world
        local_ids = np.asarray(local_ids, np.int64)
        ids = (np.arange(N)[:, None] * P + local_ids[None, :]).reshape(-1).astype(np.int32)
        key = ("gather", len(local_ids), int(local_ids.sum()) if len(local_ids) else 0)
        cache = self.__dict__.setdefault("_gather_cache", {})
        if key not in cache:
            cache[key] = (wp.array(ids, dtype=wp.int32, device=self.device),
                          wp.zeros(len(ids), dtype=wp.vec3, device=self.device))
        ids_wp, out = cache[key]
        wp.launch(gather_points, dim=len(ids), inputs=[ids_wp, self.model.particle_flags, self.state.particle_q,
                                                       wp.vec3(*fill), out], device=self.device)
        return out.numpy().reshape(N, len(local_ids), 3).copy()  # on the CPU .numpy() shares the memory

    def emitted(self) -> np.ndarray:
        """Fluid particles emitted so far in each world (N)."""
        if self.emitter is None:
            return np.full(self.num_worlds, self.fluid_per_world, np.int64)
        return self.emitter.emitted_per_world()

    def time(self) -> np.ndarray:
        """Simulated time of each world since its reset [s]."""
        return self.world_time.numpy().astype(np.float64)

    def world_particles(self, w: int) -> tuple[np.ndarray, np.ndarray]:
        """Host copy of world ``w``'s particle positions and flags (for rendering and recording)."""
        P = self.particles_per_world
        q = self.state.particle_q.numpy()[w * P:(w + 1) * P].copy()
        f = self.model.particle_flags.numpy()[w * P:(w + 1) * P].copy()
        return q, f

    def body_transform(self, w: int) -> np.ndarray | None:
        if not self.has_body:
            return None
        return self.state.body_q.numpy()[w]

    def body_state(self) -> np.ndarray:
        """The body's actual pose (N x 3: x, z, angle about y; its joint coordinates), which lags the
        commanded ``body_pose`` by the actuators' response and sags under the water's weight."""
        return self.state.joint_q.numpy().reshape(self.num_worlds, 3).copy()

    def diagnostics(self) -> dict:
        d = self.fluid.diagnostics()
        out = {"fluid_iterations": d["iterations"], "fluid_density_error": d["density_error_mean"],
               "fluid_max_density_ratio": d["max_density_ratio"], "fluid_dt": self.control_dt / self.substeps,
               "fluid_cloth_contact": self.contact_backend}
        if self.coupling is not None:
            out["fluid_cloth_crossings"] = self.coupling.crossings  # model-wide, cumulative
        return out

    @property
    def contact_backend(self) -> str:
        """Which fluid-cloth contact runs: ``"coupling"`` (``FluidClothCoupling``) or ``"none"`` (no cloth)."""
        return "none" if self.cloth is None else "coupling"

# SPDX-License-Identifier: Apache-2.0
"""Two-way coupling: momentum exchange, continuous fluid-cloth contact, the stepper running only what a scene
has, and configuration errors."""

from __future__ import annotations

import numpy as np
import pytest
import warp as wp

import newton
from sphere_newton.cloth import ClothConfig, SolverClothXPBD
from sphere_newton.coupling.fluid_cloth import FluidClothCoupling
from sphere_newton.coupling.fluid_rigid import FluidRigidCoupling
from sphere_newton.coupling.stepper import SceneStepper
from sphere_newton.scene import add_fluid_block, make_scene
from sphere_newton.scene.bodies import add_free_box, make_rigid_solver
from sphere_newton.scene.emitter import add_emitter
from sphere_newton.sph import SolverSPH, SPHConfig
from sphere_newton.sph.methods import all_methods

DEVICE = "cpu"
SPACING = 0.02


def _momentum(model, state, ids, masses=None) -> np.ndarray:
    v = state.particle_qd.numpy()[ids]
    m = model.particle_mass.numpy()[ids] if masses is None else masses
    return (m[:, None] * v).sum(axis=0)


def _free_flying_model():
    """Zero gravity, no container: a fluid blob flying at a free box, another at a free (unpinned) cloth."""
    b = newton.ModelBuilder(up_axis=newton.Axis.Z, gravity=(0.0, 0.0, 0.0))
    SolverSPH.register_custom_attributes(b)
    b.begin_world()
    blob_a = add_fluid_block(b, (-0.05, -0.05, 0.0), (0.05, 0.05, 0.08), SPACING, velocity=(0.0, 0.0, 1.5))
    body = add_free_box(b, (0.0, 0.0, 0.14), (0.08, 0.08, 0.02), 400.0)
    blob_b = add_fluid_block(b, (0.45, -0.05, 0.0), (0.55, 0.05, 0.08), SPACING, velocity=(0.0, 0.0, 1.5))
    cloth_start = b.particle_count
    b.add_cloth_grid(pos=wp.vec3(0.35, -0.1, 0.13), rot=wp.quat_identity(), vel=wp.vec3(0.0), dim_x=8, dim_y=8,
                     cell_x=0.025, cell_y=0.025, mass=2.0e-3, particle_radius=0.005)
    b.end_world()
    model = b.finalize(device=DEVICE)
    fluid_ids = np.array(list(blob_a) + list(blob_b))
    cloth_ids = np.arange(cloth_start, model.particle_count)
    return model, body, fluid_ids, cloth_ids


@pytest.mark.parametrize("body_force", ["reaction", "surface"])
@pytest.mark.parametrize("method", [m.name for m in all_methods() if m.two_way_rigid])
def test_momentum_exchange_is_equal_and_opposite(method, body_force):
    """Fluid + cloth + body momentum is conserved (no external force) to 1% of what was exchanged when the body
    gets the reaction of the method's wall force (WCSPH's explicit force, DFSPH's two velocity solves, IISPH's
    relaxed pressures); the surface pressure is not the fluid's exact reaction: within
    10% (docs/coupling.md)."""
    model, body, fluid_ids, cloth_ids = _free_flying_model()
    fluid = SolverSPH(model, SPHConfig(method=method, speed_of_sound=20.0, viscosity_alpha=0.05))
    cloth = SolverClothXPBD(model, ClothConfig(damping=0.0, substeps=1, iterations=4))
    rigid = make_rigid_solver(model)
    stepper = SceneStepper(model, fluid=fluid, frame_dt=1.0 / 60.0, cloth=cloth, rigid=rigid,
                           body_force=body_force)
    mass_b = float(model.body_mass.numpy()[body])

    def totals():
        s = stepper.state
        p_body = mass_b * s.body_qd.numpy()[body][:3]
        return _momentum(model, s, fluid_ids), _momentum(model, s, cloth_ids), p_body

    f0, c0, b0 = totals()
    for _ in range(12):
        stepper.step()
    f1, c1, b1 = totals()
    exchanged_body = np.linalg.norm(b1 - b0)
    exchanged_cloth = np.linalg.norm(c1 - c0)
    # both blobs gave a real part of their momentum away (each started with about 0.12 N s upward)
    assert exchanged_body > 0.02
    assert exchanged_cloth > 0.02
    drift = np.linalg.norm((f1 + c1 + b1) - (f0 + c0 + b0))
    bound = 0.01 if body_force == "reaction" else 0.1
    assert drift <= bound * (exchanged_body + exchanged_cloth), (drift, exchanged_body, exchanged_cloth)
    assert stepper.fluid_cloth.crossings == 0


@pytest.mark.parametrize("approach_only", [False, True])
def test_one_launch_resolve_equals_one_launch_per_pass(approach_only):
    """The CPU's one-thread contact resolve (its culls, its kept contacts, its early end) gives the positions
    and contact counts of the launch-per-pass path (the CUDA one) on a blob thrown into a free cloth (with
    velocities following every correction, or only cancelling the approach)."""
    results = []
    for serial in (True, False):
        model = _free_flying_model()[0]
        fluid = SolverSPH(model, SPHConfig(method="dfsph", speed_of_sound=20.0))
        cloth = SolverClothXPBD(model, ClothConfig(damping=0.0, substeps=1, iterations=4))
        stepper = SceneStepper(model, fluid=fluid, frame_dt=1.0 / 60.0, cloth=cloth,
                               contact_approach_only=approach_only)
        stepper.fluid_cloth.serial = serial
        for _ in range(12):
            stepper.step()
        results.append((stepper.state.particle_q.numpy(), stepper.fluid_cloth.contact_count))
    assert results[0][1] == results[1][1] > 0, (results[0][1], results[1][1])
    np.testing.assert_allclose(results[0][0], results[1][0], atol=1e-6)


def test_fast_particle_does_not_tunnel_through_cloth():
    """A 10 m/s particle stepped 5 cm at a time (three times the contact distance) stays above a pinned cloth:
    the contact test sweeps the particle's path."""
    b = newton.ModelBuilder(up_axis=newton.Axis.Z, gravity=(0.0, 0.0, 0.0))
    SolverSPH.register_custom_attributes(b)
    b.begin_world()
    drop = add_fluid_block(b, (-0.01, -0.01, 0.12), (0.01, 0.01, 0.14), SPACING, velocity=(0.0, 0.0, -10.0))
    start = b.particle_count
    b.add_cloth_grid(pos=wp.vec3(-0.1, -0.1, 0.0), rot=wp.quat_identity(), vel=wp.vec3(0.0), dim_x=4, dim_y=4,
                     cell_x=0.05, cell_y=0.05, mass=1.0e-3, fix_left=True, fix_right=True, particle_radius=0.005)
    b.end_world()
    model = b.finalize(device=DEVICE)
    fluid = SolverSPH(model, SPHConfig(speed_of_sound=100.0, adaptive_dt=False, max_speed=50.0))
    cloth = SolverClothXPBD(model, ClothConfig(substeps=1, iterations=4, gravity=False))
    coupling = FluidClothCoupling(fluid, cloth)
    fluid.substep_hooks.append(coupling)
    state = model.state()
    dt = 5.0e-3
    band = cloth.config.thickness + 0.5 * SPACING
    assert 10.0 * dt > 3.0 * band
    cloth_ids = np.arange(start, model.particle_count)
    for _ in range(6):
        fluid.step(state, state, None, None, dt)
        coupling.before_cloth(state)
        cloth.step(state, state, None, None, dt)
        coupling.after_cloth(state, dt)
    x = state.particle_q.numpy()
    z_cloth = x[cloth_ids, 2].min()
    assert np.all(x[list(drop), 2] > z_cloth), (x[list(drop), 2], z_cloth)
    assert coupling.crossings == 0
    assert coupling.contact_count > 0
    assert x[cloth_ids, 2].min() < -1.0e-3  # the drop pushed the cloth down


def _launched_modules(stepper, frames=2) -> set[str]:
    names = set()
    original = wp.launch

    def spy(kernel, *args, **kwargs):
        names.add(kernel.module.name)
        return original(kernel, *args, **kwargs)

    wp.launch = spy
    try:
        for _ in range(frames):
            stepper.step()
    finally:
        wp.launch = original
    return names


def test_fluid_only_scene_launches_no_cloth_or_rigid_kernels():
    scene = make_scene("dambreak", particles=300, device=DEVICE)
    stepper = scene.stepper
    assert stepper.cloth is None and stepper.rigid is None
    assert stepper.fluid_cloth is None and stepper.fluid_rigid is None
    assert scene.fluid.substep_hooks == []
    modules = _launched_modules(stepper)
    assert any(m.startswith("sphere_newton.sph") for m in modules)
    bad = [m for m in modules if m.startswith(("sphere_newton.cloth", "sphere_newton.coupling", "newton._src.solvers"))
           and m != "sphere_newton.coupling.energy"]  # every closed scene's energy check (docs/coupling.md)
    assert bad == [], bad


def test_float_scene_runs_rigid_and_couples():
    scene = make_scene("float", particles=600, device=DEVICE)
    assert scene.rigid is not None and scene.cloth is None
    assert scene.stepper.fluid_rigid is not None and scene.stepper.fluid_cloth is None
    n0 = scene.fluid.fluid_count
    modules = _launched_modules(scene.stepper, frames=20)
    assert "sphere_newton.coupling.fluid_rigid" in modules
    assert not any(m.startswith("sphere_newton.cloth") for m in modules)
    q = scene.state.body_q.numpy()
    assert np.all(np.isfinite(q))
    assert q[2, 2] < q[0, 2]  # the 2000 kg/m^3 box sinks below the 250 kg/m^3 one
    flags = scene.model.particle_flags.numpy()
    active = int(np.sum((scene.fluid.rest_density.numpy() > 0) & (flags & int(newton.ParticleFlags.ACTIVE) != 0)))
    assert active == n0 and scene.fluid.particles_lost == 0


def test_bad_values_raise_naming_the_field():
    model, body, _, _ = _free_flying_model()
    fluid = SolverSPH(model, SPHConfig(speed_of_sound=20.0))
    cloth = SolverClothXPBD(model)
    with pytest.raises(ValueError, match="iterations"):
        FluidClothCoupling(fluid, cloth, iterations=0)
    with pytest.raises(ValueError, match="side_passes"):
        FluidClothCoupling(fluid, cloth, side_passes=0)
    with pytest.raises(ValueError, match="SPHConfig.method 'pcisph'"):
        FluidRigidCoupling(SolverSPH(model, SPHConfig(speed_of_sound=20.0, method="pcisph")))
    with pytest.raises(ValueError, match="SPHConfig.boundary 'simple'"):
        FluidRigidCoupling(SolverSPH(model, SPHConfig(speed_of_sound=20.0, boundary="simple")))
    for bad in (0.0, -1.0, float("nan"), True):
        with pytest.raises(ValueError, match="speed_window"):
            FluidRigidCoupling(fluid, speed_window=bad)
    with pytest.raises(ValueError, match="substeps"):
        SceneStepper(model, fluid=fluid, substeps=0)
    with pytest.raises(ValueError, match="body_force"):
        SceneStepper(model, fluid=fluid, body_force="pressure")
    for bad in (-1, 2.5):
        with pytest.raises(ValueError, match="fixed_cloth_substep"):
            SceneStepper(model, fluid=fluid, fixed_cloth_substep=bad)
    b = newton.ModelBuilder()
    with pytest.raises(ValueError, match="velocity"):
        add_emitter(b, (0, 0, 0), (0, 0, 0), 0.01, 0.01, 1.0)
    with pytest.raises(ValueError, match="spacing"):
        add_emitter(b, (0, 0, 0), (1, 0, 0), 0.01, -0.01, 1.0)
    with pytest.raises(ValueError, match="density"):
        add_free_box(b, (0, 0, 0), (0.1, 0.1, 0.1), -1.0)


def test_emitter_rate_can_be_changed_while_running():
    from sphere_newton.scene.emitter_rate import RateControl

    b = newton.ModelBuilder()
    e = add_emitter(b, (0.0, 0.0, 0.5), (0.0, 0.0, -1.0), 0.02, 0.01, 1.0)
    model = b.finalize(device="cpu")
    state = model.state()
    assert isinstance(e, RateControl)
    rate = e.rate
    dt = e.layer_dt
    t = 0.0
    for _ in range(10):
        e.emit(model, state, t)
        t += dt
    assert e.emitted == 10
    e.set_rate(0.5 * rate)  # half the flow: the next layer one new interval (2 dt) after the change
    for _ in range(10):
        e.emit(model, state, t)
        t += dt
    assert e.emitted == 14 and abs(e.rate - 0.5 * rate) < 1e-9 * rate
    e.set_rate(0.0)  # shut
    for _ in range(4):
        e.emit(model, state, t)
        t += dt
    assert e.emitted == 14
    active = int(((model.particle_flags.numpy() & int(newton.ParticleFlags.ACTIVE)) != 0).sum())
    assert active == 14 * e.layer_size
    with pytest.raises(ValueError, match="emitter rate"):
        e.set_rate(-1.0)


def test_steps_after_a_restore_repeat_exactly_on_water_and_cloth():
    """``SceneStepper.snapshot`` / ``restore`` on the hand-authored sheet, DFSPH water resting on its cloth: the
    frames after a restore repeat bit for bit (before 2026-12-20 they differed by 6.6 mm after 4 frames: the
    state's densities and pressures, which DFSPH's next step starts from, and the fluid's float statistics were
    not saved)."""
    from sphere_newton.scene.sheet import build_sheet

    stepper = build_sheet(200, "cpu")[2]
    for _ in range(12):  # the block has landed on the cloth
        stepper.step()
    snap = stepper.snapshot()
    runs = []
    for _ in range(2):
        for _ in range(4):
            stepper.step()
        runs.append((stepper.state.particle_q.numpy().copy(), stepper.state.particle_qd.numpy().copy()))
        stepper.restore(snap)
    assert stepper.fluid_cloth.contact_count > 0
    np.testing.assert_array_equal(runs[0][0], runs[1][0])
    np.testing.assert_array_equal(runs[0][1], runs[1][1])


@pytest.mark.parametrize("c0, follows", [(5.0, 20.0), (5.0, -20.0), (-1.0, 20.0)])
def test_the_surface_correction_leaves_out_the_part_that_follows_the_body_speed(c0, follows):
    """The passive surface correction (``passive_surface_wrench``) on one body heaving at 0.1 m/s with a period of
    0.4 s, the correction ``C = C0 + k v``. With ``k`` = 20 N s/m (a reaction that damps the body more than the
    surface force does, as measured in the buoyancy case, docs/validation.md) the part that follows the speed is
    left out: over the last second what is applied fits ``k`` within 10% of 0 and ``C0`` (5 N) within 5%. With
    ``k`` = -20 N s/m (a correction that damps) the body gets ``C`` itself. Leaving the part out never turns the
    correction around (``C0`` = -1 N: zero where ``C`` is positive), and the applied correction never does net
    positive work on the body."""
    from sphere_newton.coupling.fluid_rigid import passive_surface_wrench

    dt, window = 1.0 / 600.0, 0.5
    zero = wp.zeros(1, dtype=wp.spatial_vector, device=DEVICE)
    moments = [wp.zeros(1, dtype=wp.spatial_vector, device=DEVICE) for _ in range(4)]
    tank = wp.zeros(1, dtype=float, device=DEVICE)
    applied = wp.zeros(1, dtype=wp.spatial_vector, device=DEVICE)
    times = np.arange(int(3.0 / dt)) * dt
    speeds, corrections, work = [], [], 0.0
    for t in times:
        v = 0.1 * np.sin(2.0 * np.pi * t / 0.4)
        twist = np.zeros(6, dtype=np.float32)
        twist[2] = v
        surface = np.zeros(6, dtype=np.float32)
        surface[2] = (c0 + follows * v) * dt
        body_f = wp.zeros(1, dtype=wp.spatial_vector, device=DEVICE)
        wp.launch(passive_surface_wrench, dim=1, device=DEVICE,
                  inputs=[zero, wp.array([surface], dtype=wp.spatial_vector, device=DEVICE), zero,
                          wp.array([twist], dtype=wp.spatial_vector, device=DEVICE), 1.0 / dt, dt / window,
                          *moments, tank, applied, body_f])
        speeds.append(v)
        corrections.append(float(applied.numpy()[0][2]) / dt)
        work += corrections[-1] * v * dt
    v, c = np.array(speeds), np.array(corrections)
    raw = c0 + follows * v
    last = times > 2.0
    if c0 > 0.0 and follows > 0.0:
        k, fitted = np.polyfit(v[last], c[last], 1)
        assert abs(k) < 0.1 * follows, k
        assert abs(fitted - c0) < 0.05 * c0, fitted
    elif c0 > 0.0:
        assert np.allclose(c[last], raw[last], rtol=0.02), (c[last] - raw[last]).max()
    assert np.all(c * raw >= -1e-9), (c * raw).min()
    if c0 < 0.0:
        assert np.any(c[raw > 0.0] == 0.0)
    assert work <= 1e-9, work

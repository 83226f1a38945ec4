# SPDX-License-Identifier: Apache-2.0
"""Solver mechanics: worlds, graph capture, divergence, lost particles, colliders, Newton integration."""

import numpy as np
import pytest
import warp as wp

import newton
from sphere_newton import SimulationDivergedError, SolverSPH
from sphere_newton.scene import add_box_container, add_fluid_block, make_scene

SPACING = 0.02


def _tank_builder(offset=(0.0, 0.0, 0.0), worlds=1, velocities=None):
    b = newton.ModelBuilder()
    SolverSPH.register_custom_attributes(b)
    for w in range(worlds):
        b.begin_world()
        add_box_container(b, (0.1, 0.1, 0.15), (0.1, 0.1, 0.15))
        vel = (0.0, 0.0, 0.0) if velocities is None else velocities[w]
        add_fluid_block(b, (0.0, 0.0, 0.0), (0.1, 0.12, 0.1), SPACING, velocity=vel)
        b.end_world()
    return b


def _run(model, frames=10, dt=1.0 / 60.0, **cfg):
    solver = SolverSPH(model, **cfg)
    s0, s1 = model.state(), model.state()
    for _ in range(frames):
        solver.step(s0, s1, None, None, dt)
        s0, s1 = s1, s0
    return solver, s0


def test_fluid_falls_and_stays_in_container():
    model = _tank_builder().finalize(device="cpu")
    solver, state = _run(model, frames=20)
    x = state.particle_q.numpy()
    assert np.isfinite(x).all()
    r = 0.5 * SPACING
    assert x.min() >= 0.25 * r - 1e-6 and x[:, :2].max() <= 0.2 and x[:, 2].max() <= 0.3
    d = solver.diagnostics()
    assert d["particles_lost"] == 0 and d["fluid_particles"] == model.particle_count
    assert d["substeps"] >= 1


@pytest.mark.parametrize("variant", ["hashgrid", "cells", "tiles"])
def test_two_worlds_match_single_world_runs(variant):
    vels = [(0.0, 0.0, 0.0), (0.8, 0.0, -0.5)]
    both = _tank_builder(worlds=2, velocities=vels).finalize(device="cpu")
    # fixed dt so both runs take identical substeps
    _, s_both = _run(both, frames=8, adaptive_dt=False, dt=2.0e-3, neighbor_search=variant)
    x_both = s_both.particle_q.numpy()
    world = both.particle_world.numpy()
    for w, vel in enumerate(vels):
        single = _tank_builder(velocities=[vel]).finalize(device="cpu")
        _, s = _run(single, frames=8, adaptive_dt=False, dt=2.0e-3)
        np.testing.assert_allclose(x_both[world == w], s.particle_q.numpy(), atol=1e-5)
    # and the two worlds really differ: they did not see each other
    assert np.abs(x_both[world == 0] - x_both[world == 1]).max() > 1e-3


@pytest.mark.parametrize("method", ["wcsph", "pcisph", "dfsph", "iisph"])
def test_captured_step_equals_uncaptured(method):
    ref = make_scene("hydrostatic", particles=256, method=method, device="cpu")
    cap = make_scene("hydrostatic", particles=256, method=method, device="cpu", capture=True)
    for _ in range(3):
        ref.stepper.step()
        cap.stepper.step()
    assert cap.stepper.graph is not None
    np.testing.assert_allclose(cap.state.particle_q.numpy(), ref.state.particle_q.numpy(), atol=1e-6)
    np.testing.assert_allclose(cap.state.particle_qd.numpy(), ref.state.particle_qd.numpy(), atol=1e-5)


def test_forced_blowup_raises_and_leaves_no_nans():
    model = _tank_builder().finalize(device="cpu")
    solver = SolverSPH(model, adaptive_dt=False)
    s0, s1 = model.state(), model.state()
    with pytest.raises(SimulationDivergedError) as err:
        for _ in range(200):
            solver.step(s0, s1, None, None, 0.02)  # ~40x the stable WCSPH step
            s0, s1 = s1, s0
    assert err.value.step >= 1
    assert "density" in err.value.cause or "speed" in err.value.cause or "NaN" in err.value.cause
    assert np.isfinite(s0.particle_q.numpy()).all() and np.isfinite(s1.particle_q.numpy()).all()


def test_full_neighbor_list_raises_instead_of_dropping_neighbors():
    model = _tank_builder().finalize(device="cpu")
    solver = SolverSPH(model, max_neighbors=12)  # a lattice particle has ~30 neighbours within h = 2 l
    s0, s1 = model.state(), model.state()
    with pytest.raises(SimulationDivergedError, match="max_neighbors") as err:
        solver.step(s0, s1, None, None, 1.0 / 60.0)
    assert "neighbors" in err.value.kinds
    assert np.isfinite(s1.particle_q.numpy()).all()
    with pytest.raises(ValueError, match="max_neighbors"):
        SolverSPH(model, max_neighbors=4)


def test_time_step_collapse_is_divergence():
    model = _tank_builder().finalize(device="cpu")
    solver = SolverSPH(model, dt_min=2.0e-3)  # the WCSPH CFL step here is ~1e-4: below dt_min
    s0, s1 = model.state(), model.state()
    with pytest.raises(SimulationDivergedError, match="dt_min"):
        solver.step(s0, s1, None, None, 1.0 / 60.0)


def test_particles_leaving_domain_are_counted():
    b = newton.ModelBuilder()
    add_fluid_block(b, (0.0, 0.0, 0.0), (0.1, 0.1, 0.1), SPACING)
    model = b.finalize(device="cpu")
    n = model.particle_count
    solver, state = _run(model, frames=10, domain_lower=(-1.0, -1.0, -0.05), domain_upper=(1.0, 1.0, 1.0))
    lost = solver.particles_lost
    active = int((model.particle_flags.numpy() & int(newton.ParticleFlags.ACTIVE)).sum())
    assert lost > 0  # free fall through the domain floor
    assert active + lost == n


@pytest.mark.parametrize("shape", ["sphere", "box", "capsule", "mesh", "plane"])
def test_no_penetration_of_colliders(shape):
    b = newton.ModelBuilder()
    SolverSPH.register_custom_attributes(b)
    xf = wp.transform(wp.vec3(0.1, 0.1, 0.0), wp.quat_identity())
    if shape == "sphere":
        b.add_shape_sphere(-1, xform=xf, radius=0.08)
    elif shape == "box":
        b.add_shape_box(-1, xform=xf, hx=0.08, hy=0.08, hz=0.05)
    elif shape == "capsule":
        b.add_shape_capsule(-1, xform=xf, radius=0.05, half_height=0.04)
    elif shape == "mesh":
        mesh = newton.Mesh.create_box(0.08, 0.08, 0.05)
        b.add_shape_mesh(-1, xform=xf, mesh=mesh)
    else:
        b.add_shape_plane(-1, xform=wp.transform(wp.vec3(0.0, 0.0, 0.0), wp.quat_identity()), width=0.0, length=0.0)
    add_fluid_block(b, (0.04, 0.04, 0.12), (0.16, 0.16, 0.18), SPACING)
    model = b.finalize(device="cpu")
    solver, state = _run(model, frames=15, domain_lower=(-1.0, -1.0, -1.0), domain_upper=(1.0, 1.0, 1.0))
    x = state.particle_q.numpy() - np.array([0.1, 0.1, 0.0])
    if shape == "sphere":
        d = np.linalg.norm(x, axis=1) - 0.08
    elif shape in ("box", "mesh"):
        q = np.abs(x) - np.array([0.08, 0.08, 0.05])
        d = np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0)
    elif shape == "capsule":
        z = np.clip(x[:, 2], -0.04, 0.04)
        d = np.linalg.norm(x - np.stack([0 * z, 0 * z, z], axis=1), axis=1) - 0.05
    else:
        d = state.particle_q.numpy()[:, 2]
    touched = d < 2.0 * SPACING
    active = (model.particle_flags.numpy() & 1) != 0
    assert d[active].min() >= 0.0, f"{shape}: deepest particle {d.min():.4f} m inside"
    if shape == "plane":
        assert touched.any()


def test_simple_boundary_mode_reflects_and_absorbs():
    model = _tank_builder(velocities=[(0.0, 0.0, -2.0)]).finalize(device="cpu")
    solver, state = _run(model, frames=12, boundary="simple")
    x = state.particle_q.numpy()
    assert x[:, 2].min() >= 0.5 * 0.5 * SPACING
    assert solver.particles_lost == 0


def test_registered_as_newton_solver():
    from importlib.metadata import entry_points

    names = {ep.name for ep in entry_points(group="newton.solvers")}
    assert "SolverSPH" in names
    assert issubclass(SolverSPH, newton.solvers.SolverBase)


@pytest.mark.parametrize("options", [{"kernel": "wendland_c2"}, {"viscosity": "xsph"}, {"viscosity": "none"}])
def test_kernel_and_viscosity_options_hold_a_column(options):
    scene = make_scene("hydrostatic", particles=256, device="cpu", **options)
    for _ in range(20):  # 0.5 s
        scene.stepper.step()
    d = scene.fluid.diagnostics()
    assert d["particles_lost"] == 0
    assert d["density_error_mean"] < 0.01, d  # mean compression stays small
    assert d["max_density_ratio"] < 1.03, d


def test_unrolled_captured_step_equals_unrolled_step():
    """The CUDA capture path (a fixed number of unrolled substeps), exercised on the CPU."""
    ref = make_scene("hydrostatic", particles=256, device="cpu")
    cap = make_scene("hydrostatic", particles=256, device="cpu", capture=True)
    probe = make_scene("hydrostatic", particles=256, device="cpu")
    probe.stepper.step()  # adaptive: how many substeps a frame takes
    n = probe.fluid.diagnostics()["substeps"]
    ref.fluid.fixed_substeps = cap.fluid.fixed_substeps = n + 5
    for _ in range(3):
        ref.stepper.step()
        cap.stepper.step()
    np.testing.assert_allclose(cap.state.particle_q.numpy(), ref.state.particle_q.numpy(), atol=1e-6)
    d = ref.fluid.diagnostics()
    assert d["substeps"] == n + 5 and abs(d["sim_time"] - 3 * ref.frame_dt) < 1e-6
    # too few substeps for the CFL limit is reported, not hidden
    ref.fluid.fixed_substeps = n - 3
    ref.stepper.step()
    assert ref.fluid.diagnostics()["substeps_needed"] > n - 3


@pytest.mark.parametrize("method", ["wcsph", "pcisph", "dfsph", "iisph"])
def test_neighbor_search_variants_agree(method):
    runs = {}
    for variant in ("hashgrid", "sorted", "cells", "tiles"):
        scene = make_scene("dambreak", particles=512, method=method, device="cpu", neighbor_search=variant)
        for _ in range(4):
            scene.stepper.step()
        runs[variant] = (scene.state.particle_q.numpy(), scene.state.sph.density.numpy(), scene.fluid.diagnostics())
    x0, rho0, d0 = runs["hashgrid"]
    for variant in ("sorted", "cells", "tiles"):
        x1, rho1, d1 = runs[variant]
        np.testing.assert_allclose(x1, x0, atol=1e-5)  # the same particles, in the user's order
        np.testing.assert_allclose(rho1, rho0, rtol=1e-4)
        assert d0["substeps_total"] == d1["substeps_total"]


def _sliding_layer(wall_viscosity):
    b = newton.ModelBuilder()
    add_box_container(b, (0.2, 0.05, 0.1), (0.2, 0.05, 0.1), wall_viscosity=wall_viscosity)
    add_fluid_block(b, (0.0, 0.0, 0.0), (0.1, 0.1, 0.04), SPACING, velocity=(1.0, 0.0, 0.0))
    return b.finalize(device="cpu")


def test_wall_viscosity_drags_a_sliding_layer_and_free_slip_does_not():
    # sph:wall_viscosity belongs to the pressure model (the earlier dam-break fit); noslip ignores it
    speeds = {}
    for name, visc, boundary in (("free", (0.0, 0.0, 0.0), "pressure"), ("viscous", (0.0, 0.0, 0.1), "pressure"),
                                 ("noslip_ignores", (0.0, 0.0, 0.1), "noslip")):
        model = _sliding_layer(visc)
        _, state = _run(model, frames=3, viscosity="none", boundary=boundary)
        speeds[name] = float(state.particle_qd.numpy()[:, 0].mean())
    assert speeds["free"] > 0.995  # a free-slip floor keeps the layer's momentum
    assert speeds["viscous"] < speeds["free"] - 0.02  # the viscous floor takes some of it
    assert speeds["noslip_ignores"] > speeds["viscous"] + 0.01  # the law of the wall's shear only


def test_wall_viscosity_bad_values_raise():
    b = newton.ModelBuilder()
    with pytest.raises(ValueError, match="wall_viscosity"):
        add_box_container(b, (0.0, 0.0, 0.0), (1.0, 1.0, 1.0), wall_viscosity=(2.0, 0.0, 0.0))
    from sphere_newton.scene import add_sphere_container

    SolverSPH.register_custom_attributes(b)
    add_sphere_container(b, (0.0, 0.0, 0.0), 0.5)
    add_fluid_block(b, (-0.05, -0.05, -0.05), (0.1, 0.1, 0.1), SPACING)
    model = b.finalize(device="cpu")
    model.sph.wall_viscosity.assign(np.full((1, 3), 0.1, np.float32))
    with pytest.raises(ValueError, match="box containers and planes"):
        SolverSPH(model)

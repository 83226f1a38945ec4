# SPDX-License-Identifier: Apache-2.0
"""The task-based neighbour variant (``neighbor_search="tiles"``): its task list, and that it steps exactly as
``"cells"`` (bit for bit on the CPU) and as ``"hashgrid"`` (to the variants' tolerance)."""

import numpy as np
import pytest
import warp as wp

import newton
from sphere_newton import SolverSPH, SPHConfig
from sphere_newton.scene import add_box_container, add_fluid_block, make_scene


def _dambreak(variant, method, steps=4, particles=512, width=None):
    scene = make_scene("dambreak", particles=particles, method=method, device="cpu", neighbor_search=variant)
    if width is not None:
        scene.fluid.cell_tasks.width = width
    for _ in range(steps):
        scene.stepper.step()
    return scene.state.particle_q.numpy(), scene.state.sph.density.numpy(), scene.fluid.diagnostics()


@pytest.mark.parametrize("method", ["wcsph", "dfsph", "pcisph", "iisph"])
def test_tiles_equals_cells_bit_for_bit(method):
    x0, rho0, d0 = _dambreak("cells", method)
    x1, rho1, d1 = _dambreak("tiles", method)
    np.testing.assert_array_equal(x1, x0)
    np.testing.assert_array_equal(rho1, rho0)
    assert d1 == d0  # substeps, iterations, dt, the striped statistics: all the same
    assert d1["substeps_total"] > 4  # it stepped


def test_tiles_narrow_tasks_equal_cells():
    # tasks of 3 particles: most cells span several tasks (blocks)
    x0, rho0, _ = _dambreak("cells", "wcsph", steps=2)
    x1, rho1, _ = _dambreak("tiles", "wcsph", steps=2, width=3)
    np.testing.assert_array_equal(x1, x0)
    np.testing.assert_array_equal(rho1, rho0)


def test_tiles_matches_hashgrid():
    x0, rho0, d0 = _dambreak("hashgrid", "wcsph")
    x1, rho1, d1 = _dambreak("tiles", "wcsph")
    np.testing.assert_allclose(x1, x0, atol=1e-5)
    np.testing.assert_allclose(rho1, rho0, rtol=1e-6)
    assert d1["substeps_total"] == d0["substeps_total"]


def test_tiles_with_cooperative_cpu_blocks_equals_cells():
    # Warp's experimental CPU fibers give each block its lanes, as a GPU does: 4 lanes share the staged tiles,
    # each owning every 4th particle of its task (without the option a CPU block has one lane)
    x0, rho0, _ = _dambreak("cells", "wcsph", steps=2)
    previous = wp.config.enable_cpu_blocks
    wp.config.enable_cpu_blocks = True
    try:
        scene = make_scene("dambreak", particles=512, method="wcsph", device="cpu", neighbor_search="tiles")
        scene.fluid.cell_tasks.block_dim = 4
        for _ in range(2):
            scene.stepper.step()
        x1, rho1 = scene.state.particle_q.numpy(), scene.state.sph.density.numpy()
    finally:
        wp.config.enable_cpu_blocks = previous
    np.testing.assert_array_equal(x1, x0)
    np.testing.assert_array_equal(rho1, rho0)


def _tanks(worlds, velocities):
    b = newton.ModelBuilder()
    SolverSPH.register_custom_attributes(b)
    for w in range(worlds):
        b.begin_world()
        add_box_container(b, (0.1, 0.1, 0.15), (0.1, 0.1, 0.15))
        add_fluid_block(b, (0.0, 0.0, 0.0), (0.1, 0.12, 0.1), 0.02, velocity=velocities[w])
        b.end_world()
    return b.finalize(device="cpu")


def _run(model, frames, **cfg):
    solver = SolverSPH(model, adaptive_dt=False, **cfg)
    s0, s1 = model.state(), model.state()
    for _ in range(frames):
        solver.step(s0, s1, None, None, 2.0e-3)
        s0, s1 = s1, s0
    return solver, s0


def test_tiles_two_worlds_equal_cells_and_stay_apart():
    vels = [(0.0, 0.0, 0.0), (0.8, 0.0, -0.5)]
    model = _tanks(2, vels)
    _, s_cells = _run(model, 6, neighbor_search="cells")
    solver, s_tiles = _run(model, 6, neighbor_search="tiles")
    np.testing.assert_array_equal(s_tiles.particle_q.numpy(), s_cells.particle_q.numpy())
    np.testing.assert_array_equal(s_tiles.sph.density.numpy(), s_cells.sph.density.numpy())
    x = s_tiles.particle_q.numpy()
    world = model.particle_world.numpy()
    single = _tanks(1, vels[1:])
    _, s = _run(single, 6, neighbor_search="hashgrid")
    np.testing.assert_allclose(x[world == 1], s.particle_q.numpy(), atol=1e-5)
    assert np.abs(x[world == 0] - x[world == 1]).max() > 1e-3


def test_task_list_covers_every_cell_in_block_chunks():
    model = _tanks(1, [(0.0, 0.0, 0.0)])
    solver = SolverSPH(model, neighbor_search="tiles")
    tasks = solver.cell_tasks
    tasks.width = 4  # tasks narrower than a cell's particles (about 8 at h = 2 l): several per cell
    nbs = solver.neighbors
    nbs.build(solver.params, model.particle_q, model.particle_flags, solver.rest_density, model.particle_world)
    tasks.build()
    n = model.particle_count
    keys = nbs.keys.numpy()[:n]
    count = int(tasks.scan.numpy()[n - 1])
    starts = tasks.tasks.numpy()[:count]
    assert np.all(np.diff(starts) > 0) and starts[0] == 0
    ends = np.append(starts[1:], n)
    for s, e in zip(starts, ends, strict=True):
        assert e - s <= 4 and np.all(keys[s:e] == keys[s])  # one cell, at most a block
    expected = sum(-(-c // 4) for c in np.unique(keys, return_counts=True)[1])
    assert count == expected


def test_bad_neighbor_search_names_the_field():
    with pytest.raises(ValueError, match="neighbor_search"):
        SPHConfig(neighbor_search="tile")


def test_tiles_needs_a_domain():
    b = newton.ModelBuilder()
    SolverSPH.register_custom_attributes(b)
    add_fluid_block(b, (0.0, 0.0, 0.0), (0.06, 0.06, 0.06), 0.02)
    model = b.finalize(device="cpu")
    with pytest.raises(ValueError, match="neighbor_search='tiles' needs a domain"):
        SolverSPH(model, neighbor_search="tiles", speed_of_sound=20.0)


def test_tiles_captured_step():
    runs = {}
    for variant, capture in (("cells", True), ("tiles", True), ("tiles", False)):
        scene = make_scene("hydrostatic", particles=256, method="wcsph", device="cpu", capture=capture,
                           neighbor_search=variant)
        for _ in range(3):
            scene.stepper.step()
        if capture:
            assert scene.stepper.graph is not None
        runs[variant, capture] = scene.state.particle_q.numpy()
    np.testing.assert_array_equal(runs["tiles", True], runs["cells", True])
    np.testing.assert_allclose(runs["tiles", True], runs["tiles", False], atol=1e-6)


def test_tiles_skips_inactive_particles_as_cells_does():
    runs = {}
    for variant in ("cells", "tiles"):
        model = _tanks(1, [(0.3, 0.0, 0.0)])
        flags = model.particle_flags.numpy()
        flags[::7] = 0  # every 7th particle inactive: sorted past the last cell, a task of its own
        model.particle_flags.assign(flags)
        x_start = model.particle_q.numpy()
        solver, state = _run(model, 4, neighbor_search=variant)
        inactive = len(flags[::7])  # last in the step's cell order, with empty neighbour lists
        assert solver.neighbor_list.count.numpy()[-inactive:].max() == 0
        runs[variant] = state.particle_q.numpy()
        np.testing.assert_array_equal(runs[variant][::7], x_start[::7])
    np.testing.assert_array_equal(runs["tiles"], runs["cells"])

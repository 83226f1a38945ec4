# SPDX-License-Identifier: Apache-2.0
"""DFSPH: both solvers converge, large steps hold a column, the iteration-count step control."""

import numpy as np
import pytest

from sphere_newton import SimulationDivergedError
from sphere_newton.scene import make_scene
from sphere_newton.validation import validate_hydrostatic


def test_dfsph_solvers_converge_under_tolerance():
    scene = make_scene("hydrostatic", particles=256, method="dfsph", device="cpu")
    cfg = scene.fluid.config
    for _ in range(8):
        scene.stepper.step()
        d = scene.fluid.diagnostics()
        assert d["iterations"] < cfg.dfsph_max_iterations
        assert d["pressure_solver_error"] <= cfg.dfsph_tolerance
        assert d["divergence_iterations"] < cfg.dfsph_divergence_max_iterations
        assert d["divergence_error"] <= cfg.dfsph_divergence_tolerance
        # the measured density (not the solver's prediction) holds as well
        assert d["density_error_mean"] <= 2.0 * cfg.dfsph_tolerance
    assert np.isfinite(scene.state.particle_q.numpy()).all()


def test_dfsph_holds_a_column_at_a_step_wcsph_cannot_take():
    dt = 5.0e-3
    r = validate_hydrostatic(method="dfsph", particles=256, settle_time=1.0, average_time=0.25, fixed_dt=dt)
    assert r["dt_mean"] == pytest.approx(dt)
    assert r["density_error_mean"] <= 0.001, r["density_error_mean"]
    assert r["pressure_error_l2"] <= 0.05, r["pressure_error_l2"]
    with pytest.raises(SimulationDivergedError):
        validate_hydrostatic(method="wcsph", particles=256, settle_time=1.0, average_time=0.25, fixed_dt=dt)


def test_iteration_count_shrinks_the_step():
    free = make_scene("hydrostatic", particles=256, method="dfsph", device="cpu", iteration_target=0)
    tight = make_scene("hydrostatic", particles=256, method="dfsph", device="cpu", iteration_target=4)
    for _ in range(4):
        free.stepper.step()
        tight.stepper.step()
    d_free, d_tight = free.fluid.diagnostics(), tight.fluid.diagnostics()
    assert d_free["dt"] == pytest.approx(free.fluid.config.dt_max)
    assert d_tight["dt"] < 0.75 * d_free["dt"]
    assert d_tight["substeps"] > d_free["substeps"]


def _energy(scene) -> float:
    x = scene.state.particle_q.numpy()
    v = scene.state.particle_qd.numpy()
    m = scene.model.particle_mass.numpy()
    return float(np.sum(0.5 * m * (v * v).sum(axis=1) + m * 9.81 * x[:, 2]))


@pytest.mark.parametrize("short", [1.0e-6, 1.0e-5])
def test_a_short_step_puts_no_energy_into_the_fluid(short):
    """A caller's step far below the CFL step (a lock-step piece, a user's loop) neither turns the column's
    residual compression into velocity nor over-pushes the next, longer step through the warm start."""
    scene = make_scene("dambreak", particles=512, method="dfsph", device="cpu")
    for _ in range(6):
        scene.stepper.step()
    fluid, state = scene.fluid, scene.state
    before = _energy(scene)
    fluid.step(state, state, None, None, short)  # raised "speed above the limit" (18 m/s) before
    fluid.step(state, state, None, None, scene.frame_dt)
    assert _energy(scene) <= before
    assert float(np.linalg.norm(state.particle_qd.numpy(), axis=1).max()) < 2.0  # the collapse runs at ~1.2 m/s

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

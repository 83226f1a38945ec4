# SPDX-License-Identifier: Apache-2.0
"""Every method fails cleanly: an over-large step, a density-error bound and escaping particles raise."""

import numpy as np
import pytest

import newton
from sphere_newton import SimulationDivergedError
from sphere_newton.bench.stability import run_fixed_dt
from sphere_newton.scene import add_fluid_block, make_scene


@pytest.mark.parametrize("method", ["wcsph", "pcisph", "dfsph", "iisph"])
def test_overlarge_dt_is_detected_and_raised(method):
    scene = make_scene("dambreak", particles=512, method=method, device="cpu", fixed_dt=0.02)
    with pytest.raises(SimulationDivergedError) as err:
        for _ in range(40):
            scene.stepper.step()
    assert err.value.kinds
    assert np.isfinite(scene.state.particle_q.numpy()).all()
    assert np.isfinite(scene.state.particle_qd.numpy()).all()


def test_stability_run_reports_failure_mode():
    ok = run_fixed_dt("dambreak", "wcsph", 1.0e-4, particles=512, device="cpu")
    bad = run_fixed_dt("dambreak", "wcsph", 4.0e-3, particles=512, device="cpu")
    assert ok["stable"] and ok["error"] < 0.2
    assert not bad["stable"] and bad["failure"] and "SimulationDivergedError" in bad["detection"]


def test_density_error_bound_raises():
    scene = make_scene("dambreak", particles=512, method="wcsph", device="cpu", max_density_error=1.0e-4)
    with pytest.raises(SimulationDivergedError) as err:
        for _ in range(5):
            scene.stepper.step()
    assert "density_error" in err.value.kinds


def test_escaping_particles_raise_when_bounded():
    b = newton.ModelBuilder()
    add_fluid_block(b, (0.0, 0.0, 0.0), (0.1, 0.1, 0.1), 0.02)
    model = b.finalize(device="cpu")
    from sphere_newton import SolverSPH

    solver = SolverSPH(model, domain_lower=(-1.0, -1.0, -0.05), domain_upper=(1.0, 1.0, 1.0), max_particles_lost=0)
    s0, s1 = model.state(), model.state()
    with pytest.raises(SimulationDivergedError, match="max_particles_lost") as err:
        for _ in range(10):
            solver.step(s0, s1, None, None, 1.0 / 60.0)
            s0, s1 = s1, s0
    assert err.value.kinds == ("escaped",)

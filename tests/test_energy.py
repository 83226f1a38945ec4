# SPDX-License-Identifier: Apache-2.0
"""The energy check (sphere_newton/coupling/energy.py): closed scenes never gain energy; a gain is caught."""

import numpy as np
import pytest
import warp as wp

import newton
from sphere_newton.cloth import ClothConfig, SolverClothXPBD
from sphere_newton.coupling import SceneStepper
from sphere_newton.coupling.energy import EnergyCheck
from sphere_newton.scene.scenes import make_scene
from sphere_newton.sph import SimulationDivergedError


@pytest.fixture(scope="module")
def column():
    """The hydrostatic column, 250 particles (a closed box, fluid only)."""
    return make_scene("hydrostatic", particles=256, device="cpu")


def test_start_energy_is_measured_from_the_floor(column):
    st = column.stepper
    d = st.diagnostics()
    model = column.model
    x = model.particle_q.numpy()
    m = model.particle_mass.numpy()
    # the tank's floor is z = 0: gravitational energy m g z, no motion
    expected = float(np.sum(m * 9.81 * x[:, 2]))
    assert d["energy_start"] == pytest.approx(expected, rel=1e-5)
    assert d["energy_kinetic"] == 0.0 and d["energy_bound"] == 0.01


def test_closed_column_holds_the_bound(column):
    st = column.stepper
    for _ in range(8):
        st.step()  # raises SimulationDivergedError("energy") above 1%
    d = st.diagnostics()
    assert d["energy_kinetic"] > 0.0  # the column did move (it settles under gravity)
    assert d["energy_max_gain"] < 0.01
    assert d["energy"] < d["energy_start"]


def test_injected_energy_raises_energy_error(column):
    st = column.stepper
    st.step()
    qd = st.state.particle_qd.numpy()
    qd[:, 2] += 0.5  # an outside push: every particle thrown up at 0.5 m/s (~25% of the column's energy)
    st.state.particle_qd.assign(qd)
    with pytest.raises(SimulationDivergedError, match="energy rose") as err:
        st.step()
    assert err.value.kinds == ("energy",)
    assert "world 0" in str(err.value) and "fluid_kinetic" in str(err.value)
    st.energy.bound = None  # off: the same gain passes
    st.step()
    assert not st.energy.enabled


def test_energy_bound_is_validated():
    model = make_scene("hydrostatic", particles=16, device="cpu").model
    for bad in (-0.1, float("nan"), True, "1%"):
        with pytest.raises(ValueError, match="energy_bound"):
            EnergyCheck(model, bound=bad)
    check = EnergyCheck(model, bound=0)
    assert check.bound is None and not check.enabled
    with pytest.raises(ValueError, match="energy_bound"):
        check.bound = -1


def test_scenes_with_emitters_are_not_checked():
    scene = make_scene("waterfall", particles=200, device="cpu")
    assert not scene.stepper.energy.enabled
    assert "emitters" in scene.stepper.energy.disabled_reason


def test_cloth_draped_over_a_sphere_holds_the_bound():
    """Cotton falls onto a sphere and the ground (cloth only): its strain is measured, the bound holds."""
    builder = newton.ModelBuilder(up_axis=newton.Axis.Z, gravity=(0.0, 0.0, -9.81))
    builder.add_shape_sphere(-1, xform=wp.transform(wp.vec3(0.0, 0.0, 0.1), wp.quat_identity()), radius=0.1)
    builder.add_cloth_grid(pos=wp.vec3(-0.15, -0.15, 0.25), rot=wp.quat_identity(), vel=wp.vec3(0.0), dim_x=6,
                           dim_y=6, cell_x=0.05, cell_y=0.05, mass=0.15 * 0.05**2)
    builder.add_ground_plane()
    model = builder.finalize(device="cpu")
    cloth = SolverClothXPBD(model, ClothConfig.from_material("cotton", substeps=10))
    st = SceneStepper(model, cloth=cloth)
    elastic = 0.0
    for _ in range(18):
        st.step()
        elastic = max(elastic, st.diagnostics()["energy_elastic"])
    d = st.diagnostics()
    assert d["energy_start"] == pytest.approx(49 * 0.15 * 0.05**2 * 9.81 * 0.25, rel=1e-4)  # above the ground
    assert elastic > 0.0 and d["energy_kinetic"] > 0.0
    assert d["energy_max_gain"] < 0.01


FRAMES_SHEET = 16


def sheet_scene(particles: int, fixed: bool = True) -> SceneStepper:
    """:func:`~sphere_newton.scene.sheet.build_sheet`: a 0.12 m block of water falls 5 cm onto a 12 x 12 cloth
    pinned at its corners (inextensible, 8 sweeps), in a 0.3 m box tank; ``fixed``: with the two options that
    hold its energy (24 cloth substeps a step, approach-only contacts), else with neither."""
    from sphere_newton.scene.sheet import build_sheet

    return build_sheet(particles, "cpu", fixed_cloth_substep=24 if fixed else 0, contact_approach_only=fixed)[2]


def test_water_on_a_pinned_sheet_holds_the_bound():
    """The water presses the sheet down while the lock-step piece count rises (the fluid speeds up); the sheet
    springs back. Its inextensible constraints, solved by a fixed number of sweeps, are as stiff as the cloth's
    substep is short: with ``fixed_cloth_substep`` the cloth keeps one substep length whatever the piece count,
    and with ``contact_approach_only`` a contact's position correction carries only the velocity that stops the
    approach (docs/coupling.md). Before, it gained
    energy on the rebound and threw the water out (SimulationDivergedError, 1000 particles, frame 12-13)."""
    stepper = sheet_scene(1000)
    for _ in range(FRAMES_SHEET):
        stepper.step()  # raises SimulationDivergedError (kind "energy") above the default 1% bound
    d = stepper.energy.diagnostics(stepper.state)
    assert d["energy"] <= d["energy_start"] * 1.01


def test_a_fixed_cloth_substep_count_is_kept_whatever_the_piece_count():
    """``fixed_cloth_substep=M``: M cloth substeps a coupled step while the fluid takes fewer pieces, one a piece
    when it takes more (the first frame, at the WCSPH bound)."""
    stepper = sheet_scene(200)
    cloth = stepper.cloth
    cloth.iteration_stats()  # reset
    seen = []
    for _ in range(4):
        pieces = stepper.lockstep.pieces
        stepper.step()
        substeps = cloth.iteration_stats()["substeps"]
        seen.append((pieces, substeps))
        assert substeps == max(stepper.cloth_substeps, pieces)
    assert any(p > 24 for p, _ in seen) and any(p < 24 for p, _ in seen), seen  # both cases met


def test_the_energy_error_of_a_stiffening_cloth_says_what_to_change():
    """The sheet without a fixed cloth substep (and with dx/dt contacts, which also threw particles out) raises
    the energy error, whose message names the two settings that hold it."""
    stepper = sheet_scene(1000, fixed=False)
    with pytest.raises(SimulationDivergedError, match="fixed_cloth_substep") as err:
        for _ in range(FRAMES_SHEET):
            stepper.step()
    assert "energy" in err.value.kinds and "tolerance" in str(err.value)

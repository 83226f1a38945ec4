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
    """benchmarks/bench_coupled_cost.py's sheet: a 0.12 m block of water falls 5 cm onto a 12 x 12 cloth pinned
    at its corners (inextensible, 8 sweeps, one substep a piece), in a 0.3 m box tank."""
    from sphere_newton.scene import add_fluid_block
    from sphere_newton.scene.colliders import add_box_container
    from sphere_newton.sph import SolverSPH, SPHConfig

    side = 0.12
    spacing = side / max(2, round(particles ** (1.0 / 3.0)))
    b = newton.ModelBuilder(up_axis=newton.Axis.Z)
    SolverSPH.register_custom_attributes(b)
    add_box_container(b, (0.0, 0.0, 0.2), (0.15, 0.15, 0.2))
    add_fluid_block(b, (-0.5 * side, -0.5 * side, 0.2), (0.5 * side, 0.5 * side, 0.2 + side), spacing)
    cells = 12
    first = b.particle_count
    b.add_cloth_grid(pos=wp.vec3(-0.12, -0.12, 0.15), rot=wp.quat_identity(), vel=wp.vec3(0.0), dim_x=cells,
                     dim_y=cells, cell_x=0.24 / cells, cell_y=0.24 / cells, mass=2.0e-3, particle_radius=0.004)
    for i in (first, first + cells, first + cells * (cells + 1), first + (cells + 1) ** 2 - 1):
        b.particle_mass[i] = 0.0
    model = b.finalize(device="cpu")
    fluid = SolverSPH(model, SPHConfig(method="dfsph"))
    cloth = SolverClothXPBD(model, ClothConfig(substeps=1, iterations=8))
    return SceneStepper(model, fluid=fluid, frame_dt=1.0 / 60.0, cloth=cloth, fixed_cloth_substep=fixed,
                        contact_approach_only=fixed)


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

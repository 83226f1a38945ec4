# SPDX-License-Identifier: Apache-2.0
"""The coupled scenes (waterfall, bunny, float) and short versions of the coupled validation cases."""

from __future__ import annotations

import math

import numpy as np
import pytest
import warp as wp

import newton
from sphere_newton.scene import SCENES, make_scene
from sphere_newton.sph.methods import all_methods
from sphere_newton.sph.particles import INFLOW
from sphere_newton.colliders import GEO_MESH, local_sdf
from sphere_newton.validation.buoyancy import BOX_HEIGHT, build_buoyancy, placed_in_water, run_box
from sphere_newton.validation.cloth_barrier import validate_cloth_barrier

DEVICE = "cpu"


@wp.kernel
def shape_distance(xf: wp.transform, scale: wp.vec3, mesh: wp.uint64, pts: wp.array[wp.vec3],
                   out: wp.array[float]):
    i = wp.tid()
    out[i] = local_sdf(GEO_MESH, scale, mesh, wp.transform_point(wp.transform_inverse(xf), pts[i]))


def _active_fluid(scene) -> int:
    flags = scene.model.particle_flags.numpy()
    return int(np.sum((scene.fluid.rest_density.numpy() > 0) & (flags & int(newton.ParticleFlags.ACTIVE) != 0)))


def test_coupled_scenes_are_registered():
    for name in ("waterfall", "bunny", "float"):
        assert name in SCENES


def test_waterfall_emits_on_schedule_and_keeps_every_particle():
    scene = make_scene("waterfall", particles=1200, device=DEVICE)
    assert scene.cloth is None and scene.rigid is None
    emitter = scene.stepper.emitters[0]
    assert _active_fluid(scene) == 0  # all pre-allocated, none on yet
    frames = 30
    for _ in range(frames):
        scene.stepper.step()
    t = frames * scene.frame_dt
    assert emitter.emitted == min(emitter.layers, math.floor(t / emitter.layer_dt + 1e-6) + 1)
    assert _active_fluid(scene) == emitter.emitted * emitter.layer_size
    assert scene.fluid.particles_lost == 0
    x = scene.state.particle_q.numpy()[emitter.first:emitter.first + emitter.emitted * emitter.layer_size]
    assert np.all(np.isfinite(x))
    assert x[:, 2].min() < 0.3  # the sheet has fallen past the ledge's top (0.5 m)


def test_waterfall_at_its_seed_size_leaves_the_nozzle_uncompressed():
    """At the seed's 20,000 particles (0.0142 m) the sheet slows a little as it leaves the ledge; before the
    emitter's inflow buffer the newest layers were pushed back to where the next were placed, and the Waterfall
    blew up at 0.09 s (density 1.31 rest, on an H100 and on the CPU). Eight frames carry it past that."""
    scene = make_scene("waterfall", device=DEVICE)
    assert scene.fluid.fluid_count >= 19_000  # the seed size
    worst = 0.0
    for _ in range(8):
        scene.stepper.step()
        worst = max(worst, scene.fluid.diagnostics()["max_density_ratio"])
    emitter = scene.stepper.emitters[0]
    assert emitter.emitted >= 14  # 0.133 s of a layer every 9.5 ms
    assert worst < 1.05  # a free sheet: nowhere compressed by more than the WCSPH's few per cent
    flags = scene.model.particle_flags.numpy()[emitter.first:emitter.first + emitter.emitted * emitter.layer_size]
    x = scene.state.particle_q.numpy()[emitter.first:emitter.first + emitter.emitted * emitter.layer_size]
    ahead = (x - np.asarray(emitter.origin)) @ (np.asarray(emitter.velocity) / np.linalg.norm(emitter.velocity))
    held = (flags & int(INFLOW)) != 0  # still moving at the nozzle's velocity
    assert held.any() and not held.all()
    # placed where it will be at the step's end, then flown a step: held no further than a spacing and two steps
    assert ahead[held].max() < emitter.spacing + 2.0 * np.linalg.norm(emitter.velocity) * scene.frame_dt


@pytest.mark.parametrize("approach_only", [False, True])
def test_bunny_scene_runs_two_seconds_without_crossings_penetrations_or_losses(approach_only):
    """Also with approach-only contact velocities, which left 2 crossings (frames 88 and 93) before the resolve's
    repair pass: the side passes stopped short where the cloak folds or had just swept over a particle."""
    scene = make_scene("bunny", particles=600, device=DEVICE)
    assert scene.cloth is not None and scene.stepper.fluid_cloth is not None
    scene.stepper.fluid_cloth.approach_only = approach_only
    frames = round(2.0 / scene.frame_dt)
    for _ in range(frames):
        scene.stepper.step()  # raises SimulationDivergedError on NaN or blow-up
    model = scene.model
    x = scene.state.particle_q.numpy()
    assert np.all(np.isfinite(x))
    emitter = scene.stepper.emitters[0]
    assert _active_fluid(scene) == emitter.emitted * emitter.layer_size
    assert scene.fluid.particles_lost == 0
    coupling = scene.stepper.fluid_cloth
    assert coupling.contact_count > 0  # the water did land on the cloak
    assert coupling.crossings == 0
    # nothing inside the bunny: fluid and cloak particles have positive signed distance to its mesh
    s = int(np.nonzero(model.shape_type.numpy() == int(newton.GeoType.MESH))[0][0])
    active = (model.particle_flags.numpy() & int(newton.ParticleFlags.ACTIVE)) != 0
    ids = np.nonzero(active)[0]
    pts = wp.array(x[ids], dtype=wp.vec3, device=DEVICE)
    d = wp.zeros(len(ids), dtype=float, device=DEVICE)
    wp.launch(shape_distance, dim=len(ids),
              inputs=[wp.transform(*model.shape_transform.numpy()[s]), wp.vec3(*model.shape_scale.numpy()[s]),
                      wp.uint64(int(model.shape_source_ptr.numpy()[s])), pts, d], device=DEVICE)
    assert d.numpy().min() > 0.0, d.numpy().min()
    # the cloak still hangs from its pins (its top row, massless, at cloak_top); its free flaps, thrown about by
    # the water, rise a little above that row at times (up to 1.5 cm with the mirroring walls), never far
    cloak = scene.cloth.cloth_particles.numpy()
    pins = cloak[model.particle_mass.numpy()[cloak] == 0.0]
    assert len(pins) > 0
    assert np.allclose(x[pins, 2], scene.info["cloak_top"], atol=1e-4)
    assert x[cloak, 2].max() < scene.info["cloak_top"] + 0.05


def test_cloth_barrier_short_jet():
    result = validate_cloth_barrier(device=DEVICE, duration=0.25)
    assert result["contacts"] > 0
    assert result["crossings"] == 0
    assert result["particles_lost"] == 0
    assert result["particles_emitted"] == result["particles_active"] > 100
    assert result["sag_max"] > 0.01  # the jet deflects the cloth


@pytest.mark.parametrize("method", ["wcsph", "dfsph"])
def test_buoyancy_short_light_box_floats_upright(method):
    r = run_box(500.0, spacing=0.02, duration=1.5, average=0.3, device=DEVICE, method=method)
    exact = BOX_HEIGHT * 0.5
    assert r["particles_lost"] == 0
    # with the surface body force the box is within 1.6-3.3% after 1.5 s (WCSPH, DFSPH; the reaction alone: 15.8%
    # too deep after 3 s); the sweep's boxes are 1-17% off (docs/validation.md, Buoyancy): 6% bounds this one
    assert abs(r["draft"] / exact - 1.0) < 0.06, (r["draft"], exact)
    assert r["bottom"] > 0.02
    assert r["tilt_deg_max"] < 10.0


@pytest.mark.parametrize("method", [m.name for m in all_methods() if m.two_way_rigid])
def test_a_heavy_box_settling_into_water_gains_no_energy(method):
    """A 950 kg/m^3 box sinking into water from rest (the buoyancy case, 10 frames): the energy of fluid and box
    never rises above its start (measured: its largest value -0.12% / -0.04% / -0.08%, WCSPH / DFSPH / IISPH). PCISPH,
    coupled in a variant whose predicted densities held the body's wall where it was at the substep's start, rose
    4.0% here (docs/coupling.md, Limitations)."""
    _, _, stepper, _ = build_buoyancy(950.0, 0.02, device=DEVICE, method=method)
    stepper.energy.bound = 1.0  # measure the rise here instead of raising at 1%
    gains = []
    for _ in range(10):
        stepper.step()
        gains.append(stepper.energy.diagnostics(stepper.state)["energy_gain"])
    assert max(gains) < 0.001, gains


def test_a_box_released_below_its_draft_rises_back():
    """A 470 kg/m^3 box released half a spacing below its Archimedes position (the particles where it is left
    out, the lattice a layer deeper so that the level is the floating box's) rises: after 1.5 s it is at most 0.4
    spacings too deep (measured 2026-12-21, CPU: +0.30 spacings after 1.5 s and 2 s, where the box released on the
    surface rests at +0.02; the surface correction lifts it only out of what its energy tank holds,
    docs/validation.md, Buoyancy, "Where the box starts"). Where it stops its weight lies between the wall reaction
    and the surface force (measured R / W = 0.80, S / W = 1.01): the surface force alone would lift it, the tank
    holds it (docs/validation.md, Buoyancy, "Under refinement", which cause holds a box)."""
    _, _, reached = placed_in_water(470.0, 0.02, -0.5)
    assert abs(reached + 0.5) < 0.1
    r = run_box(470.0, spacing=0.02, duration=1.5, average=0.3, device=DEVICE, start=-0.5)
    assert r["particles_lost"] == 0
    assert (r["draft"] - r["draft_exact"]) / 0.02 < 0.4, r["draft"]
    assert r["reaction_weight"] < 0.9 and r["surface_weight"] > 1.0, (r["reaction_weight"], r["surface_weight"])


def test_buoyancy_start_is_checked():
    with pytest.raises(ValueError, match="start"):
        build_buoyancy(500.0, 0.02, device=DEVICE, start="deep")
    with pytest.raises(ValueError, match="start"):
        build_buoyancy(500.0, 0.02, device=DEVICE, start=float("nan"))
    with pytest.raises(ValueError, match="start"):
        placed_in_water(950.0, 0.02, -6.0)  # the 950 kg/m^3 box six spacings below its draft: under the floor


def test_buoyancy_rejects_a_tank_too_narrow_or_water_too_shallow():
    with pytest.raises(ValueError, match="tank"):
        build_buoyancy(500.0, 0.02, device=DEVICE, tank=0.15)  # 1.5 spacings beside the 0.12 m box
    with pytest.raises(ValueError, match="depth"):
        build_buoyancy(500.0, 0.02, device=DEVICE, depth=0.06)  # shallower than the 0.08 m box


def test_cli_coupled_case_rejects_fluid_options(capsys):
    from sphere_newton.cli import main

    assert main(["validate", "buoyancy", "--method", "dfsph"]) == 2
    assert "coupled case" in capsys.readouterr().err
    assert main(["validate", "buoyancy", "--spacing", "0.03"]) == 2  # the box would be under 4 particles tall
    assert "spacing" in capsys.readouterr().err
    assert main(["validate", "hydrostatic", "--density", "500"]) == 2
    assert "buoyancy's" in capsys.readouterr().err
    assert main(["validate", "cloth_barrier", "--body-force", "reaction"]) == 2
    assert "--body-force are buoyancy's" in capsys.readouterr().err
    assert main(["scenes"]) == 0
    out = capsys.readouterr().out
    for name in ("waterfall", "bunny", "float"):
        assert name in out

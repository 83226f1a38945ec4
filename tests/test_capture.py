# SPDX-License-Identifier: Apache-2.0
"""Device-side time stepping: every scene, coupled and emitting ones included, runs captured (one graph per
frame, CPU capture) and agrees with the host-stepped run.

60 frames of a hand-authored scene with everything the capture must get right (an emitter on the device
clock pouring onto a pinned cloth, fluid-cloth lock-step) and of the shipped waterfall (emitter); the other
shipped scenes for 2 frames (Bunny, Float and the cloth-only bunny_cloak.usda 1), which is as much as CI's budget
allows (Bunny's cloth step against its 12,200-triangle mesh takes about 0.2 s on the CPU; Float's bodies step on
MuJoCo-Warp when captured)."""

from __future__ import annotations

import numpy as np
import pytest
import warp as wp

import newton
from sphere_newton.cloth import ClothConfig, SolverClothXPBD
from sphere_newton.coupling import SceneStepper
from sphere_newton.scene import load_usd, make_scene
from sphere_newton.scene.colliders import add_box_container
from sphere_newton.scene.emitter import add_emitter
from sphere_newton.sph import SolverSPH, SPHConfig

SPACING = 0.02


def _pour_onto_cloth(capture: bool, with_cloth: bool = True) -> SceneStepper:
    """A nozzle pours onto a 6 x 6 cloth pinned at its corners, in a box tank (DFSPH, lock-step); without
    the cloth solver the cloth's particles stay where they are, unstepped."""
    b = newton.ModelBuilder(up_axis=newton.Axis.Z)
    SolverSPH.register_custom_attributes(b)
    add_box_container(b, (0.0, 0.0, 0.15), (0.1, 0.1, 0.15))
    first = b.particle_count
    cells = 6
    b.add_cloth_grid(pos=wp.vec3(-0.075, -0.075, 0.1), rot=wp.quat_identity(), vel=wp.vec3(0.0), dim_x=cells,
                     dim_y=cells, cell_x=0.025, cell_y=0.025, mass=2.0e-3, particle_radius=0.004)
    for i in (first, first + cells, first + cells * (cells + 1), first + (cells + 1) ** 2 - 1):
        b.particle_mass[i] = 0.0
    emitter = add_emitter(b, (0.0, 0.0, 0.22), (0.0, 0.0, -0.8), 0.02, SPACING, 0.5, start=0.02)
    model = b.finalize(device="cpu")
    # c0 = 10 m/s (5x the jet's speed where it meets the cloth): DFSPH's first substeps, from c0, are longer
    fluid = SolverSPH(model, SPHConfig(method="dfsph", speed_of_sound=10.0))
    cloth = SolverClothXPBD(model, ClothConfig(substeps=1, iterations=4)) if with_cloth else None
    return SceneStepper(model, fluid=fluid, frame_dt=1.0 / 60.0, capture=capture, cloth=cloth, emitters=[emitter],
                        contact_iterations=2)


def _agree(ref: SceneStepper, cap: SceneStepper, frames: int) -> None:
    for _ in range(frames):
        ref.step()
        cap.step()
    assert cap.graph is not None and ref.graph is None
    np.testing.assert_allclose(cap.state.particle_q.numpy(), ref.state.particle_q.numpy(), atol=1e-5)
    np.testing.assert_allclose(cap.state.particle_qd.numpy(), ref.state.particle_qd.numpy(), atol=1e-4)
    assert np.array_equal(cap.model.particle_flags.numpy(), ref.model.particle_flags.numpy())
    if ref.rigid is not None:
        np.testing.assert_allclose(cap.state.body_q.numpy(), ref.state.body_q.numpy(), atol=1e-5)


def test_emitter_onto_cloth_captured_agrees_with_host_stepped_for_60_frames():
    ref, cap = _pour_onto_cloth(False), _pour_onto_cloth(True)
    _agree(ref, cap, 60)
    # the capture did the work: water was emitted, reached the cloth and the cloth took it (lock-step pieces)
    assert cap.emitters[0].emitted == cap.emitters[0].layers  # all out by 0.52 s
    assert cap.fluid_cloth.contact_count > 0 and cap.fluid_cloth.crossings == 0
    assert cap.lockstep.pieces >= 1 and cap.frame_substeps >= cap.lockstep.pieces
    cloth = cap.cloth.cloth_particles.numpy()
    assert cap.state.particle_q.numpy()[cloth, 2].min() < 0.1 - 1e-3  # the cloth sagged under the water


def test_waterfall_captured_agrees_with_host_stepped_for_60_frames():
    # DFSPH: a tenth of WCSPH's substeps here
    ref = make_scene("waterfall", particles=60, method="dfsph", device="cpu")
    cap = make_scene("waterfall", particles=60, method="dfsph", device="cpu", capture=True)
    _agree(ref.stepper, cap.stepper, 60)
    assert cap.stepper.emitters[0].emitted > 0


@pytest.mark.parametrize("name,particles,frames", [
    ("bunny", 100, 1), ("float", 200, 1), ("cube", 125, 2), ("sphere", 125, 2), ("dambreak", 128, 2),
    ("hydrostatic", 128, 2), ("spheric2", 200, 2),
])
def test_shipped_scene_runs_captured(name, particles, frames):
    # both built for capture (Float's bodies then step on MuJoCo-Warp, not MuJoCo's C library), one stepped
    # on the host
    # Bunny with c0 = 10 m/s (3x its fastest water): DFSPH's first substeps, from c0, are longer
    overrides = {"speed_of_sound": 10.0} if name == "bunny" else {}
    ref = make_scene(name, particles=particles, device="cpu", capture=True, **overrides)
    ref.stepper.capture = False
    cap = make_scene(name, particles=particles, device="cpu", capture=True, **overrides)
    _agree(ref.stepper, cap.stepper, frames)


def test_cloth_only_asset_runs_captured():
    ref = load_usd("bunny_cloak.usda", device="cpu")
    cap = load_usd("bunny_cloak.usda", device="cpu", capture=True)
    _agree(ref.stepper, cap.stepper, 1)


def test_emitter_rate_change_reaches_the_captured_graph():
    """A rate change between frames rewrites the schedule the graph reads: the nozzle shuts without a new
    capture."""
    cap = _pour_onto_cloth(True, with_cloth=False)
    for _ in range(3):
        cap.step()
    graph = cap.graph
    e = cap.emitters[0]
    e.set_rate(0.0)
    out = e.emitted
    for _ in range(3):
        cap.step()
    assert out > 0 and e.emitted == out and cap.graph is graph
    e.set_rate(e.layer_size * e.spacing**3 / 0.01)  # open again, a layer every 10 ms: the next one 10 ms on
    cap.step()
    cap.step()
    assert e.emitted > out and cap.graph is graph


def test_lockstep_piece_count_follows_the_cfl_bound_the_device_saw():
    from types import SimpleNamespace

    from sphere_newton.coupling.lockstep import LockStep

    fluid = SimpleNamespace(config=SPHConfig(), spacing=0.01, speed_of_sound=20.0,
                            model=SimpleNamespace(device=wp.get_device("cpu")))
    lock = LockStep(fluid, 0.02)
    assert lock.pieces == 110  # 10% above 0.02 s / (0.4 x 0.01 m / 20 m/s) = 100
    for dt_cfl, most, pieces in [(2.0e-3, 1, 11),  # the bound grew: 10 pieces needed, 11 taken
                                 (2.0e-3, 1, 11),  # the same: kept (no new capture)
                                 (2.0e-3, 2, 12),  # a piece was split on the device: one more
                                 (2.2e-3, 1, 10),  # 9.1 needed (10 with the margin): below 95% of 12, fewer
                                 (2.4e-4, 1, 92),  # 83.3 needed (91.7 with the margin): more
                                 (2.45e-4, 1, 92),  # 81.6 needed (89.8 with the margin): within 95%, kept
                                 (5.0e-3, 1, 4),   # dt_max (a cap, not a CFL bound): 4 pieces of 5 ms, no margin
                                 (4.9e-3, 1, 5),   # a CFL bound under the cap: 4.08 needed, 4.49 with the margin
                                 (0.0, 1, 5)]:     # no bound seen (no fluid stepped): kept
        lock.watch.assign(np.array([dt_cfl, most], np.float32))
        lock.update()
        assert lock.pieces == pieces, (dt_cfl, most, lock.pieces)
    # a frame of 8 coupled steps (bodies, or the USD physics scene's step) takes at least 8 pieces, and otherwise
    # as many as the fluid needs in the whole frame (not a multiple of 8)
    lock = LockStep(fluid, 0.02, min_pieces=8)
    for dt_cfl, pieces in [(4.0e-3, 8), (2.0e-3, 11), (1.6e-3, 14)]:
        lock.watch.assign(np.array([dt_cfl, 1], np.float32))
        lock.update()
        assert lock.pieces == pieces, (dt_cfl, lock.pieces)

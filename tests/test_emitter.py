# SPDX-License-Identifier: Apache-2.0
"""One emitter for scenes and envs: a replicated emitter (one nozzle in every world, each on its own clock,
device-scheduled) switches on the same particles at the same places as one host-scheduled emitter per world,
and its worlds reset on their own."""

import numpy as np
import pytest
import warp as wp

import newton
from sphere_newton.coupling import SceneStepper
from sphere_newton.scene import add_emitter
from sphere_newton.scene.usd_emitters import replicate_emitter
from sphere_newton.sph.solver import SolverSPH

WORLDS = 3


def build():
    world = newton.ModelBuilder(up_axis=newton.Axis.Z)
    SolverSPH.register_custom_attributes(world)
    world.add_particle((0.0, 0.0, -1.0), (0.0, 0.0, 0.0), 0.0)  # something before the emitter
    e = add_emitter(world, (0.0, 0.0, 0.5), (0.0, 0.0, -0.5), 0.035, 0.02, 0.3, start=0.01, centred=True)
    builder = newton.ModelBuilder(up_axis=newton.Axis.Z)
    SolverSPH.register_custom_attributes(builder)
    builder.replicate(world, WORLDS)
    return builder.finalize(device="cpu"), e, world.particle_count


def test_centred_nozzle_has_a_point_on_its_axis():
    model, e, _ = build()
    assert e.layer_size == 9  # radius 1.75 spacings: the centre, 4 neighbours, 4 diagonals
    assert np.any(np.all(np.abs(e.offsets) < 1e-7, axis=1))
    assert np.allclose(model.sph.support_radius.numpy()[1:1 + e.count], 2.0 * e.spacing)


def test_replicated_emitter_matches_one_emitter_per_world_and_resets_per_world():
    model_h, e, stride = build()
    model_b, _, _ = build()
    host = [replicate_emitter(e, w * stride) for w in range(WORLDS)]
    batched = e.replicate(WORLDS, stride, device="cpu")
    state_h, state_b = model_h.state(), model_b.state()
    clock = wp.zeros(WORLDS, dtype=float, device="cpu")
    dt = 0.013
    for k in range(12):
        for h in host:
            h.emit(model_h, state_h, k * dt + dt)
        batched.emit_worlds(model_b, state_b, clock, dt)
        clock.assign(np.full(WORLDS, (k + 1) * dt, np.float32))
        flags = model_b.particle_flags.numpy()
        assert np.array_equal(model_h.particle_flags.numpy(), flags)
        on = (flags & int(newton.ParticleFlags.ACTIVE)) != 0
        assert np.allclose(state_h.particle_q.numpy()[on], state_b.particle_q.numpy()[on], atol=1e-5)
    expected = np.array([h.emitted * h.layer_size for h in host])
    assert np.array_equal(batched.emitted_per_world(), expected) and expected[0] > 0
    # world 1 starts over with its nozzle moved; the others keep their layers
    mask = wp.array(np.array([0, 1, 0], np.int32), dtype=wp.int32, device="cpu")
    offsets = np.zeros((WORLDS, 3), np.float32)
    offsets[1] = (0.05, 0.0, 0.0)
    batched.reset_worlds(mask, offsets)
    assert batched.emitted_per_world().tolist() == [expected[0], 0, expected[2]]
    clock.assign(np.array([0.2, 0.01, 0.2], np.float32))
    batched.emit_worlds(model_b, state_b, clock, 0.0)
    first = stride + e.first  # world 1's first emitter particle: the first layer again, moved by the offset
    x = state_b.particle_q.numpy()[first:first + e.layer_size]
    assert np.allclose(x, np.asarray(e.origin) + offsets[1] + e.offsets, atol=1e-6)  # due at 0.01 = its clock: age 0


def test_stepper_runs_replicated_emitters_on_world_clocks_and_rolls_back():
    model, e, stride = build()
    batched = e.replicate(WORLDS, stride, device="cpu")
    stepper = SceneStepper(model, frame_dt=0.05, emitters=[batched], world_clocks=True)
    seen = []
    assert stepper.advance(0.05, 5, before_step=seen.append)
    assert seen == [0, 1, 2, 3, 4]
    assert np.allclose(stepper.world_time.numpy(), 0.05)
    snap = stepper.snapshot()
    emitted = batched.emitted_per_world().copy()
    stepper.advance(0.1, 4)
    assert np.all(batched.emitted_per_world() > emitted)
    stepper.restore(snap)
    assert np.array_equal(batched.emitted_per_world(), emitted) and np.allclose(stepper.world_time.numpy(), 0.05)
    stepper.reset_worlds(np.array([True, False, False]))
    assert np.allclose(stepper.world_time.numpy(), [0.0, 0.05, 0.05])
    assert batched.emitted_per_world()[0] == 0 and batched.emitted_per_world()[1] == emitted[1]


def test_inflow_length_must_be_a_length():
    world = newton.ModelBuilder(up_axis=newton.Axis.Z)
    for bad in (-0.01, float("nan"), "0.02", True):
        with pytest.raises(ValueError, match="inflow_length"):
            add_emitter(world, (0.0, 0.0, 0.5), (0.0, 0.0, -0.5), 0.035, 0.02, 0.3, inflow_length=bad)
    assert add_emitter(world, (0.0, 0.0, 0.5), (0.0, 0.0, -0.5), 0.035, 0.02, 0.3, inflow_length=0).inflow_length == 0.0

# SPDX-License-Identifier: Apache-2.0
"""Hanging chain: N links under gravity, top pinned, against the exact static stretch of XPBD compliance.

Link k (counted from the top) carries the weight of the N - k + 1 particles below it, so with compliance
alpha (stiffness 1/alpha) the total stretch is ``alpha m g N (N + 1) / 2``.
"""

from __future__ import annotations

import time

import numpy as np
import warp as wp

import newton

from ..cloth import ClothConfig, SolverClothXPBD

STRETCH_TOLERANCE = 0.01


def simulate(solver: SolverClothXPBD, state: newton.State, frames: int, dt: float, capture: bool = True,
             on_frame=None) -> float:
    """Step ``state`` in place ``frames`` times; with ``capture`` the step is replayed as a Warp graph.
    Returns the wall-clock seconds per step (graph capture excluded)."""
    device = solver.model.device
    graph = None
    if capture:
        with wp.ScopedCapture(device=device) as cap:
            solver.step(state, state, None, None, dt)
        graph = cap.graph
    wp.synchronize_device(device)
    start = time.perf_counter()
    for frame in range(frames):
        if graph is not None:
            wp.capture_launch(graph)
        else:
            solver.step(state, state, None, None, dt)
        if on_frame is not None:
            on_frame(frame, state)
    wp.synchronize_device(device)
    return (time.perf_counter() - start) / max(frames, 1)


def build_chain(points: np.ndarray, mass: float, pinned: list[int], device=None) -> newton.Model:
    """A chain of particles at ``points`` joined in order by springs (distance constraints)."""
    builder = newton.ModelBuilder(up_axis=newton.Axis.Z, gravity=(0.0, 0.0, -9.81))
    for k, p in enumerate(points):
        builder.add_particle(wp.vec3(*(float(a) for a in p)), wp.vec3(0.0), 0.0 if k in pinned else mass,
                             radius=0.001)
    for k in range(len(points) - 1):
        builder.add_spring(k, k + 1, ke=0.0, kd=0.0, control=0.0)
    return builder.finalize(device=device)


def validate_chain(
    links: int = 10, mass: float = 0.1, link_length: float = 0.1, compliance: float = 1.0e-3,
    substeps: int = 20, iterations: int = 20, damping: float = 4.0, duration: float = 4.0, dt: float = 1.0 / 60.0,
    device: str | None = None,
) -> dict:
    """Let the chain settle for ``duration`` seconds, then compare its stretch with the exact one."""
    points = np.zeros((links + 1, 3))
    points[:, 2] = 1.0 - link_length * np.arange(links + 1)
    model = build_chain(points, mass, [0], device=device)
    config = ClothConfig(substeps=substeps, iterations=iterations, stretch_compliance=compliance, damping=damping)
    solver = SolverClothXPBD(model, config)
    state = model.state()
    frames = int(round(duration / dt))
    seconds = simulate(solver, state, frames, dt)
    x = state.particle_q.numpy()
    g = float(np.linalg.norm(model.gravity.numpy()[0]))
    stretch = float(np.sum(np.linalg.norm(np.diff(x, axis=0), axis=1)) - links * link_length)
    exact = compliance * mass * g * links * (links + 1) / 2.0
    error = abs(stretch - exact) / exact
    speed = float(np.abs(state.particle_qd.numpy()).max())
    return {
        "case": "chain", "links": links, "mass": mass, "compliance": compliance, "substeps": substeps,
        "iterations": iterations, "dt": dt, "duration": duration, "damping": damping,
        "stretch_exact": exact, "stretch_simulated": stretch, "stretch_error_rel": error,
        "max_speed": speed, "seconds_per_step": seconds,
        "passed": bool(error <= STRETCH_TOLERANCE and np.all(np.isfinite(x))),
    }

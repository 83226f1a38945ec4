# SPDX-License-Identifier: Apache-2.0
"""Catenary: a chain of many short inextensible links pinned at both ends (span 1, length 1.2).

The exact sag of a uniform catenary y = a cosh(x / a) with span 1 and length 1.2 solves
``2 a sinh(1 / (2 a)) = 1.2``; sag = a (cosh(1 / (2 a)) - 1) = 0.292344.
"""

from __future__ import annotations

import math

import numpy as np

from ..cloth import ClothConfig, SolverClothXPBD
from .chain import build_chain, simulate

SAG_TOLERANCE = 0.01


def catenary_sag(span: float = 1.0, length: float = 1.2) -> float:
    """Sag of the uniform catenary of ``length`` hung between two points ``span`` apart at equal height."""
    lo, hi = 1.0e-3, 1.0e3  # 2 a sinh(span / 2a) decreases in a towards span
    for _ in range(200):
        a = math.sqrt(lo * hi)
        if 2.0 * a * math.sinh(span / (2.0 * a)) > length:
            lo = a
        else:
            hi = a
    a = math.sqrt(lo * hi)
    return a * (math.cosh(span / (2.0 * a)) - 1.0)


def validate_catenary(
    links: int = 100, span: float = 1.0, length: float = 1.2, total_mass: float = 0.1, compliance: float = 0.0,
    substeps: int = 80, iterations: int = 8, damping: float = 3.0, duration: float = 8.0, dt: float = 1.0 / 60.0,
    device: str | None = None,
) -> dict:
    """Release the chain from a V shape (two straight halves), let it settle, compare the sag."""
    if links % 2:
        raise ValueError("validate_catenary: links must be even (the lowest point is then a particle)")
    link = length / links
    half = links // 2
    depth = math.sqrt((length / 2.0) ** 2 - (span / 2.0) ** 2)
    s = np.arange(links + 1) * link
    t = np.minimum(s, length - s) / (length / 2.0)  # 0 at the pins, 1 at the middle
    points = np.zeros((links + 1, 3))
    points[:, 0] = -span / 2.0 + span * s / length
    points[:, 2] = 1.0 - depth * t
    mass = total_mass / (links - 1)
    model = build_chain(points, mass, [0, links], device=device)
    config = ClothConfig(substeps=substeps, iterations=iterations, stretch_compliance=compliance, damping=damping)
    solver = SolverClothXPBD(model, config)
    state = model.state()
    frames = int(round(duration / dt))
    seconds = simulate(solver, state, frames, dt)
    x = state.particle_q.numpy()
    sag = float(1.0 - x[half, 2])
    exact = catenary_sag(span, length)
    error = abs(sag - exact) / exact
    stretched = float(np.sum(np.linalg.norm(np.diff(x, axis=0), axis=1)) / length - 1.0)
    return {
        "case": "catenary", "links": links, "compliance": compliance, "substeps": substeps,
        "iterations": iterations, "dt": dt, "duration": duration, "damping": damping,
        "sag_exact": exact, "sag_simulated": sag, "sag_error_rel": error, "length_error_rel": stretched,
        "max_speed": float(np.abs(state.particle_qd.numpy()).max()), "seconds_per_step": seconds,
        "passed": bool(error <= SAG_TOLERANCE and np.all(np.isfinite(x))),
    }

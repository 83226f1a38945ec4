# SPDX-License-Identifier: Apache-2.0
"""Rigid bodies for coupled scenes (free boxes that float or sink) and the rigid solver that steps them."""

from __future__ import annotations

from collections.abc import Sequence

import warp as wp

import newton


def add_free_box(
    builder: newton.ModelBuilder,
    center: Sequence[float],
    half_extents: Sequence[float],
    density: float,
    label: str = "box",
) -> int:
    """A free-floating box body of ``density`` [kg/m^3] that the fluid pushes (its shape collides with
    particles and, in the rigid solver, with other shapes); returns the body index."""
    hx, hy, hz = (float(v) for v in half_extents)
    if min(hx, hy, hz) <= 0.0:
        raise ValueError(f"half_extents must be positive; got {half_extents!r}")
    if not density > 0.0:
        raise ValueError(f"density must be positive; got {density!r}")
    body = builder.add_body(xform=wp.transform(wp.vec3(*center), wp.quat_identity()), label=label)
    cfg = newton.ModelBuilder.ShapeConfig(density=float(density))
    cfg.has_particle_collision = True
    builder.add_shape_box(body, hx=hx, hy=hy, hz=hz, cfg=cfg, label=f"{label}_shape")
    return body


def add_rigid_floor(builder: newton.ModelBuilder, height: float = 0.0) -> int:
    """A ground plane for the rigid solver only (bodies land on it; the fluid's container has its own floor)."""
    cfg = newton.ModelBuilder.ShapeConfig()
    cfg.has_particle_collision = False
    return builder.add_shape_plane(
        body=-1, xform=wp.transform(wp.vec3(0.0, 0.0, float(height)), wp.quat_identity()), width=0.0, length=0.0,
        cfg=cfg, label="rigid_floor",
    )


def make_rigid_solver(model: newton.Model, **kwargs):
    """Newton's ``SolverMuJoCo`` for the model's bodies: MuJoCo-Warp on CUDA, MuJoCo's C library on CPU
    (``use_mujoco_cpu``; MuJoCo-Warp's kernels would take minutes to compile on a CPU)."""
    from newton.solvers import SolverMuJoCo

    kwargs.setdefault("use_mujoco_cpu", not model.device.is_cuda)
    return SolverMuJoCo(model, **kwargs)


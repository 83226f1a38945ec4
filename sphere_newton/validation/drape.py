# SPDX-License-Identifier: Apache-2.0
"""Drape: a square cloth dropped on a sphere or a box over the ground, counted for penetrations at rest."""

from __future__ import annotations

import numpy as np
import warp as wp

import newton

from ..cloth import ClothConfig, SolverClothXPBD
from .chain import simulate

COLLIDER_SIZE = 0.2  # sphere radius / box half extent [m]


def build_drape(collider: str = "sphere", cells: int = 12, size: float = 0.72, height: float = 0.6,
                areal_density: float = 0.15, worlds: int = 1, device=None, color: bool = False,
                **cloth_kwargs) -> newton.Model:
    """A ``size`` x ``size`` cloth grid of ``cells`` x ``cells`` quads at ``height`` above a ``collider``
    ("sphere" or "box") standing on the ground plane; ``worlds`` copies in separate Newton worlds.
    ``cloth_kwargs`` go to ``add_cloth_grid``; ``color`` colours the builder (for Newton's SolverVBD)."""
    if collider not in ("sphere", "box"):
        raise ValueError(f"collider must be 'sphere' or 'box'; got {collider!r}")
    world = newton.ModelBuilder(up_axis=newton.Axis.Z, gravity=(0.0, 0.0, -9.81))
    r = COLLIDER_SIZE
    xform = wp.transform(wp.vec3(0.0, 0.0, r), wp.quat_identity())
    if collider == "sphere":
        world.add_shape_sphere(-1, xform=xform, radius=r)
    else:
        world.add_shape_box(-1, xform=xform, hx=r, hy=r, hz=r)
    cell = size / cells
    mass = areal_density * size * size / (cells + 1) ** 2
    world.add_cloth_grid(pos=wp.vec3(-size / 2, -size / 2, height), rot=wp.quat_identity(), vel=wp.vec3(0.0),
                         dim_x=cells, dim_y=cells, cell_x=cell, cell_y=cell, mass=mass,
                         **{"particle_radius": 0.005, **cloth_kwargs})
    builder = newton.ModelBuilder(up_axis=newton.Axis.Z, gravity=(0.0, 0.0, -9.81))
    builder.add_ground_plane()
    if worlds == 1:
        builder.add_builder(world)
    else:
        builder.replicate(world, worlds, spacing=(0.0, 0.0, 0.0))
    if color:
        builder.color(include_bending=True)
    return builder.finalize(device=device)


def collider_sdf(collider: str, points: np.ndarray) -> np.ndarray:
    """Exact signed distance of the drape collider (and the ground) at ``points`` (host side, NumPy)."""
    r = COLLIDER_SIZE
    p = points - np.array([0.0, 0.0, r])
    if collider == "sphere":
        d = np.linalg.norm(p, axis=1) - r
    else:
        q = np.abs(p) - r
        d = np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0)
    return np.minimum(d, points[:, 2])


def penetrations(model: newton.Model, state: newton.State, collider: str) -> dict:
    """Vertices inside the collider or ground (SDF < 0) and triangles whose centroid is inside."""
    x = state.particle_q.numpy()
    tris = model.tri_indices.numpy().reshape(-1, 3)
    centroids = x[tris].mean(axis=1)
    d_v = collider_sdf(collider, x)
    d_t = collider_sdf(collider, centroids)
    return {"vertices_inside": int(np.sum(d_v < 0.0)), "triangles_inside": int(np.sum(d_t < 0.0)),
            "min_vertex_distance": float(d_v.min()), "min_centroid_distance": float(d_t.min()),
            "finite": bool(np.all(np.isfinite(x)))}


def validate_drape(collider: str = "sphere", duration: float = 1.5, dt: float = 1.0 / 60.0,
                   config: ClothConfig | None = None, cells: int = 12, device=None) -> dict:
    """Drop the cloth, let it rest for ``duration`` seconds; pass if nothing is inside and all is finite."""
    model = build_drape(collider, cells=cells, device=device)
    config = config or ClothConfig.from_material("cotton", substeps=10, iterations=5)
    solver = SolverClothXPBD(model, config)
    state = model.state()
    seconds = simulate(solver, state, int(round(duration / dt)), dt)
    result = {"case": f"drape_{collider}", "cells": cells, "substeps": config.substeps,
              "iterations": config.iterations, "seconds_per_step": seconds,
              "max_speed": float(np.abs(state.particle_qd.numpy()).max()), **penetrations(model, state, collider)}
    result["passed"] = bool(result["finite"] and result["vertices_inside"] == 0 and result["triangles_inside"] == 0)
    return result

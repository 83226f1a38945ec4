# SPDX-License-Identifier: Apache-2.0
"""The water surface the recorders write beside the particles: Newton's particle surface
(:class:`newton.geometry.ParticleSurface`, marching cubes over a kernel sum of the particles on a sparse grid),
with the settings ``--viewer gl`` draws it with, on any Warp device (the CPU included).

One triangle mesh per world, in world coordinates, from ``Model``/``State`` only: the active fluid particles
(``sph:rest_density > 0`` and ``ParticleFlags.ACTIVE``)."""

from __future__ import annotations

import numpy as np
import warp as wp

from .rerun import fluid_particle_mask

VOXEL_PER_SPACING = 0.5  # grid cell = half the particle spacing, as the GL viewer
KERNEL_PER_SPACING = 2.0  # kernel radius = the SPH support radius of the usual h = 2 x spacing


class FluidSurface:
    """Extracts the fluid surface of a scene, one mesh per world.

    Args:
        scene: The :class:`~sphere_newton.scene.scenes.Scene` (its fluid's ``spacing`` sets the grid).
        voxel_size: Grid cell [m] (default: half the spacing).
        smooth_iterations: Laplacian smoothing passes over the mesh (the GL viewer's 2).
    """

    def __init__(self, scene, voxel_size: float | None = None, smooth_iterations: int = 2):
        from newton.geometry import ParticleSurface  # noqa: PLC0415

        spacing = float(scene.fluid.spacing if scene.fluid is not None else scene.spacing)
        if not spacing > 0.0:
            raise ValueError("the fluid surface needs the scene's particle spacing; this scene has none")
        self.device = scene.model.device
        self.spacing = spacing
        self._surface = ParticleSurface(voxel_size=voxel_size or VOXEL_PER_SPACING * spacing,
                                        kernel_radius=KERNEL_PER_SPACING * spacing, smooth_lambda=0.5,
                                        mesh_smooth_iterations=smooth_iterations, device=self.device)
        model = scene.model
        self._world = model.particle_world.numpy() if model.particle_count else np.zeros(0, np.int32)
        self.worlds = max(1, int(model.world_count))

    def extract(self, scene) -> list[tuple[np.ndarray, np.ndarray]]:
        """``(vertices (V, 3) float32 [m], triangles (T, 3) int32)`` per world, at ``scene.state`` (empty arrays
        where a world has no fluid)."""
        mask = fluid_particle_mask(scene.model)
        q = scene.state.particle_q.numpy()
        radius = scene.model.particle_radius.numpy()
        out = []
        for w in range(self.worlds):
            sel = mask & ((self._world == w) | (self._world < 0)) if self.worlds > 1 else mask
            out.append(self._one(q[sel], radius[sel]))
        return out

    def _one(self, q: np.ndarray, radii: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        empty = (np.zeros((0, 3), np.float32), np.zeros((0, 3), np.int32))
        if len(q) == 0:
            return empty
        mesh = self._surface.extract(wp.array(q.astype(np.float32), dtype=wp.vec3, device=self.device),
                                     wp.array(radii.astype(np.float32), dtype=wp.float32, device=self.device),
                                     compute_normals=False)
        verts, indices, _ = mesh.to_arrays()
        if verts is None:
            return empty
        return verts.numpy().reshape(-1, 3).astype(np.float32), indices.numpy().reshape(-1, 3).astype(np.int32)

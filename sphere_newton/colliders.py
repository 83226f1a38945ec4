# SPDX-License-Identifier: Apache-2.0
"""Newton shapes as particle colliders, shared by the fluid (``sph/boundary.py``) and the cloth
(``cloth/collision.py``): which shapes collide with particles, their signed distance, and one gather of their
rows of ``model.shape_*`` into compact device arrays.

A collider is a shape with ``ShapeFlags.COLLIDE_PARTICLES`` of one of :data:`SUPPORTED_SHAPES`. A shape whose
``sph:container`` custom attribute is 1 holds fluid inside it (a tank); solvers that collide from outside
only leave containers out (``containers=False``). This module knows Newton, Warp and NumPy only, so both
solvers may build on it without knowing each other.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import warp as wp

import newton
from newton.geometry import sdf_box, sdf_capsule, sdf_mesh, sdf_sphere

GEO_PLANE = wp.constant(int(newton.GeoType.PLANE))
GEO_SPHERE = wp.constant(int(newton.GeoType.SPHERE))
GEO_CAPSULE = wp.constant(int(newton.GeoType.CAPSULE))
GEO_BOX = wp.constant(int(newton.GeoType.BOX))
GEO_MESH = wp.constant(int(newton.GeoType.MESH))
SUPPORTED_SHAPES = (newton.GeoType.PLANE, newton.GeoType.SPHERE, newton.GeoType.CAPSULE, newton.GeoType.BOX,
                    newton.GeoType.MESH)
"""Shape types a particle collider may have (those :func:`local_sdf` measures)."""
FAR = wp.constant(1.0e10)
"""The distance :func:`local_sdf` gives for a shape type it does not measure."""


@wp.func
def local_sdf(geo_type: int, scale: wp.vec3, source: wp.uint64, p: wp.vec3) -> float:
    """Signed distance of a solid shape in its own frame (negative inside)."""
    if geo_type == GEO_PLANE:
        return p[2]
    if geo_type == GEO_SPHERE:
        return sdf_sphere(p, scale[0])
    if geo_type == GEO_CAPSULE:
        return sdf_capsule(p, scale[0], scale[1], 2)
    if geo_type == GEO_BOX:
        return sdf_box(p, scale[0], scale[1], scale[2])
    if geo_type == GEO_MESH:
        s = wp.min(wp.min(scale[0], scale[1]), scale[2])
        return sdf_mesh(source, wp.cw_div(p, scale), 1.0e3) * s
    return FAR


@dataclass
class ColliderShapes:
    """The particle colliders of a model, gathered (:func:`gather_colliders`): row ``k`` of every array is
    shape ``indices[k]`` of the model. The device arrays hold one zero row when there is no collider (a Warp
    struct field cannot be empty); ``count`` is the true number."""

    indices: np.ndarray
    """[count] int32: the model's shape index of each collider."""
    geo_type: wp.array
    """``model.shape_type`` rows (int32)."""
    transform: wp.array
    """``model.shape_transform`` rows (shape to body, or to world for static shapes)."""
    body: wp.array
    """``model.shape_body`` rows (int32, -1 for static shapes)."""
    scale: wp.array
    """``model.shape_scale`` rows (vec3)."""
    source: wp.array
    """``model.shape_source_ptr`` rows (uint64: the mesh id of a mesh shape)."""
    world: wp.array
    """``model.shape_world`` rows (int32, -1 for shapes of every world)."""
    container: wp.array
    """``sph:container`` of each collider (int32, 0 where the model has no such attribute)."""

    @property
    def count(self) -> int:
        return len(self.indices)

    def fill(self, struct) -> None:
        """Set a solver's collider struct's ``count``, ``geo_type``, ``transform``, ``body``, ``scale``,
        ``source`` and ``world`` from these rows."""
        struct.count = self.count
        struct.geo_type = self.geo_type
        struct.transform = self.transform
        struct.body = self.body
        struct.scale = self.scale
        struct.source = self.source
        struct.world = self.world


def gather_colliders(model: newton.Model, user: str = "particles", containers: bool = True) -> ColliderShapes:
    """Gather the model's particle colliders (see the module doc) onto the model's device.

    Args:
        model: The finalized Newton model.
        user: Who collides, for the error message (``"the SPH boundary"``, ``"the cloth solver"``).
        containers: Keep shapes with ``sph:container = 1`` (the fluid lives inside them); False leaves them out.

    Raises ``ValueError`` naming the shape (label and index) for a collider of a type not in
    :data:`SUPPORTED_SHAPES`.
    """
    device = model.device
    n = model.shape_count
    flags = model.shape_flags.numpy() if n else np.zeros(0, np.int32)
    types = model.shape_type.numpy() if n else np.zeros(0, np.int32)
    container_attr = getattr(getattr(model, "sph", None), "container", None)
    container = container_attr.numpy() if container_attr is not None and n else np.zeros(n, np.int32)
    supported = {int(t) for t in SUPPORTED_SHAPES}
    keep = []
    for s in range(n):
        if not flags[s] & int(newton.ShapeFlags.COLLIDE_PARTICLES) or (not containers and container[s]):
            continue
        if int(types[s]) not in supported:
            label = model.shape_label[s] if getattr(model, "shape_label", None) else str(s)
            raise ValueError(
                f"shape {label!r} (index {s}) has type {newton.GeoType(int(types[s])).name}, which {user} cannot "
                f"collide with; supported: {', '.join(t.name for t in SUPPORTED_SHAPES)}"
            )
        keep.append(s)
    idx = np.asarray(keep, dtype=np.int32)

    def pick(values: np.ndarray, dtype) -> wp.array:
        if len(idx) == 0:
            return wp.zeros(1, dtype=dtype, device=device)
        return wp.array(values[idx], dtype=dtype, device=device)

    return ColliderShapes(
        indices=idx,
        geo_type=pick(types, wp.int32),
        transform=pick(model.shape_transform.numpy() if n else None, wp.transform),
        body=pick(model.shape_body.numpy() if n else None, wp.int32),
        scale=pick(model.shape_scale.numpy() if n else None, wp.vec3),
        source=pick(model.shape_source_ptr.numpy() if n else None, wp.uint64),
        world=pick(model.shape_world.numpy() if n else None, wp.int32),
        container=pick(container.astype(np.int32), wp.int32),
    )

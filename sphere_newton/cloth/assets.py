# SPDX-License-Identifier: Apache-2.0
"""Cloth from Wavefront .obj files: read vertices and faces, add them through ``ModelBuilder.add_cloth_mesh``."""

from __future__ import annotations

from pathlib import Path

import numpy as np

import newton

ASSET_DIR = Path(__file__).parent / "assets"
"""Small meshes shipped with the package (``square_cloth.obj``: a 1 m x 1 m sheet of 8 x 8 quads)."""


def read_obj(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (V x 3 float) and triangles (T x 3 int, 0-based) of an .obj file.

    Polygons are fan-triangulated; ``v/vt/vn`` face tokens and negative (relative) indices are accepted;
    other statements (normals, texture coordinates, groups, materials) are ignored."""
    vertices: list[list[float]] = []
    triangles: list[tuple[int, int, int]] = []
    for line_no, line in enumerate(Path(path).read_text().splitlines(), start=1):
        tokens = line.split("#", 1)[0].split()
        if not tokens:
            continue
        if tokens[0] == "v":
            if len(tokens) < 4:
                raise ValueError(f"{path}:{line_no}: a vertex needs three coordinates")
            vertices.append([float(t) for t in tokens[1:4]])
        elif tokens[0] == "f":
            face = []
            for t in tokens[1:]:
                k = int(t.split("/", 1)[0])
                face.append(k - 1 if k > 0 else len(vertices) + k)
            if len(face) < 3:
                raise ValueError(f"{path}:{line_no}: a face needs at least three vertices")
            for a in range(1, len(face) - 1):
                triangles.append((face[0], face[a], face[a + 1]))
    v = np.asarray(vertices, np.float32).reshape(-1, 3)
    f = np.asarray(triangles, np.int32).reshape(-1, 3)
    if len(f) and (f.min() < 0 or f.max() >= len(v)):
        raise ValueError(f"{path}: a face refers to a vertex that does not exist")
    return v, f


def add_cloth_obj(
    builder: newton.ModelBuilder,
    path: str | Path,
    *,
    pos=(0.0, 0.0, 0.0),
    rot=None,
    scale: float = 1.0,
    vel=(0.0, 0.0, 0.0),
    density: float = 0.15,
    **cloth_kwargs,
) -> range:
    """Add the mesh of an .obj file to ``builder`` as cloth (``add_cloth_mesh``; ``density`` per area
    [kg/m^2]). Returns the range of the new particle indices."""
    import warp as wp  # noqa: PLC0415

    vertices, faces = read_obj(path)
    start = builder.particle_count
    builder.add_cloth_mesh(
        pos=wp.vec3(*pos),
        rot=wp.quat_identity() if rot is None else rot,
        scale=scale,
        vel=wp.vec3(*vel),
        vertices=[wp.vec3(*p) for p in vertices],
        indices=faces.ravel().tolist(),
        density=density,
        **cloth_kwargs,
    )
    return range(start, builder.particle_count)

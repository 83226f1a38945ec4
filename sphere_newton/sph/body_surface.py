# SPDX-License-Identifier: Apache-2.0
"""The fluid's pressure on a body, integrated over the body's surface.

A body's force from the fluid may be read two ways (``FluidRigidCoupling(body_force=...)``): as the reaction of
the wall force each fluid particle feels (``SolverSPH.accumulate_wall_reaction``, ``"reaction"``), or as the
fluid's pressure integrated over the body's faces (``"surface"``, here). The reaction conserves momentum
exactly, but how much of the fluid's pressure it passes on depends on how far the particle layer next to a face
happens to sit from it: a box sunk from the surface onto stretched particle layers got 94% of its face
pressure, one released in a lattice 98.5%, and a free box floated 2-35% too deep (docs/validation.md,
Buoyancy). The surface integral does not depend on the layers' distance.

:class:`SurfacePoints` holds quadrature points on every body-attached collider (box faces, sphere, capsule,
triangle mesh; at most half a particle spacing apart, each with its normal into the fluid and its area; points
inside another shape of the same body are left out, so a compound body's shared faces carry nothing).
:func:`surface_pressure_impulse` extrapolates the fluid's pressure to each point as Adami et al. (2012) extrapolate
it to wall particles, a Shepard average of ``p_j + rho_j g . (x - x_j)`` over the fluid particles within the
support radius (each particle's pressure carried to the face by the hydrostatic gradient), clamps it at zero (no
suction), weights it by how full the point's fluid side is (a dry face, or one facing a gap, carries nothing) and
adds ``-p n A dt`` (force, and torque about the COM) to the body's impulse.

The fluid keeps its own wall force, so the surface force is not its exact reaction: ``FluidRigidCoupling``
gives the body the reaction ``R`` plus the correction ``S - R`` only as far as an energy tank allows (the
correction never adds energy; in full at rest; coupling/fluid_rigid.py), and the momentum the fluid and a body
exchange differs by the correction applied (measured in docs/coupling.md). Handing the difference back to the
fluid was tried and left out: spread over the particles near the body by their kernel share (the fluid beside a
box pushed down: the box oscillated), or as the fluid's wall force scaled per body (momentum matched along the
reaction, but energy rose 1.1%, above the scenes' bound, when a box was dropped on water).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import warp as wp

import newton

from .boundary import Colliders, collider_terms, shape_world_transform
from .diagnostics import F_DT, diverged
from .neighbors import grid_point
from .params import FluidParams
from .particles import FluidParticles
from .smoothing import kernel_w


@wp.struct
class SurfacePoints:
    """Quadrature points on the body-attached colliders (in each collider's own frame)."""

    count: int
    collider: wp.array[wp.int32]  # row of the solver's Colliders
    point: wp.array[wp.vec3]
    normal: wp.array[wp.vec3]  # pointing into the fluid
    area: wp.array[float]


@wp.kernel
def surface_pressure_impulse(
    params: FluidParams,
    grid: wp.uint64,
    colliders: Colliders,
    body_q: wp.array[wp.transform],
    surface: SurfacePoints,
    fp: FluidParticles,
    kappa: wp.array[float],
    gravity: wp.array[wp.vec3],
    status: wp.array[wp.int32],
    stats: wp.array[wp.float32],
    impulse: wp.array[wp.spatial_vector],
):
    """Add ``-p n A dt`` of surface point ``s`` to its body's impulse (force, torque about the COM): ``p`` the
    fluid's pressure (``kappa_j rho_j^2``, what the method applied at the walls) extrapolated to the point."""
    s = wp.tid()
    if diverged(status):
        return
    k = surface.collider[s]
    b = colliders.body[k]
    X = shape_world_transform(colliders, k, body_q)
    x = wp.transform_point(X, surface.point[s])
    n = wp.transform_vector(X, surface.normal[s])
    w = wp.max(colliders.world[k], 0)
    g = gravity[w]
    h = params.h
    num = float(0.0)
    den = float(0.0)
    query = wp.hash_grid_query(grid, grid_point(params, x, w), h)
    j = int(0)
    while wp.hash_grid_query_next(query, j):
        if fp.world[j] != w:  # the neighbour-grid tag: the world of an active fluid particle
            continue
        r = x - fp.x[j]
        r2 = wp.dot(r, r)
        if r2 >= h * h:
            continue
        rho = fp.density[j]
        vw = kernel_w(wp.sqrt(r2), h, params.kernel) * fp.mass[j] / rho
        num += vw * (kappa[j] * rho * rho + rho * wp.dot(g, r))
        den += vw
    if den <= 0.0:
        return
    # the fluid side's share of the kernel at the point, (1 - gamma); filled when den reaches half of it
    gs, gv, d, nn, sup, tan = collider_terms(colliders, k, body_q, x, h, g)
    room = wp.max(1.0 - gs, 1.0e-3)
    wet = wp.min(2.0 * den / room, 1.0)
    p = wp.max(num / den, 0.0) * wet
    f = -p * surface.area[s] * n
    dt = stats[F_DT]
    com = wp.transform_point(body_q[b], colliders.body_com[b])
    wp.atomic_add(impulse, b, wp.spatial_vector(f * dt, wp.cross(x - com, f) * dt))


# ---------------------------------------------------------------------------------------------- host: sampling
def _cells(length: float, step: float) -> int:
    """The fewest cells at most ``step`` long along ``length`` (float32 extents: 0.1 / 0.005 is 20)."""
    return max(1, math.ceil(length / step - 1.0e-6))


def box_points(half: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cell centres of every face of a box of half extents ``half``, cells at most ``step`` wide."""
    pts, nrm, area = [], [], []
    for a in range(3):
        u, v = [c for c in range(3) if c != a]
        nu, nv = (_cells(2.0 * half[c], step) for c in (u, v))
        cu = (np.arange(nu) + 0.5) / nu * 2.0 * half[u] - half[u]
        cv = (np.arange(nv) + 0.5) / nv * 2.0 * half[v] - half[v]
        gu, gv = np.meshgrid(cu, cv, indexing="ij")
        for sign in (1.0, -1.0):
            p = np.zeros((nu * nv, 3))
            p[:, a] = sign * half[a]
            p[:, u] = gu.ravel()
            p[:, v] = gv.ravel()
            n = np.zeros_like(p)
            n[:, a] = sign
            pts.append(p)
            nrm.append(n)
            area.append(np.full(nu * nv, 4.0 * half[u] * half[v] / (nu * nv)))
    return np.concatenate(pts), np.concatenate(nrm), np.concatenate(area)


def _fibonacci(count: int) -> np.ndarray:
    k = np.arange(count) + 0.5
    z = 1.0 - 2.0 * k / count
    phi = k * math.pi * (3.0 - math.sqrt(5.0))
    r = np.sqrt(1.0 - z * z)
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


def sphere_points(radius: float, step: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A Fibonacci lattice on a sphere, about ``step`` apart."""
    count = max(12, math.ceil(4.0 * math.pi * radius * radius / (step * step)))
    n = _fibonacci(count)
    return radius * n, n, np.full(count, 4.0 * math.pi * radius * radius / count)


def capsule_points(radius: float, half_height: float, step: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A capsule along z (Newton's): its cylinder on an angle x height grid, its caps from a sphere's lattice."""
    p, n, a = sphere_points(radius, step)
    p = p + np.sign(n[:, 2:3] + 1.0e-12) * np.array([0.0, 0.0, half_height])
    if half_height <= 0.0:
        return p, n, a
    nt = max(6, _cells(2.0 * math.pi * radius, step))
    nz = _cells(2.0 * half_height, step)
    t = (np.arange(nt) + 0.5) / nt * 2.0 * math.pi
    z = (np.arange(nz) + 0.5) / nz * 2.0 * half_height - half_height
    gt, gz = np.meshgrid(t, z, indexing="ij")
    cn = np.stack([np.cos(gt.ravel()), np.sin(gt.ravel()), np.zeros(nt * nz)], axis=1)
    cp = radius * cn + np.stack([np.zeros(nt * nz), np.zeros(nt * nz), gz.ravel()], axis=1)
    ca = np.full(nt * nz, 2.0 * math.pi * radius * 2.0 * half_height / (nt * nz))
    return np.concatenate([p, cp]), np.concatenate([n, cn]), np.concatenate([a, ca])


def mesh_points(vertices: np.ndarray, triangles: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every triangle cut into ``m^2`` equal triangles (edges at most ``step``), their centroids; the normal from
    the winding (outward for a closed mesh wound as Newton's)."""
    pts, nrm, area = [], [], []
    for tri in triangles.reshape(-1, 3):
        a, b, c = vertices[tri[0]], vertices[tri[1]], vertices[tri[2]]
        cross = np.cross(b - a, c - a)
        twice = float(np.linalg.norm(cross))
        if twice <= 0.0:
            continue
        m = _cells(max(np.linalg.norm(b - a), np.linalg.norm(c - a), np.linalg.norm(c - b)), step)
        bary = [((i + 1.0 / 3.0) / m, (j + 1.0 / 3.0) / m) for i in range(m) for j in range(m - i)]
        bary += [((i + 2.0 / 3.0) / m, (j + 2.0 / 3.0) / m) for i in range(m) for j in range(m - i - 1)]
        uv = np.asarray(bary)
        pts.append(a + uv[:, :1] * (b - a) + uv[:, 1:] * (c - a))
        nrm.append(np.tile(cross / twice, (len(uv), 1)))
        area.append(np.full(len(uv), 0.5 * twice / (m * m)))
    if not pts:
        return np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0)
    return np.concatenate(pts), np.concatenate(nrm), np.concatenate(area)


def _local_sdf(geo: int, scale: np.ndarray, p: np.ndarray) -> np.ndarray | None:
    """Signed distance of a box, sphere or capsule in its frame (None: another type, not tested)."""
    if geo == int(newton.GeoType.BOX):
        q = np.abs(p) - scale
        return np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0)
    if geo == int(newton.GeoType.SPHERE):
        return np.linalg.norm(p, axis=1) - scale[0]
    if geo == int(newton.GeoType.CAPSULE):
        z = np.clip(p[:, 2], -scale[1], scale[1])
        return np.linalg.norm(p - np.stack([0 * z, 0 * z, z], axis=1), axis=1) - scale[0]
    return None


def _transform(xf: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotation matrix and translation of a Warp transform row (px, py, pz, qx, qy, qz, qw)."""
    x, y, z, w = xf[3:7]
    rot = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                    [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                    [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    return rot, np.asarray(xf[:3], dtype=float)


@dataclass
class BodySurface:
    """Surface quadrature of a model's body-attached colliders (:func:`build_body_surface`)."""

    points: SurfacePoints
    count: int
    per_collider: np.ndarray
    """[colliders] number of points on each collider row (0 for static ones)."""


def build_body_surface(model: newton.Model, indices: np.ndarray, step: float) -> BodySurface:
    """Quadrature points at most ``step`` apart on the colliders ``indices`` (model shape indices, the rows of
    the solver's :class:`~sphere_newton.sph.boundary.Colliders`) that are attached to a body. A container's
    normals point inwards (its fluid is inside)."""
    device = model.device
    types = model.shape_type.numpy()
    scales = model.shape_scale.numpy()
    bodies = model.shape_body.numpy()
    xforms = model.shape_transform.numpy()
    container_attr = getattr(getattr(model, "sph", None), "container", None)
    container = container_attr.numpy() if container_attr is not None else np.zeros(model.shape_count, np.int32)
    rows, pts, nrm, area = [], [], [], []
    per = np.zeros(len(indices), dtype=np.int64)
    for row, s in enumerate(indices):
        b = int(bodies[s])
        if b < 0:
            continue
        geo, scale = int(types[s]), scales[s].astype(float)
        if geo == int(newton.GeoType.BOX):
            p, n, a = box_points(scale, step)
        elif geo == int(newton.GeoType.SPHERE):
            p, n, a = sphere_points(scale[0], step)
        elif geo == int(newton.GeoType.CAPSULE):
            p, n, a = capsule_points(scale[0], scale[1], step)
        elif geo == int(newton.GeoType.MESH):
            mesh = model.shape_source[s]
            p, n, a = mesh_points(np.asarray(mesh.vertices, dtype=float) * scale,
                                  np.asarray(mesh.indices, dtype=np.int64), step)
        else:
            continue
        if container[s]:
            n = -n
        # a compound body: leave out points inside another of its shapes, or whose outside is (shared faces); of
        # two coplanar faces facing the same way the first shape keeps the points
        rot, pos = _transform(xforms[s])
        world = p @ rot.T + pos
        outside = world + 1.0e-3 * step * (n @ rot.T)
        keep = np.ones(len(p), dtype=bool)
        for other in indices:
            if other == s or int(bodies[other]) != b or container[other]:
                continue
            orot, opos = _transform(xforms[other])
            geo_o, scale_o = int(types[other]), scales[other].astype(float)
            dist = _local_sdf(geo_o, scale_o, (world - opos) @ orot)
            if dist is None:
                continue
            dist_out = _local_sdf(geo_o, scale_o, (outside - opos) @ orot)
            on = np.abs(dist) <= 1.0e-6 * step
            keep &= (dist > 1.0e-6 * step) | (on & (dist_out > 0.0) & (other > s))
        rows.append(np.full(int(keep.sum()), row, dtype=np.int32))
        pts.append(p[keep])
        nrm.append(n[keep])
        area.append(a[keep])
        per[row] = int(keep.sum())
    sp = SurfacePoints()
    count = int(per.sum())
    sp.count = count
    if count == 0:
        sp.collider = wp.zeros(1, dtype=wp.int32, device=device)
        sp.point = wp.zeros(1, dtype=wp.vec3, device=device)
        sp.normal = wp.zeros(1, dtype=wp.vec3, device=device)
        sp.area = wp.zeros(1, dtype=float, device=device)
    else:
        sp.collider = wp.array(np.concatenate(rows), dtype=wp.int32, device=device)
        sp.point = wp.array(np.concatenate(pts).astype(np.float32), dtype=wp.vec3, device=device)
        sp.normal = wp.array(np.concatenate(nrm).astype(np.float32), dtype=wp.vec3, device=device)
        sp.area = wp.array(np.concatenate(area).astype(np.float32), dtype=float, device=device)
    return BodySurface(points=sp, count=count, per_collider=per)

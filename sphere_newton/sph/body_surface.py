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

from ..colliders import local_sdf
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
    room: wp.array[float]  # the fluid side's share of the kernel there, 1 - gamma of its own shape (pose-free)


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
    wet = wp.min(2.0 * den / surface.room[s], 1.0)  # the fluid side is filled when den reaches half its share
    p = wp.max(num / den, 0.0) * wet
    f = -p * surface.area[s] * n
    dt = stats[F_DT]
    com = wp.transform_point(body_q[b], colliders.body_com[b])
    wp.atomic_add(impulse, b, wp.spatial_vector(f * dt, wp.cross(x - com, f) * dt))


@wp.kernel
def surface_room(params: FluidParams, colliders: Colliders, body_q: wp.array[wp.transform], surface: SurfacePoints,
                 room: wp.array[float]):
    """``1 - gamma`` of each point's own shape at the point (a shape's kernel share at a point of its surface does
    not change as the body moves: computed once)."""
    s = wp.tid()
    k = surface.collider[s]
    x = wp.transform_point(shape_world_transform(colliders, k, body_q), surface.point[s])
    gs, gv, d, n, sup, tan = collider_terms(colliders, k, body_q, x, params.h, wp.vec3(0.0))
    room[s] = wp.max(1.0 - gs, 1.0e-3)


@wp.kernel
def distance_to_shape(
    points: wp.array[wp.vec3],
    normals: wp.array[wp.vec3],
    offset: float,
    point_frame: wp.transform,
    shape_frame: wp.transform,
    geo_type: int,
    scale: wp.vec3,
    source: wp.uint64,
    out: wp.array[wp.vec2],
):
    """Signed distance to a shape (``shape_frame`` in the frame ``point_frame`` maps the points to) of each point
    and of the point moved ``offset`` along its normal."""
    i = wp.tid()
    inv = wp.transform_inverse(shape_frame)
    x = wp.transform_point(point_frame, points[i])
    o = x + offset * wp.transform_vector(point_frame, normals[i])
    out[i] = wp.vec2(local_sdf(geo_type, scale, source, wp.transform_point(inv, x)),
                     local_sdf(geo_type, scale, source, wp.transform_point(inv, o)))


def shape_distance(points: np.ndarray, geo_type: int, scale, shape_frame=None, source: int = 0,
                   point_frame=None, normals: np.ndarray | None = None, offset: float = 0.0,
                   device=None) -> np.ndarray:
    """Host helper: :func:`~sphere_newton.colliders.local_sdf` of a shape (``geo_type``, ``scale``, mesh
    ``source``, placed by ``shape_frame``) at ``points`` (N x 3, placed by ``point_frame``; identity when None),
    and at the points moved ``offset`` along ``normals``: an N x 2 array."""
    identity = wp.transform_identity()
    pts = wp.array(np.asarray(points, dtype=np.float32).reshape(-1, 3), dtype=wp.vec3, device=device)
    nrm = wp.array(np.zeros((len(pts), 3), np.float32) if normals is None else
                   np.asarray(normals, dtype=np.float32).reshape(-1, 3), dtype=wp.vec3, device=device)
    out = wp.zeros(len(pts), dtype=wp.vec2, device=device)
    if len(pts):
        wp.launch(distance_to_shape, dim=len(pts),
                  inputs=[pts, nrm, float(offset), identity if point_frame is None else point_frame,
                          identity if shape_frame is None else shape_frame, int(geo_type),
                          wp.vec3(*[float(v) for v in scale]), wp.uint64(source), out], device=device)
    return out.numpy()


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


def _frame(row: np.ndarray) -> wp.transform:
    """A ``model.shape_transform`` row (px, py, pz, qx, qy, qz, qw) as a Warp transform."""
    return wp.transform(wp.vec3(*[float(v) for v in row[:3]]), wp.quat(*[float(v) for v in row[3:7]]))


@dataclass
class BodySurface:
    """Surface quadrature of a model's body-attached colliders (:func:`build_body_surface`)."""

    points: SurfacePoints
    count: int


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
    sources = model.shape_source_ptr.numpy()
    rows, pts, nrm, area = [], [], [], []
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
        keep = np.ones(len(p), dtype=bool)
        for other in indices:
            if other == s or int(bodies[other]) != b or container[other]:
                continue
            dist = shape_distance(p, int(types[other]), scales[other], _frame(xforms[other]), int(sources[other]),
                                  _frame(xforms[s]), n, 1.0e-3 * step, device)
            on = np.abs(dist[:, 0]) <= 1.0e-4 * step  # float32 transforms
            keep &= (dist[:, 0] > 1.0e-4 * step) | (on & (dist[:, 1] > 0.0) & (other > s))
        rows.append(np.full(int(keep.sum()), row, dtype=np.int32))
        pts.append(p[keep])
        nrm.append(n[keep])
        area.append(a[keep])
    sp = SurfacePoints()
    count = int(sum(len(r) for r in rows))
    sp.count = count
    if count == 0:
        sp.collider = wp.zeros(1, dtype=wp.int32, device=device)
        sp.point = wp.zeros(1, dtype=wp.vec3, device=device)
        sp.normal = wp.zeros(1, dtype=wp.vec3, device=device)
        sp.area = wp.zeros(1, dtype=float, device=device)
        sp.room = wp.ones(1, dtype=float, device=device)
    else:
        sp.collider = wp.array(np.concatenate(rows), dtype=wp.int32, device=device)
        sp.point = wp.array(np.concatenate(pts).astype(np.float32), dtype=wp.vec3, device=device)
        sp.normal = wp.array(np.concatenate(nrm).astype(np.float32), dtype=wp.vec3, device=device)
        sp.area = wp.array(np.concatenate(area).astype(np.float32), dtype=float, device=device)
        sp.room = wp.ones(count, dtype=float, device=device)  # set by the solver (surface_room)
    return BodySurface(points=sp, count=count)

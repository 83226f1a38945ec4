# SPDX-License-Identifier: Apache-2.0
"""Cloth against Newton shapes through their signed distance: vertex and triangle contacts, friction, and
vertex-triangle self-collision.

Every shape with ``ShapeFlags.COLLIDE_PARTICLES`` collides with the cloth particles of its own world (shapes
of world -1 with every world). Vertices are kept ``thickness`` outside the shape; a triangle whose interior
meets a sphere, box or capsule is found by Frank-Wolfe iterations over its barycentric coordinates
(the signed distance of a convex shape is convex, so they reach the triangle's deepest point) and its three
vertices are pushed by their barycentric weights. Contacts are projected Jacobi-style (atomic sums,
averaged per vertex), friction is Coulomb's law on the substep's tangential displacement.
"""

from __future__ import annotations

import warp as wp

import newton

from ..colliders import FAR, GEO_BOX, GEO_CAPSULE, GEO_MESH, GEO_PLANE, GEO_SPHERE, gather_colliders, local_sdf

FD_STEP = wp.constant(1.0e-4)


@wp.struct
class ClothColliders:
    """The model's particle-colliding shapes (copies of the ``model.shape_*`` rows)."""

    count: int
    geo_type: wp.array[wp.int32]
    transform: wp.array[wp.transform]
    body: wp.array[wp.int32]
    scale: wp.array[wp.vec3]
    source: wp.array[wp.uint64]
    world: wp.array[wp.int32]
    mesh_search: float
    """How far around a point a mesh is searched [m] (``ClothConfig.mesh_search_distance``)."""


@wp.func
def mesh_distance(mesh: wp.uint64, scale: wp.vec3, search: float, p: wp.vec3) -> tuple[float, wp.vec3]:
    """Signed distance and outward normal of a mesh in its own frame by one bounded BVH query: the normal is
    the direction from the closest point (the distance's gradient), the face normal on the surface itself.
    Farther than ``search`` from the surface: ``FAR`` (no contact)."""
    s = wp.min(wp.min(scale[0], scale[1]), scale[2])
    q = wp.cw_div(p, scale)
    res = wp.mesh_query_point_sign_normal(mesh, q, search / s)
    if not res.result:
        return float(FAR), wp.vec3(0.0, 0.0, 1.0)
    closest = wp.mesh_eval_position(mesh, res.face, res.u, res.v)
    r = wp.cw_mul(q - closest, scale)
    rl = wp.length(r)
    n = wp.mesh_eval_face_normal(mesh, res.face)
    if rl > 1.0e-9:
        n = r * (res.sign / rl)
    return wp.length(q - closest) * s * res.sign, n


@wp.func
def shape_frame(c: ClothColliders, k: int, body_q: wp.array[wp.transform]) -> wp.transform:
    X = c.transform[k]
    b = c.body[k]
    if b >= 0:
        X = wp.transform_multiply(body_q[b], X)
    return X


@wp.func
def shape_distance(c: ClothColliders, k: int, body_q: wp.array[wp.transform], x: wp.vec3) -> tuple[float, wp.vec3]:
    """Signed distance of world point ``x`` to shape ``k`` and the outward unit normal (world frame)."""
    X = shape_frame(c, k, body_q)
    p = wp.transform_point(wp.transform_inverse(X), x)
    geo = c.geo_type[k]
    sc = c.scale[k]
    src = c.source[k]
    if geo == GEO_MESH:
        dm, nm = mesh_distance(src, sc, c.mesh_search, p)
        return dm, wp.quat_rotate(wp.transform_get_rotation(X), nm)
    d = local_sdf(geo, sc, src, p)
    nl = wp.vec3(0.0, 0.0, 1.0)
    if geo != GEO_PLANE:
        ex = wp.vec3(FD_STEP, 0.0, 0.0)
        ey = wp.vec3(0.0, FD_STEP, 0.0)
        ez = wp.vec3(0.0, 0.0, FD_STEP)
        g = wp.vec3(
            local_sdf(geo, sc, src, p + ex) - local_sdf(geo, sc, src, p - ex),
            local_sdf(geo, sc, src, p + ey) - local_sdf(geo, sc, src, p - ey),
            local_sdf(geo, sc, src, p + ez) - local_sdf(geo, sc, src, p - ez),
        )
        gl = wp.length(g)
        if gl > 1.0e-12:
            nl = g / gl
    return d, wp.quat_rotate(wp.transform_get_rotation(X), nl)


@wp.func
def same_world(shape_world: int, particle_world: int) -> bool:
    return shape_world < 0 or shape_world == particle_world


@wp.func
def vertex_contact(i: int, inv_mass: wp.array[float], particle_world: wp.array[wp.int32], c: ClothColliders,
                   body_q: wp.array[wp.transform], thickness: float, x: wp.array[wp.vec3], dx: wp.array[wp.vec3],
                   push: wp.array[float], clear_at: wp.array[wp.vec3], clear: wp.array[float]):
    """Project dynamic cloth vertex ``i`` (at ``x + dx``) ``thickness`` outside every shape of its world.

    A vertex that touched no shape leaves its point (``clear_at``) and how far it may move from it before it
    can touch one (``clear``: the nearest shape's distance less the thickness; a signed distance changes by at
    most the distance moved, and a mesh farther than its search distance is at least that far). Until it moves
    that far, the shapes are not asked again: they would find no contact. ``clear`` is 0 at a substep's start
    (the bodies may have moved)."""
    if inv_mass[i] == 0.0:
        return
    d0 = dx[i]
    xi = x[i] + d0
    if wp.length(xi - clear_at[i]) < clear[i]:
        return
    total = float(0.0)
    nearest = float(FAR)
    for k in range(c.count):
        if not same_world(c.world[k], particle_world[i]):
            continue
        d, n = shape_distance(c, k, body_q, xi)
        if c.geo_type[k] == GEO_MESH:
            nearest = wp.min(nearest, wp.min(d, c.mesh_search))
        else:
            nearest = wp.min(nearest, d)
        if d < thickness:
            xi = xi + n * (thickness - d)
            d0 = d0 + n * (thickness - d)
            total += thickness - d
    dx[i] = d0
    push[i] = push[i] + total
    if total == 0.0:
        clear_at[i] = xi
        clear[i] = nearest - thickness
    else:
        clear[i] = 0.0


@wp.kernel
def vertex_contacts(
    ids: wp.array[wp.int32],
    inv_mass: wp.array[float],
    particle_world: wp.array[wp.int32],
    c: ClothColliders,
    body_q: wp.array[wp.transform],
    thickness: float,
    x: wp.array[wp.vec3],
    dx: wp.array[wp.vec3],
    push: wp.array[float],
    clear_at: wp.array[wp.vec3],
    clear: wp.array[float],
    done: wp.array[wp.int32],
):
    """Project each dynamic cloth vertex (at ``x + dx``) ``thickness`` outside every shape of its world (a
    no-op once the substep's sweeps have converged, ``done[0]``)."""
    if done[0] != 0:
        return
    vertex_contact(ids[wp.tid()], inv_mass, particle_world, c, body_q, thickness, x, dx, push, clear_at, clear)


@wp.func
def vertex_friction(i: int, inv_mass: wp.array[float], particle_world: wp.array[wp.int32], c: ClothColliders,
                    body_q: wp.array[wp.transform], thickness: float, friction: float, x: wp.array[wp.vec3],
                    push: wp.array[float], dx: wp.array[wp.vec3]):
    """Coulomb friction of cloth vertex ``i``: cancel the substep's tangential slip up to ``friction`` x the
    normal push."""
    depth = push[i]
    if inv_mass[i] == 0.0 or depth <= 0.0:
        return
    d0 = dx[i]
    xi = x[i] + d0
    n_best = wp.vec3(0.0)
    d_best = float(FAR)
    for k in range(c.count):
        if not same_world(c.world[k], particle_world[i]):
            continue
        d, n = shape_distance(c, k, body_q, xi)
        if d < d_best:
            d_best = d
            n_best = n
    if d_best > 1.5 * thickness + depth:
        return
    slip = d0 - wp.dot(d0, n_best) * n_best
    s = wp.length(slip)
    limit = friction * depth
    if s <= limit:
        dx[i] = d0 - slip
    else:
        dx[i] = d0 - slip * (limit / s)


@wp.kernel
def contact_friction(
    ids: wp.array[wp.int32],
    inv_mass: wp.array[float],
    particle_world: wp.array[wp.int32],
    c: ClothColliders,
    body_q: wp.array[wp.transform],
    thickness: float,
    friction: float,
    x: wp.array[wp.vec3],
    push: wp.array[float],
    dx: wp.array[wp.vec3],
):
    """Coulomb friction (:func:`vertex_friction`), one thread per cloth vertex."""
    vertex_friction(ids[wp.tid()], inv_mass, particle_world, c, body_q, thickness, friction, x, push, dx)


@wp.func
def triangle_contact(t: wp.vec3i, inv_mass: wp.array[float], particle_world: wp.array[wp.int32], c: ClothColliders,
                     body_q: wp.array[wp.transform], thickness: float, fw_iterations: int, x: wp.array[wp.vec3],
                     dx: wp.array[wp.vec3], delta: wp.array[wp.vec3], count: wp.array[float]):
    """Find triangle ``t``'s deepest point in every sphere, box or capsule (Frank-Wolfe over barycentric
    coordinates); if it is closer than ``thickness``, accumulate the vertex corrections."""
    i0 = t[0]
    i1 = t[1]
    i2 = t[2]
    x0 = x[i0] + dx[i0]
    x1 = x[i1] + dx[i1]
    x2 = x[i2] + dx[i2]
    w0 = inv_mass[i0]
    w1 = inv_mass[i1]
    w2 = inv_mass[i2]
    world = particle_world[i0]
    for k in range(c.count):
        geo = c.geo_type[k]
        if geo != GEO_SPHERE and geo != GEO_BOX and geo != GEO_CAPSULE:
            continue
        if not same_world(c.world[k], world):
            continue
        b = wp.vec3(1.0 / 3.0)
        for it in range(fw_iterations):
            p = x0 * b[0] + x1 * b[1] + x2 * b[2]
            d, n = shape_distance(c, k, body_q, p)
            g0 = wp.dot(n, x0)
            g1 = wp.dot(n, x1)
            g2 = wp.dot(n, x2)
            corner = wp.vec3(1.0, 0.0, 0.0)
            if g1 < g0 and g1 <= g2:
                corner = wp.vec3(0.0, 1.0, 0.0)
            elif g2 < g0 and g2 < g1:
                corner = wp.vec3(0.0, 0.0, 1.0)
            gamma = 2.0 / (float(it) + 2.0)
            b = b * (1.0 - gamma) + corner * gamma
        p = x0 * b[0] + x1 * b[1] + x2 * b[2]
        d, n = shape_distance(c, k, body_q, p)
        if d < thickness:
            wsum = w0 * b[0] * b[0] + w1 * b[1] * b[1] + w2 * b[2] * b[2]
            if wsum > 0.0:
                s = (thickness - d) / wsum
                wp.atomic_add(delta, i0, n * (w0 * b[0] * s))
                wp.atomic_add(delta, i1, n * (w1 * b[1] * s))
                wp.atomic_add(delta, i2, n * (w2 * b[2] * s))
                wp.atomic_add(count, i0, 1.0)
                wp.atomic_add(count, i1, 1.0)
                wp.atomic_add(count, i2, 1.0)


@wp.kernel
def triangle_contacts(
    tris: wp.array[wp.vec3i],
    inv_mass: wp.array[float],
    particle_world: wp.array[wp.int32],
    c: ClothColliders,
    body_q: wp.array[wp.transform],
    thickness: float,
    fw_iterations: int,
    x: wp.array[wp.vec3],
    dx: wp.array[wp.vec3],
    delta: wp.array[wp.vec3],
    count: wp.array[float],
    done: wp.array[wp.int32],
):
    """Triangle contacts (:func:`triangle_contact`), one thread per triangle (a no-op once the substep's sweeps
    have converged)."""
    if done[0] != 0:
        return
    triangle_contact(tris[wp.tid()], inv_mass, particle_world, c, body_q, thickness, fw_iterations, x, dx, delta,
                     count)


@wp.func
def closest_on_triangle(p: wp.vec3, a: wp.vec3, b: wp.vec3, c: wp.vec3) -> wp.vec3:
    """Barycentric coordinates of the point of triangle abc closest to p (Voronoi regions)."""
    ab = b - a
    ac = c - a
    ap = p - a
    d1 = wp.dot(ab, ap)
    d2 = wp.dot(ac, ap)
    if d1 <= 0.0 and d2 <= 0.0:
        return wp.vec3(1.0, 0.0, 0.0)
    bp = p - b
    d3 = wp.dot(ab, bp)
    d4 = wp.dot(ac, bp)
    if d3 >= 0.0 and d4 <= d3:
        return wp.vec3(0.0, 1.0, 0.0)
    vc = d1 * d4 - d3 * d2
    if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
        v = d1 / (d1 - d3)
        return wp.vec3(1.0 - v, v, 0.0)
    cp = p - c
    d5 = wp.dot(ab, cp)
    d6 = wp.dot(ac, cp)
    if d6 >= 0.0 and d5 <= d6:
        return wp.vec3(0.0, 0.0, 1.0)
    vb = d5 * d2 - d1 * d6
    if vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
        w = d2 / (d2 - d6)
        return wp.vec3(1.0 - w, 0.0, w)
    va = d3 * d6 - d5 * d4
    if va <= 0.0 and (d4 - d3) >= 0.0 and (d5 - d6) >= 0.0:
        w = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        return wp.vec3(0.0, 1.0 - w, w)
    denom = 1.0 / (va + vb + vc)
    v = vb * denom
    w = vc * denom
    return wp.vec3(1.0 - v - w, v, w)


@wp.kernel
def self_contacts(
    grid: wp.uint64,
    tris: wp.array[wp.vec3i],
    is_cloth: wp.array[wp.int32],
    inv_mass: wp.array[float],
    particle_world: wp.array[wp.int32],
    radius: float,
    thickness: float,
    x: wp.array[wp.vec3],
    dx: wp.array[wp.vec3],
    delta: wp.array[wp.vec3],
    count: wp.array[float],
):
    """Vertex-triangle self-collision: every cloth vertex near a triangle it is not part of is pushed (with
    the triangle, by inverse masses and barycentric weights) to ``thickness`` from it."""
    t = tris[wp.tid()]
    i0 = t[0]
    i1 = t[1]
    i2 = t[2]
    x0 = x[i0] + dx[i0]
    x1 = x[i1] + dx[i1]
    x2 = x[i2] + dx[i2]
    center = (x0 + x1 + x2) / 3.0
    world = particle_world[i0]
    query = wp.hash_grid_query(grid, center, radius)
    j = int(0)
    while wp.hash_grid_query_next(query, j):
        if j == i0 or j == i1 or j == i2 or is_cloth[j] == 0 or particle_world[j] != world:
            continue
        xj = x[j] + dx[j]
        b = closest_on_triangle(xj, x0, x1, x2)
        q = x0 * b[0] + x1 * b[1] + x2 * b[2]
        dv = xj - q
        dist = wp.length(dv)
        if dist >= thickness or dist < 1.0e-9:
            continue
        n = dv / dist
        wj = inv_mass[j]
        w0 = inv_mass[i0]
        w1 = inv_mass[i1]
        w2 = inv_mass[i2]
        wsum = wj + w0 * b[0] * b[0] + w1 * b[1] * b[1] + w2 * b[2] * b[2]
        if wsum <= 0.0:
            continue
        s = (thickness - dist) / wsum
        wp.atomic_add(delta, j, n * (wj * s))
        wp.atomic_add(delta, i0, -n * (w0 * b[0] * s))
        wp.atomic_add(delta, i1, -n * (w1 * b[1] * s))
        wp.atomic_add(delta, i2, -n * (w2 * b[2] * s))
        wp.atomic_add(count, j, 1.0)
        wp.atomic_add(count, i0, 1.0)
        wp.atomic_add(count, i1, 1.0)
        wp.atomic_add(count, i2, 1.0)


@wp.func
def apply_average(i: int, delta: wp.array[wp.vec3], count: wp.array[float], dx: wp.array[wp.vec3]):
    n = count[i]
    if n > 0.0:
        dx[i] = dx[i] + delta[i] / n
    delta[i] = wp.vec3(0.0)
    count[i] = 0.0


@wp.kernel
def apply_averaged(ids: wp.array[wp.int32], delta: wp.array[wp.vec3], count: wp.array[float], dx: wp.array[wp.vec3]):
    """Apply the accumulated contact corrections, averaged per vertex, and clear the accumulators."""
    apply_average(ids[wp.tid()], delta, count, dx)


def build_cloth_colliders(model: newton.Model, mesh_search: float = 0.05) -> ClothColliders:
    """The model's particle colliders (:func:`sphere_newton.colliders.gather_colliders`) as the kernels' struct.
    Fluid containers (``sph:container``) hold the fluid inside them and are no cloth colliders. Raises
    ``ValueError`` naming an unsupported shape."""
    g = gather_colliders(model, user="the cloth solver", containers=False)
    c = ClothColliders()
    g.fill(c)
    c.mesh_search = float(mesh_search)
    return c

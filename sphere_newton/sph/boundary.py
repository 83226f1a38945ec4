# SPDX-License-Identifier: Apache-2.0
"""Static (and body-attached) Newton shapes as fluid boundaries, through their signed distance.

Every shape with ``ShapeFlags.COLLIDE_PARTICLES`` is a boundary. Its signed distance comes from
``newton.geometry.sdf_*``; a shape whose ``sph:container`` attribute is 1 is inverted, so the fluid lives
*inside* it (a box or sphere tank). A box container counts as its six faces, so corners get the wall
volume of both faces.

Pressure boundary (default): the wall is a continuum of rest density ``rho0``. A particle near a wall gets
the density ``rho0 * gamma`` with ``gamma`` the part of its kernel support beyond the wall (tabulated by
:func:`~sphere_newton.sph.smoothing.wall_fraction_table`, exact for the faces, edges and corners of a box
container), and the pressure force ``-p_i/rho_i^2 rho0 grad gamma``, the exact gradient of that density
term (so walls conserve energy). The wall distance is shifted (:func:`~sphere_newton.sph.smoothing.wall_offset`)
so a lattice resting on a wall is at rest density, and stretched about the first particle layer
(:func:`~sphere_newton.sph.smoothing.wall_stretch`) so the wall pushes as hard as the mirrored fluid would.
Walls also carry the hydrostatic part of the wall pressure, ``p_wall(y) = p_i + rho_i g . (y - x_i)``
(Adami et al. 2012): the force ``-(rho0/rho_i) M_wall g`` with ``M_wall`` the wall's share of the gradient
normalisation (:func:`wall_moment_table`), weighted by ``min(1, p_i / (rho_i |g| h))`` so it acts only where
the fluid carries pressure. A solid box takes the kernel share beyond its nearest corner's three faces from the
same 3D table with the arguments mirrored (exact at its faces, edges and corners); other shapes are treated as
their tangent plane at the nearest point (the hydrostatic term is the tangent plane's for solid boxes too).
Box containers and planes also return their tangential share of the gradient normalisation, with which a
boundary model with the ``wall_mirror`` trait lets the wall pressure follow the fluid's along the wall
(:func:`~sphere_newton.sph.params.wall_pressure_accel`); every other shape, whose share the tangent plane only
approximates, carries the hydrostatic gradient along itself as before.
"""

from __future__ import annotations

import numpy as np
import warp as wp

import newton

from ..colliders import FAR, GEO_BOX, GEO_PLANE, GEO_SPHERE, ColliderShapes, gather_colliders, local_sdf
from .viscosity import artificial_viscosity
from .smoothing import WALL_TABLE_NODES, wall_fraction_table, wall_moment_table, wall_offset, wall_stretch



@wp.struct
class Colliders:
    """Newton shape arrays that the fluid treats as boundaries (indices into ``model.shape_*``)."""

    count: int
    geo_type: wp.array[wp.int32]
    transform: wp.array[wp.transform]
    body: wp.array[wp.int32]
    scale: wp.array[wp.vec3]
    source: wp.array[wp.uint64]
    world: wp.array[wp.int32]
    container: wp.array[wp.int32]
    wall_table: wp.array[wp.vec4]  # C, dC/da, dC/db, dC/dc on WALL_TABLE_NODES^3 nodes over [-1, 1]^3
    wall_stretch: float  # beta of kernels.wall_stretch
    wall_shift: float  # table coordinate q* = beta d / h + shift
    wall_offset: float  # kernels.wall_offset
    wall_moment: wp.array[wp.vec2]  # kernels.wall_moment_table
    wall_viscosity: wp.array[wp.vec3]  # sph:wall_viscosity: Monaghan alpha of the wall (per local axis for a box)
    viscous: int  # 1 if any wall has viscosity
    no_slip: wp.array[wp.vec3]  # sph:no_slip: 1 = the wall rubs (noslip model), per local axis for a box container
    body_com: wp.array[wp.vec3]  # model.body_com (length 1 without bodies)
    moving: int  # 1 if any collider is attached to a body


@wp.func
def wall_fraction(table: wp.array[wp.vec4], a: float, b: float, c: float) -> wp.vec4:
    """Trilinear interpolation of the fluid-side kernel fraction C(a, b, c) and its partial derivatives."""
    scale = 0.5 * float(WALL_TABLE_NODES - 1)
    fa = (wp.clamp(a, -1.0, 1.0) + 1.0) * scale
    fb = (wp.clamp(b, -1.0, 1.0) + 1.0) * scale
    fc = (wp.clamp(c, -1.0, 1.0) + 1.0) * scale
    ia = wp.min(int(fa), WALL_TABLE_NODES - 2)
    ib = wp.min(int(fb), WALL_TABLE_NODES - 2)
    ic = wp.min(int(fc), WALL_TABLE_NODES - 2)
    ta = fa - float(ia)
    tb = fb - float(ib)
    tc = fc - float(ic)
    n = WALL_TABLE_NODES
    out = wp.vec4(0.0)
    for da in range(2):
        wa = wp.where(da == 0, 1.0 - ta, ta)
        for db in range(2):
            wb = wp.where(db == 0, 1.0 - tb, tb)
            for dc in range(2):
                wc = wp.where(dc == 0, 1.0 - tc, tc)
                out += table[((ia + da) * n + ib + db) * n + ic + dc] * (wa * wb * wc)
    return out


@wp.func
def wall_moment(table: wp.array[wp.vec2], q: float) -> wp.vec2:
    """Linear interpolation of (a_n, a_t) of :func:`~sphere_newton.sph.smoothing.wall_moment_table`."""
    f = (wp.clamp(q, -1.0, 1.0) + 1.0) * 0.5 * float(WALL_TABLE_NODES - 1)
    k = wp.min(int(f), WALL_TABLE_NODES - 2)
    t = f - float(k)
    return table[k] * (1.0 - t) + table[k + 1] * t


@wp.func
def wall_support(c: Colliders, n: wp.vec3, d: float, h: float, g: wp.vec3) -> tuple[wp.vec3, wp.mat33]:
    """One wall's part of the gradient normalisation ``M_wall = a_n n n^T + a_t (I - n n^T)``: applied to gravity,
    ``M_wall g`` (the hydrostatic pressure gradient the wall's part of the kernel carries), and its tangential
    part ``a_t (I - n n^T)`` (the share of the gradient along the wall that the wall truncates from the kernel;
    :func:`~sphere_newton.sph.params.wall_pressure_accel` mirrors the fluid's gradient there)."""
    q = d / h + c.wall_offset
    if q >= 1.0:
        return wp.vec3(0.0), wp.mat33(0.0)
    a = wall_moment(c.wall_moment, q)
    gn = wp.dot(n, g) * n
    return a[0] * gn + a[1] * (g - gn), a[1] * (wp.identity(n=3, dtype=float) - wp.outer(n, n))


@wp.func
def shape_world_transform(c: Colliders, k: int, body_q: wp.array[wp.transform]) -> wp.transform:
    X = c.transform[k]
    b = c.body[k]
    if b >= 0:
        X = wp.transform_multiply(body_q[b], X)
    return X


@wp.func
def box_container_terms(
    c: Colliders, rot: wp.quat, sc: wp.vec3, p: wp.vec3, h: float, g: wp.vec3
) -> tuple[float, wp.vec3, float, wp.vec3, wp.vec3, wp.mat33]:
    """Wall terms inside a box container (local point p, half extents sc): the nearer face on each axis,
    with edges and corners exact from the 3D table. Returns (gamma, grad gamma, d_min, normal at d_min, the
    faces' hydrostatic support, their tangential share)."""
    sx = wp.where(p[0] >= 0.0, 1.0, -1.0)
    sy = wp.where(p[1] >= 0.0, 1.0, -1.0)
    sz = wp.where(p[2] >= 0.0, 1.0, -1.0)
    dx = sc[0] - sx * p[0]
    dy = sc[1] - sy * p[1]
    dz = sc[2] - sz * p[2]
    d_min = dx
    nl = wp.vec3(-sx, 0.0, 0.0)
    if dy < d_min:
        d_min = dy
        nl = wp.vec3(0.0, -sy, 0.0)
    if dz < d_min:
        d_min = dz
        nl = wp.vec3(0.0, 0.0, -sz)
    beta = c.wall_stretch
    qx = beta * dx / h + c.wall_shift
    qy = beta * dy / h + c.wall_shift
    qz = beta * dz / h + c.wall_shift
    gamma = float(0.0)
    grad = wp.vec3(0.0)
    if qx < 1.0 or qy < 1.0 or qz < 1.0:
        f = wall_fraction(c.wall_table, qx, qy, qz)
        gamma = 1.0 - f[0]
        # gamma = 1 - C(q) and d(dist_k)/dp_k = -sign_k
        grad = wp.quat_rotate(rot, wp.vec3(sx * f[1], sy * f[2], sz * f[3]) * (beta / h))
    sup_x, tan_x = wall_support(c, wp.quat_rotate(rot, wp.vec3(-sx, 0.0, 0.0)), dx, h, g)
    sup_y, tan_y = wall_support(c, wp.quat_rotate(rot, wp.vec3(0.0, -sy, 0.0)), dy, h, g)
    sup_z, tan_z = wall_support(c, wp.quat_rotate(rot, wp.vec3(0.0, 0.0, -sz)), dz, h, g)
    return gamma, grad, d_min, wp.quat_rotate(rot, nl), sup_x + sup_y + sup_z, tan_x + tan_y + tan_z


@wp.func
def shape_terms(
    c: Colliders, k: int, rot: wp.quat, p: wp.vec3, h: float, g: wp.vec3
) -> tuple[float, wp.vec3, float, wp.vec3, wp.vec3, wp.mat33]:
    """Wall terms of any other shape: its signed distance and normal; the wall as the tangent plane, or for a solid
    box the exact share beyond its nearest corner."""
    geo = c.geo_type[k]
    sc = c.scale[k]
    src = c.source[k]
    inverted = c.container[k] != 0
    d = float(0.0)
    nl = wp.vec3(0.0, 0.0, 1.0)
    if inverted and geo == GEO_SPHERE:
        r = wp.length(p)
        d = sc[0] - r
        if r > 1.0e-9:
            nl = -p / r
    else:
        d = local_sdf(geo, sc, src, p)
        if geo != GEO_PLANE:
            e = 0.01 * h
            ex = wp.vec3(e, 0.0, 0.0)
            ey = wp.vec3(0.0, e, 0.0)
            ez = wp.vec3(0.0, 0.0, e)
            gv = wp.vec3(
                local_sdf(geo, sc, src, p + ex) - local_sdf(geo, sc, src, p - ex),
                local_sdf(geo, sc, src, p + ey) - local_sdf(geo, sc, src, p - ey),
                local_sdf(geo, sc, src, p + ez) - local_sdf(geo, sc, src, p - ez),
            )
            gl = wp.length(gv)
            if gl > 1.0e-12:
                nl = gv / gl
        if inverted:
            d = -d
            nl = -nl
    n = wp.quat_rotate(rot, nl)
    gamma = float(0.0)
    grad = wp.vec3(0.0)
    q = c.wall_stretch * d / h + c.wall_shift
    if geo == GEO_BOX and not inverted:
        # a solid box: its part of the kernel beyond the nearest corner's three face planes, exact at faces,
        # edges and corners from the 3D table mirrored (the solid near the particle is {s_k y_k < -e_k}, e_k the
        # distance outside face k; far faces lie beyond the support for a box wider than 2h)
        beta = c.wall_stretch
        sx = wp.where(p[0] >= 0.0, 1.0, -1.0)
        sy = wp.where(p[1] >= 0.0, 1.0, -1.0)
        sz = wp.where(p[2] >= 0.0, 1.0, -1.0)
        qx = beta * (sx * p[0] - sc[0]) / h + c.wall_shift
        qy = beta * (sy * p[1] - sc[1]) / h + c.wall_shift
        qz = beta * (sz * p[2] - sc[2]) / h + c.wall_shift
        if qx < 1.0 and qy < 1.0 and qz < 1.0:
            f = wall_fraction(c.wall_table, -qx, -qy, -qz)
            gamma = f[0]
            grad = -wp.quat_rotate(rot, wp.vec3(sx * f[1], sy * f[2], sz * f[3]) * (beta / h))
    elif q < 1.0:
        f = wall_fraction(c.wall_table, q, 1.0, 1.0)
        gamma = 1.0 - f[0]
        grad = -n * (f[1] * c.wall_stretch / h)
    sup, tan = wall_support(c, n, d, h, g)
    if geo != GEO_PLANE:
        # the tangent plane's share is exact for planes only: other shapes carry the hydrostatic gradient
        # along themselves instead of mirroring the fluid's (params.wall_pressure_accel)
        tan = wp.mat33(0.0)
    return gamma, grad, d, n, sup, tan


@wp.func
def collider_terms(
    c: Colliders, k: int, body_q: wp.array[wp.transform], x: wp.vec3, h: float, g: wp.vec3
) -> tuple[float, wp.vec3, float, wp.vec3, wp.vec3, wp.mat33]:
    """Boundary terms of collider ``k`` at point x (world frame): gamma, its gradient, distance, normal, hydrostatic
    support, tangential share (:func:`wall_support`)."""
    X = shape_world_transform(c, k, body_q)
    p = wp.transform_point(wp.transform_inverse(X), x)
    rot = wp.transform_get_rotation(X)
    if c.container[k] != 0 and c.geo_type[k] == GEO_BOX:
        return box_container_terms(c, rot, c.scale[k], p, h, g)
    return shape_terms(c, k, rot, p, h, g)


@wp.func
def body_point_velocity(
    c: Colliders, body_q: wp.array[wp.transform], body_qd: wp.array[wp.spatial_vector], b: int, x: wp.vec3
) -> wp.vec3:
    """Velocity of body ``b``'s material point at x (``body_qd``: Newton's COM twist, world frame)."""
    twist = body_qd[b]
    com = wp.transform_point(body_q[b], c.body_com[b])
    return wp.spatial_top(twist) + wp.cross(wp.spatial_bottom(twist), x - com)


@wp.func
def sample_colliders(
    c: Colliders, body_q: wp.array[wp.transform], body_qd: wp.array[wp.spatial_vector], x: wp.vec3, world: int,
    h: float, g: wp.vec3,
) -> tuple[float, wp.vec3, float, wp.vec3, wp.vec3, wp.mat33, int, float]:
    """Boundary terms at point x of a particle in ``world`` under gravity ``g``.

    Returns (gamma sum, gradient of the gamma sum [1/m], smallest distance d_min [m], wall normal at d_min
    pointing into the fluid, the walls' hydrostatic support ``sum M_wall g`` [m/s^2] and tangential share
    ``sum a_t (I - n n^T)`` (:func:`wall_support`; zero for shapes other than box containers and planes), the
    collider at d_min (-1: none), and the
    moving walls' flux ``sum_k grad gamma_k . v_k(x)`` [1/s] over body-attached colliders, ``v_k`` the body's
    velocity at x).
    """
    gamma = float(0.0)
    grad = wp.vec3(0.0)
    d_min = float(FAR)
    n_min = wp.vec3(0.0, 0.0, 1.0)
    support = wp.vec3(0.0)
    tangent = wp.mat33(0.0)
    k_min = int(-1)
    flux = float(0.0)
    for k in range(c.count):
        w = c.world[k]
        if w >= 0 and w != world:
            continue
        gs, gv, d, n, sup, tan = collider_terms(c, k, body_q, x, h, g)
        gamma += gs
        grad += gv
        support += sup
        tangent += tan
        if d < d_min:
            d_min = d
            n_min = n
            k_min = k
        b = c.body[k]
        if b >= 0 and gs > 0.0:
            flux += wp.dot(gv, body_point_velocity(c, body_q, body_qd, b, x))
    return gamma, grad, d_min, n_min, support, tangent, k_min, flux


@wp.func
def face_viscosity(
    p: wp.vec3, v: wp.vec3, axis: int, side: float, face: float, lo: wp.vec3, hi: wp.vec3, rho_i: float,
    rho0: float, h: float, ell: float, alpha: float, c0: float, kind: int,
) -> wp.vec3:
    """Artificial viscosity of one flat wall on a particle at local point p moving at v (local frame): the wall
    is a lattice of resting particles of spacing ``ell`` beyond the face at coordinate ``face`` on ``axis``
    (``side`` = +1: the wall is above it), registered to the face and bounded tangentially by ``lo``/``hi``,
    as the boundary particles of a particle-wall model (DualSPHysics's DBC) are."""
    a = wp.vec3(0.0)
    t1 = (axis + 1) % 3
    t2 = (axis + 2) % 3
    layers = int(wp.ceil(h / ell))
    j1 = int(wp.floor((p[t1] - h - lo[t1]) / ell))
    j2 = int(wp.floor((p[t2] - h - lo[t2]) / ell))
    span = int(wp.ceil(2.0 * h / ell)) + 1
    m_w = rho0 * ell * ell * ell
    for m in range(layers):
        for a1 in range(span):
            u = lo[t1] + (float(j1 + a1) + 0.5) * ell
            if u < lo[t1] or u > hi[t1]:
                continue
            for a2 in range(span):
                w2 = lo[t2] + (float(j2 + a2) + 0.5) * ell
                if w2 < lo[t2] or w2 > hi[t2]:
                    continue
                xw = wp.vec3(0.0)
                xw[axis] = face + side * (float(m) + 0.5) * ell
                xw[t1] = u
                xw[t2] = w2
                r = p - xw
                if wp.dot(r, r) >= h * h:
                    continue
                a += artificial_viscosity(r, v, rho_i, rho0, m_w, h, ell, alpha, c0, kind)
    return a


@wp.func
def wall_viscosity_accel(
    c: Colliders, x: wp.vec3, v: wp.vec3, world: int, rho_i: float, rho0: float, h: float, ell: float, c0: float,
    kind: int,
) -> wp.vec3:
    """Artificial-viscosity acceleration of the walls with ``sph:wall_viscosity`` on a particle at x, v."""
    a = wp.vec3(0.0)
    far = wp.vec3(FAR)
    for k in range(c.count):
        alpha = c.wall_viscosity[k]
        if alpha[0] <= 0.0 and alpha[1] <= 0.0 and alpha[2] <= 0.0:
            continue
        w = c.world[k]
        if w >= 0 and w != world:
            continue
        X = c.transform[k]
        rot = wp.transform_get_rotation(X)
        p = wp.transform_point(wp.transform_inverse(X), x)
        vl = wp.quat_rotate_inv(rot, v)
        al = wp.vec3(0.0)
        if c.geo_type[k] == GEO_PLANE:
            if p[2] < h:
                al = face_viscosity(p, vl, 2, -1.0, 0.0, -far, far, rho_i, rho0, h, ell, alpha[0], c0, kind)
        else:
            sc = c.scale[k]
            for axis in range(3):
                if alpha[axis] <= 0.0:
                    continue
                side = wp.where(p[axis] >= 0.0, 1.0, -1.0)
                if sc[axis] - side * p[axis] < h:
                    al += face_viscosity(p, vl, axis, side, side * sc[axis], -sc, sc, rho_i, rho0, h, ell,
                                         alpha[axis], c0, kind)
        a += wp.quat_rotate(rot, al)
    return a


def build_colliders(model: newton.Model, kernel: str, support_ratio: float = 2.0,
                    gathered: ColliderShapes | None = None) -> Colliders:
    """Collect the model's particle-colliding shapes (``gathered``, or :func:`~sphere_newton.colliders.
    gather_colliders` of the model) into a :class:`Colliders` struct (the wall calibration for a fluid of
    support radius ``support_ratio`` x spacing).

    Raises ``ValueError`` naming the shape for shape types the fluid cannot use as a boundary.
    """
    device = model.device
    g = gathered if gathered is not None else gather_colliders(model, user="the SPH boundary")
    idx = g.indices
    types = model.shape_type.numpy() if model.shape_count else np.zeros(0, np.int32)
    sph = getattr(model, "sph", None)
    c = Colliders()
    g.fill(c)
    c.container = g.container
    container = g.container.numpy()
    table = _wall_table(kernel, support_ratio)
    c.wall_table = wp.array(table[0].reshape(-1, 4).astype(np.float32), dtype=wp.vec4, device=device)
    c.wall_stretch = table[2]
    c.wall_shift = 0.5 / support_ratio * (1.0 - table[2]) + table[1]
    c.wall_offset = table[1]
    c.wall_moment = wp.array(table[3].astype(np.float32), dtype=wp.vec2, device=device)
    visc_all = getattr(sph, "wall_viscosity", None)
    visc = visc_all.numpy()[idx] if visc_all is not None and len(idx) else np.zeros((max(len(idx), 1), 3))
    body = model.shape_body.numpy()[idx] if len(idx) else np.zeros(0, np.int32)
    for row, s in enumerate(idx):
        if not np.any(visc[row]):
            continue
        label = model.shape_label[s] if getattr(model, "shape_label", None) else str(s)
        if not np.all((visc[row] >= 0.0) & (visc[row] <= 1.0)):
            raise ValueError(f"shape {label!r}: sph:wall_viscosity must be in [0, 1]; got {tuple(visc[row])}")
        plane = int(types[s]) == int(newton.GeoType.PLANE)
        box_container = int(types[s]) == int(newton.GeoType.BOX) and container[row] != 0
        if not (plane or box_container) or body[row] >= 0:
            raise ValueError(f"shape {label!r}: sph:wall_viscosity is supported on static box containers and "
                             "planes only")
    c.wall_viscosity = wp.array(visc.astype(np.float32), dtype=wp.vec3, device=device)
    c.viscous = int(np.any(visc > 0.0))
    slip_all = getattr(sph, "no_slip", None)
    no_slip = slip_all.numpy()[idx] if slip_all is not None and len(idx) else np.ones((max(len(idx), 1), 3))
    if np.any((no_slip != 0.0) & (no_slip != 1.0)):
        raise ValueError(f"sph:no_slip must be 0 (free-slip) or 1 (no-slip) per axis; got {no_slip.tolist()}")
    c.no_slip = wp.array(no_slip.astype(np.float32), dtype=wp.vec3, device=device)
    c.body_com = model.body_com if model.body_count else wp.zeros(1, dtype=wp.vec3, device=device)
    c.moving = int(bool(np.any(body >= 0)))
    return c


_WALL_TABLES: dict[tuple[str, float], tuple[np.ndarray, float, float, np.ndarray]] = {}


def _wall_table(kernel: str, ratio: float = 2.0) -> tuple[np.ndarray, float, float, np.ndarray]:
    key = (kernel, float(ratio))
    if key not in _WALL_TABLES:
        table = wall_fraction_table(kernel)
        offset = wall_offset(kernel, table, ratio)
        _WALL_TABLES[key] = (table, offset, wall_stretch(kernel, table, offset, ratio), wall_moment_table(kernel))
    return _WALL_TABLES[key]


def wall_layer_weight(kernel: str, support_ratio: float = 2.0) -> float:
    """The sum ``l sum_k |grad gamma|((k + 1/2) l)`` over the layers of a lattice of spacing ``l`` resting on a
    flat wall: what the wall's shear weight ``|grad gamma|`` adds up to through the fluid next to it, so that
    dividing by it makes the shear stress per unit wall area exact (:mod:`~sphere_newton.sph.wall_friction`)."""
    table, offset, stretch, _ = _wall_table(kernel, support_ratio)
    shift = 0.5 / support_ratio * (1.0 - stretch) + offset
    n = WALL_TABLE_NODES
    nodes = np.linspace(-1.0, 1.0, n)
    slope = table.reshape(n, n, n, 4)[:, -1, -1, 1]
    total = 0.0
    for k in range(int(np.ceil(support_ratio)) + 2):
        q = stretch * (k + 0.5) / support_ratio + shift
        if q < 1.0:
            total += float(np.interp(q, nodes, slope)) * stretch / support_ratio
    return total

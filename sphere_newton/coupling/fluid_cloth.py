# SPDX-License-Identifier: Apache-2.0
"""Fluid <-> cloth, two-way: a contact constraint between a fluid particle and a cloth triangle.

The seed's order, in every fluid substep: the fluid predicts its positions (``advance_position``), the
collision detection runs on that prediction, the fluid's second update uses the result, then both go on.
Detection is continuous: the particle's path over the substep, from ``x_old`` to the predicted ``x``, is swept
against each triangle near it (the side the particle starts on is the side it must stay on), so a fast jet
cannot tunnel through. A contact is the XPBD constraint

    C = s n . (x_p - (b0 x_a + b1 x_b + b2 x_c)) - (thickness + r_p) >= 0

(``n`` the triangle normal, ``s`` the starting side, ``b`` the barycentric coordinates of the contact point,
``r_p`` the particle radius), solved with the inverse masses of the particle and the three vertices, so the
fluid gives the cloth exactly the momentum it loses. Contacts are solved Jacobi-style over a few iterations;
each contact's multiplier is divided by the largest number of contacts sharing its particle or one of its
vertices, which keeps the momentum exchange exact while averaging. Then a few *side passes* make sure no
particle is left on the wrong side: each projects only the contacts whose particle is behind the triangle's
plane (or less than ``SIDE_MARGIN`` of its contact distance in front), to that small margin rather than to the
full contact distance, again moving both sides and averaged over those contacts only. The target matters: a
light cloth vertex between particles on both sides of the cloth, projected a full contact distance (thickness
plus a particle radius) away from one, is thrown past the other; the next pass throws it back (measured in the
Bunny scene: a vertex moved 2 to 4 cm per pass, back and forth, until a triangle was left swept over a
particle, docs/coupling.md). Restoring the side only moves it by the penetration plus the margin, which keeps
it between them.
(The last pass once projected each contact in full, not averaged: a vertex under several particles got the sum
of their corrections and was thrown at up to 118 m/s; see docs/envs.md.) Velocities change only by the part of
a correction that stops the particle approaching the triangle (``approach_only``, the default: relative normal
velocity brought to 0, never past it, the same multiplier on both sides, :func:`project_contact`), so a
correction of a penetration the step did not make carries no velocity; ``approach_only=False`` keeps the
earlier rule, velocities following the position changes (``dv = dx / dt``).
A particle whose path still passes through a triangle after the side passes (they can stop short where the
cloth folds, or has just swept over it) is put back on its side by a last *repair* pass that moves the particle
alone, a margin in front of each such triangle in turn (:func:`repair_particle`): never more than a contact
distance, and nothing at all in a resolve the side passes finished.
Crossings are counted as a diagnostic by an independent continuous test: particle and triangle both moving
linearly over the substep (the cloth from before its last step), a crossing is a change of side whose crossing
point lies inside the triangle.
"""

from __future__ import annotations

import numpy as np
import warp as wp

import newton

from ..cloth.collision import closest_on_triangle
from ..launch_args import StructCache
from ..sph.diagnostics import diverged
from ..sph.params import is_fluid

BARY_EPS = wp.constant(1.0e-4)
# the side passes leave a particle this fraction of its contact distance (thickness + r_p) in front of the
# triangle: enough above float32 round-off that the next test still sees it on its side, small against the gap
# between particles on the two sides of the cloth
SIDE_MARGIN = wp.constant(0.1)
HIT_SLOTS = wp.constant(8)  # contacts per particle a count keeps for its solve (the CPU's one-thread resolve)
# the CPU's one-thread resolve: a particle's contact pass records its nearby centroids (up to CAND_SLOTS, within
# CAND_SLACK of its contact distance more than its reach), which its later passes, the repair pass and the
# crossing count, in this resolve and the ones after it, scan instead of a grid query while the particle and the
# cloth stay within that slack of where they were recorded
CAND_SLOTS = wp.constant(32)
CAND_SLACK = wp.constant(0.5)
CAND_QUERY = wp.constant(0)
CAND_RECORD = wp.constant(1)
CAND_REUSE = wp.constant(2)
REPAIR_SWEEPS = wp.constant(4)  # the repair pass's sweeps over a particle's triangles, at most


@wp.kernel
def triangle_centroids(tris: wp.array[wp.vec3i], x: wp.array[wp.vec3], out: wp.array[wp.vec3]):
    t = wp.tid()
    f = tris[t]
    out[t] = (x[f[0]] + x[f[1]] + x[f[2]]) / 3.0


@wp.func
def barycentric(q: wp.vec3, e1: wp.vec3, e2: wp.vec3) -> wp.vec3:
    """Barycentric coordinates (of a, b, c) of ``a + q`` projected onto the plane of the edges e1 = b - a,
    e2 = c - a."""
    d00 = wp.dot(e1, e1)
    d01 = wp.dot(e1, e2)
    d11 = wp.dot(e2, e2)
    d20 = wp.dot(q, e1)
    d21 = wp.dot(q, e2)
    den = d00 * d11 - d01 * d01
    if den <= 1.0e-24:
        return wp.vec3(-1.0)
    v = (d11 * d20 - d01 * d21) / den
    w = (d00 * d21 - d01 * d20) / den
    return wp.vec3(1.0 - v - w, v, w)


@wp.func
def start_side(xo: wp.vec3, a0: wp.vec3, b0: wp.vec3, c0: wp.vec3, n: wp.vec3, xn: wp.vec3) -> float:
    """The side (+1/-1 along ``n``) the particle started on: relative to the triangle as it was when that
    start position was last made valid (before the cloth's latest step), so a triangle the cloth's step swept
    over a particle still pushes it back to its own side."""
    n0 = wp.cross(b0 - a0, c0 - a0)
    so = wp.dot(xo - a0, n0)
    if so == 0.0:
        so = -wp.dot(xn - xo, n0)
    s = float(1.0)
    if so * wp.dot(n0, n) < 0.0:
        s = -1.0
    return s


@wp.func
def signed_volume(p: wp.vec3, a: wp.vec3, b: wp.vec3, c: wp.vec3) -> float:
    return wp.dot(p - a, wp.cross(b - a, c - a))


@wp.func
def crossing_point(xo: wp.vec3, xn: wp.vec3, a0: wp.vec3, b0: wp.vec3, c0: wp.vec3, a1: wp.vec3, b1: wp.vec3,
                   c1: wp.vec3) -> wp.vec4:
    """Continuous point-triangle test, particle and triangle both moving linearly (start: xo and a0 b0 c0,
    end: xn and a1 b1 c1). Returns (barycentric coordinates, 1) of the point where the particle passes
    through the triangle's plane if the signed volume changes sign (root by bisection), else w = 0."""
    f0 = signed_volume(xo, a0, b0, c0)
    f1 = signed_volume(xn, a1, b1, c1)
    if f0 * f1 >= 0.0:
        return wp.vec4(0.0)
    lo = float(0.0)
    hi = float(1.0)
    flo = f0
    for _k in range(16):
        mid = 0.5 * (lo + hi)
        fm = signed_volume(wp.lerp(xo, xn, mid), wp.lerp(a0, a1, mid), wp.lerp(b0, b1, mid), wp.lerp(c0, c1, mid))
        if fm * flo <= 0.0:
            hi = mid
        else:
            lo = mid
            flo = fm
    tc = 0.5 * (lo + hi)
    a = wp.lerp(a0, a1, tc)
    bc = barycentric(wp.lerp(xo, xn, tc) - a, wp.lerp(b0, b1, tc) - a, wp.lerp(c0, c1, tc) - a)
    return wp.vec4(bc[0], bc[1], bc[2], 1.0)


@wp.func
def inside(bc: wp.vec3) -> bool:
    return bc[0] >= -BARY_EPS and bc[1] >= -BARY_EPS and bc[2] >= -BARY_EPS


@wp.func
def apart(xo: wp.vec3, xn: wp.vec3, a: wp.vec3, b: wp.vec3, c: wp.vec3, a0: wp.vec3, b0: wp.vec3, c0: wp.vec3,
          gap: float) -> bool:
    """The box of the particle's path ``xo -> xn`` and the box of the triangle at both times (which holds it at
    every time between, the vertices moving linearly) are more than ``gap`` apart on some axis (each box widened
    by ``BARY_EPS`` of the triangle's size, the tolerance of :func:`inside`): no contact of
    :func:`swept_contact` and no crossing is possible, so both are skipped. A cheap test that leaves every
    result as it was."""
    lo = wp.min(wp.min(wp.min(a, b), wp.min(c, a0)), wp.min(b0, c0))
    hi = wp.max(wp.max(wp.max(a, b), wp.max(c, a0)), wp.max(b0, c0))
    ext = hi - lo
    g = gap + 4.0 * BARY_EPS * wp.max(ext[0], wp.max(ext[1], ext[2])) + 1.0e-6
    plo = wp.min(xo, xn)
    phi = wp.max(xo, xn)
    return (plo[0] > hi[0] + g or plo[1] > hi[1] + g or plo[2] > hi[2] + g or phi[0] < lo[0] - g
            or phi[1] < lo[1] - g or phi[2] < lo[2] - g)


@wp.func
def swept_contact(xo: wp.vec3, xn: wp.vec3, a: wp.vec3, b: wp.vec3, c: wp.vec3, a0: wp.vec3, b0: wp.vec3,
                  c0: wp.vec3, band: float):
    """Contact test of a particle moving ``xo -> xn`` against triangle (a, b, c), which was at (a0, b0, c0)
    when ``xo`` was last valid (before the cloth's latest step).

    Returns (hit, C, signed normal, barycentric coordinates). A hit is (1) a continuous crossing: particle and
    triangle moving linearly, the particle passes through the triangle (this also catches a triangle the
    cloth's step swept over the particle); (2) the particle ends within ``band`` in front of the triangle,
    inside its footprint; or (3) it started within ``band`` of the triangle itself (its closest point)."""
    zero = wp.vec3(0.0)
    if apart(xo, xn, a, b, c, a0, b0, c0, band):
        return False, 0.0, zero, zero
    e1 = b - a
    e2 = c - a
    nrm = wp.cross(e1, e2)
    nl = wp.length(nrm)
    if nl < 1.0e-12:
        return False, 0.0, zero, zero
    n = nrm / nl
    s = start_side(xo, a0, b0, c0, n, xn)
    ns = n * s
    d1 = wp.dot(xn - a, ns)
    if d1 >= band:
        return False, 0.0, zero, zero
    cross = crossing_point(xo, xn, a0, b0, c0, a, b, c)
    bc = wp.vec3(cross[0], cross[1], cross[2])
    if cross[3] > 0.0 and inside(bc):
        return True, d1 - band, ns, bc
    if d1 >= 0.0:
        bc = barycentric(xn - a, e1, e2)
        if inside(bc):
            return True, d1 - band, ns, bc
    if wp.dot(xo - a, ns) > band:
        return False, 0.0, zero, zero
    bc = closest_on_triangle(xo, a, b, c)
    q = a * bc[0] + b * bc[1] + c * bc[2]
    if wp.length(xo - q) >= band:
        return False, 0.0, zero, zero
    return True, d1 - band, ns, bc


@wp.func
def step_dt(substep_dt: wp.array[wp.float32], dt: float) -> float:
    """The step the position changes happen in: ``dt`` if given (> 0), else the fluid's substep."""
    if dt > 0.0:
        return dt
    return substep_dt[0]


@wp.func
def fluid_band(radius: wp.array[float], i: int, thickness: float) -> float:
    return thickness + radius[i]


@wp.struct
class ContactPass:
    """What a resolve's passes read and write: the centroid grid, the triangles, the particles (fluid and
    cloth share the model's arrays), the accumulators and the counters."""

    grid: wp.uint64
    query_radius: float
    travel: float
    """The part of ``query_radius`` that allows for a particle's motion over the step (one fluid spacing)."""
    motion: wp.array[float]
    """With ``cull``: the farthest a cloth vertex has moved since the reference (``x_ref``), at the start of the
    resolve."""
    tris: wp.array[wp.vec3i]
    centroids: wp.array[wp.vec3]
    """The triangle centroids the grid holds (where the resolve started)."""
    cloth_ids: wp.array[wp.int32]
    thickness: float
    flags: wp.array[wp.int32]
    rest_density: wp.array[float]
    radius: wp.array[float]
    world: wp.array[wp.int32]
    fluid_inv_mass: wp.array[float]
    cloth_inv_mass: wp.array[float]
    status: wp.array[wp.int32]
    substep_dt: wp.array[wp.float32]
    x_old: wp.array[wp.vec3]
    x_ref: wp.array[wp.vec3]
    x: wp.array[wp.vec3]
    v: wp.array[wp.vec3]
    count: wp.array[float]
    own_count: wp.array[float]
    delta: wp.array[wp.vec3]
    delta_v: wp.array[wp.vec3]
    """The cloth vertices' gathered velocity changes (the contacts' normal impulses)."""
    contacts: wp.array[wp.int32]
    crossings: wp.array[wp.int32]
    hit_tri: wp.array[wp.int32]
    """With ``cull``: the first ``HIT_SLOTS`` contacts each particle's count found (triangle, C, signed normal,
    barycentric coordinates), which its solve then projects without a second query."""
    hit_c: wp.array[float]
    hit_n: wp.array[wp.vec3]
    hit_bc: wp.array[wp.vec3]
    cand: wp.array[wp.int32]
    """With ``cull``: each particle's recorded centroids (``CAND_SLOTS`` a particle, :func:`count_particle`)."""
    cand_n: wp.array[wp.int32]
    """How many were recorded (-1: none, a query each pass)."""
    cand_x: wp.array[wp.vec3]
    cand_xo: wp.array[wp.vec3]
    cand_r: wp.array[float]
    """Where they were recorded (the particle's path's end and start) and within what distance of the end [m]."""
    cand_travel: wp.array[wp.float64]
    """``cloth_travel[1]`` when they were recorded."""
    cloth_travel: wp.array[wp.float64]
    """With ``cull``: [0] the cloth's travel so far [m], a bound on how far any cloth vertex has moved between two
    of its values (each resolve adds its cloth motion and each pass its largest correction); [1] its value at the
    start of this resolve, where the grid's centroids were taken."""
    bounds: wp.array[wp.vec3]
    """Lower and upper corner of the centroids in the grid, widened by two query radii: a particle outside
    finds no triangle in the grid's query (``cull``)."""
    cull: int
    dt: float
    approach_only: int
    """1: a correction's velocity only cancels the approach (:func:`project_contact`); 0: ``dv = dx / dt``."""


@wp.func
def far_from_cloth(a: ContactPass, xn: wp.vec3) -> bool:
    """No centroid of the grid lies in the cells a query at ``xn`` visits (``a.cull`` on)."""
    if a.cull == 0:
        return False
    lo = a.bounds[0]
    hi = a.bounds[1]
    return xn[0] < lo[0] or xn[1] < lo[1] or xn[2] < lo[2] or xn[0] > hi[0] or xn[1] > hi[1] or xn[2] > hi[2]


@wp.func
def reach(a: ContactPass, xo: wp.vec3, xn: wp.vec3) -> float:
    """How far from ``xn`` a triangle's centroid can be and still make a contact: the query radius, its
    allowance for the particle's motion (one spacing) replaced, with ``cull``, by the particle's own motion
    plus the cloth's farthest (a crossing happens where the particle and the moving triangle meet), if less."""
    if a.cull == 0:
        return a.query_radius
    return a.query_radius - a.travel + wp.min(a.travel, wp.length(xn - xo) + a.motion[0])


@wp.func
def near(a: ContactPass, t: int, xn: wp.vec3, r: float) -> bool:
    """Triangle ``t``'s centroid lies within ``r`` of ``xn`` (a grid query visits whole cells, a cube two to
    three radii wide: the triangles in its corners are too far for a contact)."""
    d = a.centroids[t] - xn
    return wp.dot(d, d) <= r * r


@wp.func
def count_triangle(a: ContactPass, i: int, t: int, xo: wp.vec3, xn: wp.vec3, band: float, final: int,
                   own: float) -> float:
    """:func:`count_particle`'s test of one nearby triangle ``t``; returns the particle's contacts so far."""
    f = a.tris[t]
    if a.world[f[0]] != a.world[i]:
        return own
    x = a.x
    x_ref = a.x_ref
    hit, C, ns, bc = swept_contact(xo, xn, x[f[0]], x[f[1]], x[f[2]], x_ref[f[0]], x_ref[f[1]], x_ref[f[2]], band)
    if hit and (final == 0 or C + band < SIDE_MARGIN * band):
        slot = int(own)
        if a.cull != 0 and slot < HIT_SLOTS:  # kept for solve_particle, which would find the same
            k = i * HIT_SLOTS + slot
            a.hit_tri[k] = t
            a.hit_c[k] = C
            a.hit_n[k] = ns
            a.hit_bc[k] = bc
        wp.atomic_add(a.count, f[0], 1.0)
        wp.atomic_add(a.count, f[1], 1.0)
        wp.atomic_add(a.count, f[2], 1.0)
        return own + 1.0
    return own


@wp.func
def candidates_hold(a: ContactPass, i: int, xo: wp.vec3, xn: wp.vec3, r: float, band: float) -> bool:
    """Particle ``i``'s recorded candidates (:func:`count_particle`, ``CAND_RECORD``) hold every triangle that
    can touch its path ``xo -> xn``: they are all the centroids within ``cand_r`` of where they were recorded (a
    ball that still holds the one of radius ``r`` about ``xn`` when the centroids' own motion since is added),
    less those whose box was more than ``CAND_SLACK`` past the contact distance from the particle's path then
    (:func:`apart`), which the path's ends and the cloth have not since closed."""
    if a.cand_n[i] < 0:
        return False
    moved = float(a.cloth_travel[0] - a.cand_travel[i])  # the cloth since the recording resolve started
    rebuilt = float(a.cloth_travel[1] - a.cand_travel[i])  # the centroids since then (0 in the same resolve)
    d = wp.length(xn - a.cand_x[i])
    shift = wp.max(d, wp.length(xo - a.cand_xo[i]))
    return d + r + 1.001 * rebuilt <= a.cand_r[i] and shift + 1.001 * moved <= CAND_SLACK * band


@wp.func
def box_apart(a: ContactPass, t: int, xo: wp.vec3, xn: wp.vec3, gap: float) -> bool:
    """:func:`apart` for triangle ``t`` at its current and reference positions."""
    f = a.tris[t]
    return apart(xo, xn, a.x[f[0]], a.x[f[1]], a.x[f[2]], a.x_ref[f[0]], a.x_ref[f[1]], a.x_ref[f[2]], gap)


@wp.func
def count_particle(a: ContactPass, i: int, final: int, mode: int) -> float:
    """How many contacts fluid particle ``i`` takes part in (each also counted at the triangle's three
    vertices); with ``final``, a side pass: only those whose particle is behind the triangle's plane or within
    the side margin.

    ``mode``: ``CAND_QUERY`` a grid query; ``CAND_REUSE`` the particle's recorded centroids instead of a query
    where they still hold every one in reach (:func:`candidates_hold`), else a query; ``CAND_RECORD`` the same,
    but a query also records the centroids within a slack more than the reach (the CPU's contact passes). In
    the resolve that recorded them the candidates are the triangles of a query in the query's order (a query
    visits cells in a fixed order, a smaller one a subset of a larger's), so the same results; in a later one
    the same triangles, in the order of the grid they were recorded from."""
    a.own_count[i] = 0.0
    if not is_fluid(a.flags, a.rest_density, i) or diverged(a.status):
        return 0.0
    xo = a.x_old[i]
    xn = a.x[i]
    if far_from_cloth(a, xn):
        return 0.0
    own = float(0.0)
    band = fluid_band(a.radius, i, a.thickness)
    r = reach(a, xo, xn)
    if mode != CAND_QUERY and candidates_hold(a, i, xo, xn, r, band):
        for s in range(a.cand_n[i]):
            t = a.cand[i * CAND_SLOTS + s]
            if near(a, t, xn, r):
                own = count_triangle(a, i, t, xo, xn, band, final, own)
    else:
        rq = r
        if mode == CAND_RECORD:
            rq = r + CAND_SLACK * band
        query = wp.hash_grid_query(a.grid, xn, rq)
        t = int(0)
        m = int(0)
        while wp.hash_grid_query_next(query, t):
            if mode == CAND_RECORD and near(a, t, xn, rq) and not box_apart(a, t, xo, xn, band + CAND_SLACK * band):
                if m < CAND_SLOTS:
                    a.cand[i * CAND_SLOTS + m] = t
                m += 1
            if near(a, t, xn, r):
                own = count_triangle(a, i, t, xo, xn, band, final, own)
        if mode == CAND_RECORD:
            a.cand_n[i] = -1  # too many to keep: a query each pass
            if m <= CAND_SLOTS:
                a.cand_n[i] = m
                a.cand_x[i] = xn
                a.cand_xo[i] = xo
                a.cand_r[i] = rq
                a.cand_travel[i] = a.cloth_travel[1]
    a.own_count[i] = own
    return own


@wp.func
def solve_particle(a: ContactPass, i: int, final: int):
    """Project fluid particle ``i``'s contacts (Jacobi; vertex corrections gathered in ``a.delta``).

    With ``final`` (a side pass) only contacts whose particle is behind the triangle's plane or less than
    ``SIDE_MARGIN`` of its contact distance in front are projected, to that margin (not to the full contact
    distance), each divided by the largest count of such contacts at its particle or vertices
    (:func:`count_particle` with ``final``), so a light vertex shared by several of them is not moved by the sum
    of their corrections; momentum stays exact."""
    if not is_fluid(a.flags, a.rest_density, i) or diverged(a.status):
        return
    own = a.own_count[i]  # this particle's contacts, counted by count_particle on the same positions
    if own == 0.0:
        return
    xo = a.x_old[i]
    xn = a.x[i]
    band = fluid_band(a.radius, i, a.thickness)
    wp_ = a.fluid_inv_mass[i]
    wp.atomic_add(a.contacts, 0, 1)
    h = step_dt(a.substep_dt, a.dt)
    dxp = wp.vec3(0.0)
    dvp = wp.vec3(0.0)
    if a.cull != 0 and own <= float(HIT_SLOTS):
        # the contacts count_particle found and kept, in the order it found them
        for s in range(int(own)):
            k = i * HIT_SLOTS + s
            dx, dv = project_contact(a, i, a.tris[a.hit_tri[k]], a.hit_c[k], a.hit_n[k], a.hit_bc[k], wp_, own, band,
                                     final, h)
            dxp = dxp + dx
            dvp = dvp + dv
    else:
        x = a.x
        x_ref = a.x_ref
        r = reach(a, xo, xn)
        query = wp.hash_grid_query(a.grid, xn, r)
        t = int(0)
        while wp.hash_grid_query_next(query, t):
            if not near(a, t, xn, r):
                continue
            f = a.tris[t]
            if a.world[f[0]] != a.world[i]:
                continue
            hit, C, ns, bc = swept_contact(xo, xn, x[f[0]], x[f[1]], x[f[2]], x_ref[f[0]], x_ref[f[1]], x_ref[f[2]],
                                           band)
            if not hit:
                continue
            if final != 0 and C + band >= SIDE_MARGIN * band:  # a side pass: only particles behind or at the margin
                continue
            dx, dv = project_contact(a, i, f, C, ns, bc, wp_, own, band, final, h)
            dxp = dxp + dx
            dvp = dvp + dv
    a.x[i] = xn + dxp
    if a.approach_only != 0:
        a.v[i] = a.v[i] + dvp
    else:
        a.v[i] = a.v[i] + dxp / h  # dx / dt, summed as before approach_only existed (the same bits)


@wp.func
def project_contact(a: ContactPass, i: int, f: wp.vec3i, C: float, ns: wp.vec3, bc: wp.vec3, wp_: float, own: float,
                    band: float, final: int, h: float):
    """One contact's projection: the vertex corrections gathered in ``a.delta`` (positions) and ``a.delta_v``
    (velocities); returns the particle's (position, velocity) changes.

    The positions move by the full projection; with ``a.approach_only`` the velocities only by the part of it
    that stops the particle approaching the triangle (their relative normal velocity, particle minus the
    triangle's at the contact point, brought up to 0, not beyond), the same multiplier on both sides, so
    momentum stays exact. A position correction of a penetration the motion over this step did not make (a
    particle pressed into a loaded cloth, a triangle swept over it) carries no velocity: converted at
    ``dx / dt`` it threw particles out at tens of m/s (docs/coupling.md, the sheet scene)."""
    if final != 0:  # a side pass: restore the side, to the margin only
        C = C + band - SIDE_MARGIN * band
    w0 = a.cloth_inv_mass[f[0]]
    w1 = a.cloth_inv_mass[f[1]]
    w2 = a.cloth_inv_mass[f[2]]
    denom = wp_ + w0 * bc[0] * bc[0] + w1 * bc[1] * bc[1] + w2 * bc[2] * bc[2]
    if denom <= 0.0:
        return wp.vec3(0.0), wp.vec3(0.0)
    count = a.count
    share = wp.max(wp.max(own, count[f[0]]), wp.max(count[f[1]], count[f[2]]))
    lam = -C / denom / share
    wp.atomic_add(a.delta, f[0], ns * (-w0 * bc[0] * lam))
    wp.atomic_add(a.delta, f[1], ns * (-w1 * bc[1] * lam))
    wp.atomic_add(a.delta, f[2], ns * (-w2 * bc[2] * lam))
    v = a.v
    vc = v[f[0]] * bc[0] + v[f[1]] * bc[1] + v[f[2]] * bc[2]
    vn = wp.dot(v[i] - vc, ns)  # < 0: approaching
    # the velocity multiplier [kg m/s]: what cancels the approach, shared like the position's, at most the
    # position's own (lam / h, the dx / dt rule) and of its sign
    mu = float(0.0)
    if lam > 0.0:
        mu = wp.min(lam / h, wp.max(-vn, 0.0) / denom / share)
    elif lam < 0.0:
        mu = wp.max(lam / h, wp.min(-vn, 0.0) / denom / share)
    if a.approach_only == 0:
        mu = lam / h  # every position correction as velocity (dx / dt)
    wp.atomic_add(a.delta_v, f[0], ns * (-w0 * bc[0] * mu))
    wp.atomic_add(a.delta_v, f[1], ns * (-w1 * bc[1] * mu))
    wp.atomic_add(a.delta_v, f[2], ns * (-w2 * bc[2] * mu))
    return ns * (wp_ * lam), ns * (wp_ * mu)


@wp.func
def apply_vertex(a: ContactPass, i: int) -> float:
    """Move cloth vertex ``i`` by its gathered correction (velocity too) and clear its accumulators; returns the
    correction's length."""
    d = a.delta[i]
    a.x[i] = a.x[i] + d
    if a.approach_only != 0:
        a.v[i] = a.v[i] + a.delta_v[i]
    else:
        a.v[i] = a.v[i] + d / step_dt(a.substep_dt, a.dt)  # dx / dt (the same bits as before approach_only)
    a.delta[i] = wp.vec3(0.0)
    a.delta_v[i] = wp.vec3(0.0)
    a.count[i] = 0.0
    return wp.length(d)


@wp.func
def crossing_of(a: ContactPass, i: int, t: int, xo: wp.vec3, xn: wp.vec3) -> bool:
    """Particle ``i``'s path ``xo -> xn`` passes through triangle ``t`` (both moving linearly, the triangle from
    ``x_ref`` to ``x``), inside its footprint."""
    f = a.tris[t]
    if a.world[f[0]] != a.world[i]:
        return False
    x = a.x
    x_ref = a.x_ref
    if apart(xo, xn, x[f[0]], x[f[1]], x[f[2]], x_ref[f[0]], x_ref[f[1]], x_ref[f[2]], 0.0):
        return False
    cross = crossing_point(xo, xn, x_ref[f[0]], x_ref[f[1]], x_ref[f[2]], x[f[0]], x[f[1]], x[f[2]])
    return cross[3] > 0.0 and inside(wp.vec3(cross[0], cross[1], cross[2]))


@wp.func
def side_restored(a: ContactPass, t: int, xo: wp.vec3, xn: wp.vec3, band: float) -> wp.vec3:
    """``xn`` moved along triangle ``t``'s normal to ``SIDE_MARGIN`` of the contact distance ``band`` in front of
    it, on the side the particle started on (unchanged if it is there already, or if that is farther than
    ``band``: a particle that deep behind is left to the crossing count, not thrown through the fluid)."""
    f = a.tris[t]
    p0 = a.x[f[0]]
    nrm = wp.cross(a.x[f[1]] - p0, a.x[f[2]] - p0)
    nl = wp.length(nrm)
    if nl < 1.0e-12:
        return xn
    n = nrm / nl
    ns = n * start_side(xo, a.x_ref[f[0]], a.x_ref[f[1]], a.x_ref[f[2]], n, xn)
    d = wp.dot(xn - p0, ns)
    target = SIDE_MARGIN * band
    if d >= target or target - d > band:
        return xn
    return xn + ns * (target - d)


@wp.func
def repair_triangle(a: ContactPass, i: int, t: int, xo: wp.vec3, x0: wp.vec3, xn: wp.vec3, r: float, band: float,
                    sweep: int, moved: int, first: int):
    """:func:`repair_particle`'s step for one nearby triangle ``t``: the particle, now at ``xn``, put back on its
    side if its path crosses ``t``. Returns (its position, whether a sweep moved it, the first triangle the
    unmoved path crosses)."""
    x = xn
    m = moved
    f = first
    if near(a, t, x0, r) and crossing_of(a, i, t, xo, xn):
        if sweep == 0 and moved == 0 and first < 0:
            f = t
        x = side_restored(a, t, xo, xn, band)
        if wp.length(x - xn) > 0.0:
            m = 1
    return x, m, f


@wp.func
def repair_particle(a: ContactPass, i: int, mode: int, count: int) -> bool:
    """After the side passes: a fluid particle whose path still passes through a triangle (the passes share each
    correction among the contacts at a vertex, Jacobi-style, and can stop short where the cloth folds or has
    just swept over it) goes back to the side it started on, ``SIDE_MARGIN`` of its contact distance in front of
    that triangle, one triangle after the other. Only the particle moves (by less than a contact distance), the
    cloth stays as the passes left it. Where nothing crosses, as in a resolve without crossings, nothing
    changes.

    Returns whether the particle moved. With ``count``, a particle the pass did not move has its crossings
    counted here (its first sweep made :func:`crossing_particle`'s tests, on the same triangles in the same
    order): only a moved one needs the crossing count's own test."""
    if not is_fluid(a.flags, a.rest_density, i) or diverged(a.status):
        return False
    xo = a.x_old[i]
    x0 = a.x[i]
    if far_from_cloth(a, x0):
        return False
    band = fluid_band(a.radius, i, a.thickness)
    r = reach(a, xo, x0)
    xn = x0
    reuse = mode == CAND_REUSE and candidates_hold(a, i, xo, x0, r, band)
    first = int(-1)  # the first triangle the unmoved path crosses
    for sweep in range(REPAIR_SWEEPS):  # again while a move made a crossing of a triangle tested before it
        moved = int(0)
        if reuse:
            for s in range(a.cand_n[i]):
                xn, moved, first = repair_triangle(a, i, a.cand[i * CAND_SLOTS + s], xo, x0, xn, r, band, sweep,
                                                   moved, first)
        else:
            query = wp.hash_grid_query(a.grid, x0, r)
            t = int(0)
            while wp.hash_grid_query_next(query, t):
                xn, moved, first = repair_triangle(a, i, t, xo, x0, xn, r, band, sweep, moved, first)
        if moved == 0:
            break
    a.x[i] = xn
    if wp.length(xn - x0) > 0.0:
        return True
    if count != 0 and first >= 0:
        wp.atomic_add(a.crossings, 0, 1)
        a.crossings[1] = i
        a.crossings[2] = first
    return False


@wp.func
def crosses(a: ContactPass, i: int, t: int, xo: wp.vec3, xn: wp.vec3) -> bool:
    """:func:`crossing_particle`'s test of one nearby triangle ``t`` (counted if it crosses)."""
    if crossing_of(a, i, t, xo, xn):
        wp.atomic_add(a.crossings, 0, 1)
        a.crossings[1] = i
        a.crossings[2] = t
        return True
    return False


@wp.func
def crossing_particle(a: ContactPass, i: int, mode: int):
    """Diagnostic, after the correction: continuous point-triangle test of fluid particle ``i`` against each
    nearby triangle, both moving linearly from the start of the substep (particle ``x_old``, cloth ``x_ref``
    as it was before its last step) to now. A crossing is a sign change of the signed volume whose root
    (found by bisection) lies inside the triangle."""
    if not is_fluid(a.flags, a.rest_density, i) or diverged(a.status):
        return
    xo = a.x_old[i]
    xn = a.x[i]
    if far_from_cloth(a, xn):
        return
    r = reach(a, xo, xn)
    if mode == CAND_REUSE and candidates_hold(a, i, xo, xn, r, fluid_band(a.radius, i, a.thickness)):
        for s in range(a.cand_n[i]):
            t = a.cand[i * CAND_SLOTS + s]
            if near(a, t, xn, r) and crosses(a, i, t, xo, xn):
                return
    else:
        query = wp.hash_grid_query(a.grid, xn, r)
        t = int(0)
        while wp.hash_grid_query_next(query, t):
            if near(a, t, xn, r) and crosses(a, i, t, xo, xn):
                return


@wp.kernel
def count_contacts(a: ContactPass, final: int):
    """First pass of a contact iteration (:func:`count_particle`), one thread per particle."""
    count_particle(a, wp.tid(), final, CAND_QUERY)


@wp.kernel
def solve_contacts(a: ContactPass, final: int):
    """Second pass (:func:`solve_particle`), one thread per particle."""
    solve_particle(a, wp.tid(), final)


@wp.kernel
def apply_cloth_delta(a: ContactPass):
    apply_vertex(a, a.cloth_ids[wp.tid()])


@wp.kernel
def repair_crossings(a: ContactPass):
    repair_particle(a, wp.tid(), CAND_QUERY, 0)


@wp.kernel
def count_crossings(a: ContactPass):
    crossing_particle(a, wp.tid(), CAND_QUERY)


@wp.func
def centroid_bounds(a: ContactPass, count: int):
    """The corners of the grid's centroids, widened by two query radii (a query visits the cells within a query
    radius of its point, cells one query radius wide), into ``a.bounds``."""
    lo = wp.vec3(1.0e30)
    hi = wp.vec3(-1.0e30)
    for t in range(count):
        c = a.centroids[t]
        lo = wp.min(lo, c)
        hi = wp.max(hi, c)
    margin = wp.vec3(2.0 * a.query_radius)
    a.bounds[0] = lo - margin
    a.bounds[1] = hi + margin
    m = float(0.0)
    for j in range(a.cloth_ids.shape[0]):
        k = a.cloth_ids[j]
        m = wp.max(m, wp.length(a.x[k] - a.x_ref[k]))
    a.motion[0] = m
    a.cloth_travel[0] = a.cloth_travel[0] + wp.float64(m)
    a.cloth_travel[1] = a.cloth_travel[0]


@wp.kernel
def resolve_serial(a: ContactPass, n: int, n_cloth: int, n_tris: int, iterations: int, side_passes: int,
                   crossings: int):
    """A whole resolve in one thread (the CPU, where a kernel's threads run one after the other anyway: the
    same passes in the same order as one launch per pass): contact iterations, side passes, the repair pass, the
    crossing count (of the particles the repair moved; it counts the others itself).
    Once a pass finds no contact at all nothing moves, so the later passes (which would find none either) are
    skipped. Each particle keeps its candidate triangles from one resolve to the next while they hold
    (:func:`candidates_hold`)."""
    centroid_bounds(a, n_tris)
    for k in range(iterations + side_passes):
        final = int(0)
        if k >= iterations:
            final = 1
        found = float(0.0)
        for i in range(n):
            found += count_particle(a, i, final, CAND_RECORD)
        if found == 0.0:
            break
        for i in range(n):
            solve_particle(a, i, final)
        moved = float(0.0)
        for j in range(n_cloth):
            moved = wp.max(moved, apply_vertex(a, a.cloth_ids[j]))
        a.cloth_travel[0] = a.cloth_travel[0] + wp.float64(moved)
    for i in range(n):
        if repair_particle(a, i, CAND_REUSE, crossings) and crossings != 0:
            crossing_particle(a, i, CAND_REUSE)


class FluidClothCoupling:
    """Two-way contact between the fluid of a :class:`~sphere_newton.sph.SolverSPH` and the triangles of a
    :class:`~sphere_newton.cloth.SolverClothXPBD` in the same model.

    Registered as a fluid substep hook (``fluid.substep_hooks``), so it runs inside every fluid substep;
    :class:`~sphere_newton.coupling.SceneStepper` also calls :meth:`before_cloth` / :meth:`after_cloth` around
    the cloth's step, which resolve the same contacts for the cloth's own motion. The stepper runs the cloth
    after every fluid substep (lock-step), so the cloth moves with the velocity the contacts gave it before
    the fluid touches it again.

    Args:
        fluid: The fluid solver (``neighbor_search="hashgrid"``).
        cloth: The cloth solver; its ``config.thickness`` plus each fluid particle's radius is the contact
            distance.
        iterations: Jacobi contact iterations per fluid substep (>= 1).
        side_passes: Side passes after them (>= 1): each restores the side of every particle behind a
            triangle's plane, to a small margin (``SIDE_MARGIN``).
        count_crossings: Run the crossing diagnostic (one extra kernel per contact pass).
        approach_only: A correction's velocity only cancels the particle's approach to the triangle (relative
            normal velocity to 0, never past it; momentum exact), positions still move by the whole projection.
            The default. False: velocities follow every position change (``dv = dx / dt``, the rule before
            2026-12-19), which throws a particle pressed into a loaded cloth out at up to tens of m/s
            (docs/coupling.md, the sheet).
    """

    def __init__(self, fluid, cloth, iterations: int = 3, side_passes: int = 3, count_crossings: bool = True,
                 approach_only: bool = True):
        for name, value in (("iterations", iterations), ("side_passes", side_passes)):
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} must be a positive integer; got {value!r}")
        if fluid.config.neighbor_search != "hashgrid":
            raise ValueError("SPHConfig.neighbor_search must be 'hashgrid' for coupling (particle order is shared)")
        if fluid.model is not cloth.model:
            raise ValueError("fluid and cloth must step the same model")
        self.fluid = fluid
        self.cloth = cloth
        self.model = model = fluid.model
        self.iterations = iterations
        self.side_passes = side_passes
        self.count_crossings = count_crossings
        self.approach_only = bool(approach_only)
        device = model.device
        n = max(model.particle_count, 1)
        self.tri_count = cloth.triangle_count
        self.x_old = wp.zeros(n, dtype=wp.vec3, device=device)
        self.x_before_cloth = wp.clone(model.particle_q) if model.particle_count else wp.zeros(1, dtype=wp.vec3,
                                                                                                 device=device)
        self.count = wp.zeros(n, dtype=float, device=device)
        self.own_count = wp.zeros(n, dtype=float, device=device)  # contacts of each fluid particle
        self.delta = wp.zeros(n, dtype=wp.vec3, device=device)
        self.delta_v = wp.zeros(n, dtype=wp.vec3, device=device)
        self.centroids = wp.zeros(max(self.tri_count, 1), dtype=wp.vec3, device=device)
        self.crossings_path = wp.zeros(3, dtype=wp.int32, device=device)  # count, last particle, its triangle
        self.contacts = wp.zeros(1, dtype=wp.int32, device=device)
        self.bounds = wp.zeros(2, dtype=wp.vec3, device=device)
        self.motion = wp.zeros(1, dtype=float, device=device)
        slots = n * int(HIT_SLOTS) if device.is_cpu else 1
        self.hit_tri = wp.zeros(slots, dtype=wp.int32, device=device)
        self.hit_c = wp.zeros(slots, dtype=float, device=device)
        self.hit_n = wp.zeros(slots, dtype=wp.vec3, device=device)
        self.hit_bc = wp.zeros(slots, dtype=wp.vec3, device=device)
        cand = n if device.is_cpu else 1
        self.cand = wp.zeros(cand * int(CAND_SLOTS), dtype=wp.int32, device=device)
        self.cand_n = wp.full(cand, -1, dtype=wp.int32, device=device)
        self.cand_x = wp.zeros(cand, dtype=wp.vec3, device=device)
        self.cand_xo = wp.zeros(cand, dtype=wp.vec3, device=device)
        self.cand_r = wp.zeros(cand, dtype=float, device=device)
        self.cand_travel = wp.zeros(cand, dtype=wp.float64, device=device)
        self.cloth_travel = wp.zeros(2, dtype=wp.float64, device=device)
        self._args = StructCache()  # the passes' struct per input set (launch_args)
        self.serial = device.is_cpu
        """One launch per resolve, every pass in one thread, particles far from the cloth's box skipped without
        a grid query, the passes after one that found no contact skipped, each particle's candidate triangles
        kept between resolves while they hold (the CPU): the same contacts as a launch per pass (positions
        equal to round-off: kept candidates come in the order of the grid they were recorded from)."""
        # query radius: the largest triangle circumradius (with 50% stretch), the contact band, and one fluid
        # spacing (no particle moves farther in a CFL-limited substep)
        x = model.particle_q.numpy()
        tris = cloth.triangles.numpy()[: self.tri_count]
        if self.tri_count:
            cen = x[tris].mean(axis=1)
            r_tri = float(np.max(np.linalg.norm(x[tris] - cen[:, None, :], axis=2)))
        else:
            r_tri = 0.0
        rest = model.sph.rest_density.numpy()
        r_fluid = float(model.particle_radius.numpy()[rest > 0.0].max())
        self.query_radius = 1.5 * r_tri + cloth.config.thickness + r_fluid + fluid.spacing
        # a hash grid of the triangle centroids: a few cells per triangle is enough (on the CPU a build clears
        # every cell, 64^3 of them cost about 0.4 ms a build, more than the rest of a resolve at 300 triangles)
        dim = int(np.clip(np.ceil((8.0 * max(self.tri_count, 1)) ** (1.0 / 3.0)), 8, 64))
        self.grid = wp.HashGrid(dim, dim, dim, device=device)
        self.grid.reserve(max(self.tri_count, 1))

    @property
    def crossings(self) -> int:
        """Crossings counted so far: fluid particles left on the wrong side of a triangle after a substep's
        contact correction."""
        return int(self.crossings_path.numpy()[0])

    @property
    def contact_count(self) -> int:
        """Fluid-substep contacts (particles in contact, summed over substeps and iterations) so far."""
        return int(self.contacts.numpy()[0])

    def _build_grid(self, x: wp.array) -> None:
        device = self.model.device
        wp.launch(triangle_centroids, dim=self.tri_count, inputs=[self.cloth.triangles, x, self.centroids],
                  device=device)
        self.grid.build(self.centroids, self.query_radius)

    def before_advance(self, solver, view, body_q: wp.array) -> None:
        if self.tri_count:
            wp.copy(self.x_old, view.x)

    def after_advance(self, solver, view, body_q: wp.array) -> None:
        if self.tri_count:
            self._resolve(view.x, view.v, view.flags, view.rest_density, view.world, 0.0)
            wp.copy(self.x_before_cloth, view.x)  # the reference of the next substep: the cloth as it is now

    def _pass_args(self, x: wp.array, v: wp.array, flags: wp.array, rest_density: wp.array, world: wp.array,
                   dt: float) -> ContactPass:
        """The passes' arguments, kept for the arrays they were made for (a struct costs about 4 us a field to
        fill on the host, a host-stepped resolve 0.1 ms)."""
        key = (x, v, flags, rest_density, world, self.cloth.inv_mass, dt, self.serial, self.approach_only)
        return self._args.get(key, lambda: self._make_pass_args(x, v, flags, rest_density, world, dt))

    def _make_pass_args(self, x: wp.array, v: wp.array, flags: wp.array, rest_density: wp.array, world: wp.array,
                        dt: float) -> ContactPass:
        model = self.model
        cloth = self.cloth
        solver = self.fluid
        a = ContactPass()
        a.grid = self.grid.id
        a.query_radius = self.query_radius
        a.travel = self.fluid.spacing
        a.motion = self.motion
        a.tris = cloth.triangles
        a.centroids = self.centroids
        a.cloth_ids = cloth.cloth_particles
        a.thickness = cloth.config.thickness
        a.flags = flags
        a.rest_density = rest_density
        a.radius = model.particle_radius
        a.world = world
        a.fluid_inv_mass = model.particle_inv_mass
        a.cloth_inv_mass = cloth.inv_mass
        a.status = solver.status
        a.substep_dt = solver.substep_dt
        a.x_old = self.x_old
        a.x_ref = self.x_before_cloth
        a.x = x
        a.v = v
        a.count = self.count
        a.own_count = self.own_count
        a.delta = self.delta
        a.delta_v = self.delta_v
        a.contacts = self.contacts
        a.crossings = self.crossings_path
        a.bounds = self.bounds
        a.hit_tri = self.hit_tri
        a.hit_c = self.hit_c
        a.hit_n = self.hit_n
        a.hit_bc = self.hit_bc
        a.cand = self.cand
        a.cand_n = self.cand_n
        a.cand_x = self.cand_x
        a.cand_xo = self.cand_xo
        a.cand_r = self.cand_r
        a.cand_travel = self.cand_travel
        a.cloth_travel = self.cloth_travel
        a.cull = 1 if self.serial else 0
        a.approach_only = 1 if self.approach_only else 0
        a.dt = dt
        return a

    def _resolve(self, x: wp.array, v: wp.array, flags: wp.array, rest_density: wp.array, world: wp.array,
                 dt: float) -> None:
        """Contact iterations for the motion from (``x_old``, cloth at ``x_before_cloth``) to now over ``dt``
        (0: the fluid's substep, read on the device), then the side passes, then the crossing count."""
        model = self.model
        device = model.device
        n = model.particle_count
        cloth = self.cloth
        self._build_grid(x)
        a = self._pass_args(x, v, flags, rest_density, world, float(dt))
        if self.serial:
            wp.launch(resolve_serial, dim=1, inputs=[a, n, cloth.cloth_count, self.tri_count, self.iterations,
                                                     self.side_passes, int(self.count_crossings)], device=device)
            return
        for k in range(self.iterations + self.side_passes):
            final = 1 if k >= self.iterations else 0
            wp.launch(count_contacts, dim=n, inputs=[a, final], device=device)
            wp.launch(solve_contacts, dim=n, inputs=[a, final], device=device)
            wp.launch(apply_cloth_delta, dim=cloth.cloth_count, inputs=[a], device=device)
        wp.launch(repair_crossings, dim=n, inputs=[a], device=device)
        if self.count_crossings:
            wp.launch(count_crossings, dim=n, inputs=[a], device=device)

    def before_cloth(self, state: newton.State) -> None:
        """Call before the cloth steps: remembers where the cloth starts."""
        if self.tri_count:
            wp.copy(self.x_before_cloth, state.particle_q)

    def _carried(self) -> tuple[wp.array, ...]:
        """What the contact carries from one resolve to the next besides the state: the CPU's kept candidate
        triangles and the cloth's travel."""
        return self.cand, self.cand_n, self.cand_x, self.cand_xo, self.cand_r, self.cand_travel, self.cloth_travel

    def save_state(self) -> list[wp.array]:
        """Copies of :meth:`_carried`, for :meth:`restore_state`."""
        return [wp.clone(a) for a in self._carried()]

    def restore_state(self, saved: list[wp.array]) -> None:
        """Put back what :meth:`save_state` copied: the resolves after it repeat exactly."""
        for dst, src in zip(self._carried(), saved, strict=True):
            wp.copy(dst, src)

    def reset_reference(self, state: newton.State) -> None:
        """The contact's reference taken from ``state`` after particles were put elsewhere than by a step (a
        restore, a reset): the cloth's start (:meth:`before_cloth`), and every particle's candidate triangles
        forgotten (they are kept from one resolve to the next only for motion the resolves saw)."""
        self.before_cloth(state)
        self.cand_n.fill_(-1)

    def after_cloth(self, state: newton.State, dt: float = 0.0) -> None:
        """Call after the cloth stepped by ``dt`` [s] (0: the fluid's last substep): the same contacts for the
        cloth's motion (fluid particles at rest in it), so no triangle ends a step swept past a particle; then
        the cloth's position becomes the reference for the next fluid substep."""
        if not self.tri_count:
            return
        wp.copy(self.x_old, state.particle_q)
        self._resolve(state.particle_q, state.particle_qd, self.model.particle_flags, self.fluid.rest_density,
                      self.model.particle_world, float(dt))
        wp.copy(self.x_before_cloth, state.particle_q)

# SPDX-License-Identifier: Apache-2.0
"""SolverClothXPBD: the cloth of a Newton model (triangles, bending edges, springs) stepped by XPBD.

XPBD (Macklin, Mueller and Chentanez 2016): each substep predicts positions under gravity, then solves
every constraint C(x) = 0 with compliance alpha through its Lagrange multiplier,
``dlambda = (-C - alpha~ lambda) / (sum_i w_i |grad_i C|^2 + alpha~)``, ``alpha~ = alpha / dt^2``,
``x_i += w_i grad_i C dlambda``; the multipliers start at zero each substep. The constraints are coloured
once at construction (no two constraints of a colour share a particle), so each colour is solved in
parallel and the sweep over colours is an exact Gauss-Seidel iteration. The unknown of a substep is the
displacement dx (kept apart from x for float32 precision); at its end v = dx / dt and x += dx.
"""

from __future__ import annotations

import numpy as np
import warp as wp

import newton
from newton.solvers import SolverBase
from newton.solvers.experimental.coupled import CouplingInterface

from ..launch_args import StructCache
from .collision import (
    ClothColliders,
    apply_average,
    apply_averaged,
    build_cloth_colliders,
    contact_friction,
    self_contacts,
    triangle_contact,
    triangle_contacts,
    vertex_contact,
    vertex_contacts,
    vertex_friction,
)
from .config import ClothConfig

CON_DISTANCE = wp.constant(0)
CON_AREA = wp.constant(1)
CON_SHEAR = wp.constant(2)
CON_BENDING = wp.constant(3)
KIND_NAMES = {0: "distance", 1: "area", 2: "shear", 3: "bending"}


@wp.kernel
def copy_particles(ids: wp.array[wp.int32], q_in: wp.array[wp.vec3], qd_in: wp.array[wp.vec3],
                   q_out: wp.array[wp.vec3], qd_out: wp.array[wp.vec3]):
    i = ids[wp.tid()]
    q_out[i] = q_in[i]
    qd_out[i] = qd_in[i]


@wp.func
def predict_displacement(i: int, inv_mass: wp.array[float], particle_world: wp.array[wp.int32],
                         gravity: wp.array[wp.vec3], use_gravity: int, velocity_scale: float, dt: float,
                         v: wp.array[wp.vec3], dx: wp.array[wp.vec3], push: wp.array[float], clear: wp.array[float]):
    """Particle ``i``'s predicted displacement: damped velocity plus gravity (zero for fixed particles); its
    contact push and clearance (:func:`~sphere_newton.cloth.collision.vertex_contact`) start at zero."""
    push[i] = 0.0
    clear[i] = 0.0
    if inv_mass[i] == 0.0:
        dx[i] = wp.vec3(0.0)
        return
    vi = v[i] * velocity_scale  # damp before gravity, so damping does not weaken gravity at rest
    if use_gravity != 0:
        vi = vi + gravity[wp.max(particle_world[i], 0)] * dt
    dx[i] = vi * dt


@wp.kernel
def predict_displacements(
    ids: wp.array[wp.int32],
    inv_mass: wp.array[float],
    particle_world: wp.array[wp.int32],
    gravity: wp.array[wp.vec3],
    use_gravity: int,
    velocity_scale: float,
    dt: float,
    v: wp.array[wp.vec3],
    dx: wp.array[wp.vec3],
    push: wp.array[float],
    clear: wp.array[float],
):
    """The substep's predicted displacement (:func:`predict_displacement`), one thread per cloth particle."""
    predict_displacement(ids[wp.tid()], inv_mass, particle_world, gravity, use_gravity, velocity_scale, dt, v, dx,
                         push, clear)


@wp.kernel
def follow_bodies(particle: wp.array[wp.int32], body: wp.array[wp.int32], local_point: wp.array[wp.vec3],
                  body_q: wp.array[wp.transform], x: wp.array[wp.vec3], dx: wp.array[wp.vec3]):
    """Attached particles move to their body-frame point."""
    k = wp.tid()
    i = particle[k]
    dx[i] = wp.transform_point(body_q[body[k]], local_point[k]) - x[i]


@wp.kernel
def finish_substep(ids: wp.array[wp.int32], dx: wp.array[wp.vec3], inv_dt: float, x: wp.array[wp.vec3],
                   v: wp.array[wp.vec3]):
    i = ids[wp.tid()]
    d = dx[i]
    v[i] = d * inv_dt
    x[i] = x[i] + d


@wp.func
def wrap_angle(a: float) -> float:
    if a > wp.pi:
        return a - 2.0 * wp.pi
    if a < -wp.pi:
        return a + 2.0 * wp.pi
    return a


@wp.func
def rel(x: wp.array[wp.vec3], dx: wp.array[wp.vec3], i: int, j: int) -> wp.vec3:
    """(x_i + dx_i) - (x_j + dx_j), rounded as little as float32 allows."""
    return (x[i] - x[j]) + (dx[i] - dx[j])


@wp.struct
class Constraints:
    """The coloured constraints (sorted by colour): particles (-1 = unused), kind, rest data, compliance and
    the multipliers of the substep."""

    indices: wp.array[wp.vec4i]
    kind: wp.array[wp.int32]
    rest: wp.array[wp.vec4]
    compliance: wp.array[float]
    lam: wp.array[float]


@wp.func
def evaluate(cons: Constraints, c: int, x: wp.array[wp.vec3], dx: wp.array[wp.vec3]):
    """Constraint ``c`` at ``x + dx``: (valid, C, grad_0 .. grad_3). Not valid where degenerate (zero length,
    area or normal): such a constraint is skipped.

    Differences of positions are formed as ``(x_i - x_j) + (dx_i - dx_j)`` so that float32 keeps the
    precision of the small displacements."""
    idx = cons.indices[c]
    r = cons.rest[c]
    i0 = idx[0]
    i1 = idx[1]
    i2 = wp.max(idx[2], 0)
    i3 = wp.max(idx[3], 0)
    g0 = wp.vec3(0.0)
    g1 = wp.vec3(0.0)
    g2 = wp.vec3(0.0)
    g3 = wp.vec3(0.0)
    C = float(0.0)
    k = cons.kind[c]
    if k == CON_DISTANCE:
        d = rel(x, dx, i0, i1)
        length = wp.length(d)
        if length < 1.0e-12:
            return False, C, g0, g1, g2, g3
        C = length - r[0]
        g0 = d / length
        g1 = -g0
    elif k == CON_AREA or k == CON_SHEAR:
        e1 = rel(x, dx, i1, i0)
        e2 = rel(x, dx, i2, i0)
        if k == CON_AREA:
            n = wp.cross(e1, e2)
            nl = wp.length(n)
            if nl < 1.0e-12:
                return False, C, g0, g1, g2, g3
            nh = n / nl
            s = 1.0 / (2.0 * r[0])
            C = nl * s - 1.0
            g1 = wp.cross(e2, nh) * s
            g2 = wp.cross(nh, e1) * s
        else:
            # rest = inverse rest shape matrix Dm^-1 = [[r0, r1], [r2, r3]]; F = [e1, e2] Dm^-1
            f1 = e1 * r[0] + e2 * r[2]
            f2 = e1 * r[1] + e2 * r[3]
            C = wp.dot(f1, f2)
            g1 = f2 * r[0] + f1 * r[1]
            g2 = f2 * r[2] + f1 * r[3]
        g0 = -(g1 + g2)
    else:
        # dihedral angle across edge (x2, x3) between triangles (x0, x2, x3) and (x1, x3, x2)
        n1 = wp.cross(rel(x, dx, i2, i0), rel(x, dx, i3, i0))
        n2 = wp.cross(rel(x, dx, i3, i1), rel(x, dx, i2, i1))
        e = rel(x, dx, i3, i2)
        el = wp.length(e)
        n1l2 = wp.dot(n1, n1)
        n2l2 = wp.dot(n2, n2)
        if el < 1.0e-9 or n1l2 < 1.0e-18 or n2l2 < 1.0e-18:
            return False, C, g0, g1, g2, g3
        eh = e / el
        n1h = n1 / wp.sqrt(n1l2)
        n2h = n2 / wp.sqrt(n2l2)
        theta = wp.atan2(wp.dot(wp.cross(n1h, n2h), eh), wp.dot(n1h, n2h))
        C = wrap_angle(theta - r[0])
        a = n1 / n1l2
        b = n2 / n2l2
        g0 = -el * a
        g1 = -el * b
        g2 = wp.dot(rel(x, dx, i3, i0), eh) * a + wp.dot(rel(x, dx, i3, i1), eh) * b
        g3 = wp.dot(rel(x, dx, i0, i2), eh) * a + wp.dot(rel(x, dx, i1, i2), eh) * b
    return True, C, g0, g1, g2, g3


@wp.func
def project(cons: Constraints, c: int, inv_dt2: float, inv_mass: wp.array[float], x: wp.array[wp.vec3],
            dx: wp.array[wp.vec3]):
    """One XPBD update of constraint ``c``."""
    valid, C, g0, g1, g2, g3 = evaluate(cons, c, x, dx)
    if not valid:
        return
    idx = cons.indices[c]
    k = cons.kind[c]
    i0 = idx[0]
    i1 = idx[1]
    i2 = wp.max(idx[2], 0)
    i3 = wp.max(idx[3], 0)
    w0 = inv_mass[i0]
    w1 = inv_mass[i1]
    w2 = float(0.0)
    w3 = float(0.0)
    if k != CON_DISTANCE:
        w2 = inv_mass[i2]
    if k == CON_BENDING:
        w3 = inv_mass[i3]
    alpha = cons.compliance[c] * inv_dt2
    denom = w0 * wp.dot(g0, g0) + w1 * wp.dot(g1, g1) + w2 * wp.dot(g2, g2) + w3 * wp.dot(g3, g3) + alpha
    if denom < 1.0e-20:
        return
    lam = cons.lam[c]
    dl = (-C - alpha * lam) / denom
    cons.lam[c] = lam + dl
    dx[i0] = dx[i0] + g0 * (w0 * dl)
    dx[i1] = dx[i1] + g1 * (w1 * dl)
    if k != CON_DISTANCE:
        dx[i2] = dx[i2] + g2 * (w2 * dl)
    if k == CON_BENDING:
        dx[i3] = dx[i3] + g3 * (w3 * dl)


@wp.kernel
def solve_color(offset: int, cons: Constraints, inv_dt2: float, inv_mass: wp.array[float], x: wp.array[wp.vec3],
                dx: wp.array[wp.vec3], done: wp.array[wp.int32]):
    """The constraints ``offset + tid`` of one colour (no two share a dynamic particle), in parallel; a no-op
    once the substep has converged (``done[0]``)."""
    if done[0] != 0:
        return
    project(cons, offset + wp.tid(), inv_dt2, inv_mass, x, dx)


@wp.kernel
def solve_sweep(count: int, cons: Constraints, inv_dt2: float, inv_mass: wp.array[float], x: wp.array[wp.vec3],
                dx: wp.array[wp.vec3], done: wp.array[wp.int32]):
    """A whole Gauss-Seidel sweep in one thread: every constraint in colour order (launched with dim 1 on the
    CPU, where a kernel's threads run one after the other anyway: the same sweep as one launch per colour)."""
    if done[0] != 0:
        return
    for c in range(count):
        project(cons, c, inv_dt2, inv_mass, x, dx)


@wp.kernel
def begin_solve(cons: Constraints, residual: wp.array[float], done: wp.array[wp.int32], stats: wp.array[wp.int32]):
    """Start a substep's sweeps: multipliers zeroed, not converged, the substep counted (``stats[2]``)."""
    c = wp.tid()
    cons.lam[c] = 0.0
    if c == 0:
        done[0] = 0
        residual[0] = 0.0
        stats[2] = stats[2] + 1


@wp.func
def residual_of(cons: Constraints, c: int, inv_dt2: float, x: wp.array[wp.vec3], dx: wp.array[wp.vec3],
                residual: wp.array[float]):
    valid, C, g0, g1, g2, g3 = evaluate(cons, c, x, dx)
    if not valid:
        return
    err = wp.abs(C + cons.compliance[c] * inv_dt2 * cons.lam[c])
    if cons.kind[c] == CON_DISTANCE:
        err = err / wp.max(cons.rest[c][0], 1.0e-9)
    wp.atomic_max(residual, 0, err)


@wp.kernel
def constraint_residual(cons: Constraints, inv_dt2: float, x: wp.array[wp.vec3], dx: wp.array[wp.vec3],
                        done: wp.array[wp.int32], residual: wp.array[float]):
    """Largest dimensionless XPBD error ``|C + alpha~ lambda|`` (a distance's divided by its rest length)."""
    if done[0] != 0:
        return
    residual_of(cons, wp.tid(), inv_dt2, x, dx, residual)


@wp.func
def converged_after(tolerance: float, chunk: int, residual: wp.array[float], done: wp.array[wp.int32],
                    stats: wp.array[wp.int32], last_residual: wp.array[float]):
    if done[0] != 0:
        return
    stats[0] = stats[0] + chunk
    last_residual[0] = residual[0]
    if residual[0] <= tolerance:
        done[0] = 1
        stats[1] = stats[1] + 1
    residual[0] = 0.0


@wp.kernel
def check_converged(tolerance: float, chunk: int, residual: wp.array[float], done: wp.array[wp.int32],
                    stats: wp.array[wp.int32], last_residual: wp.array[float]):
    """After ``chunk`` sweeps: count them (``stats[0]``), and stop the substep's sweeps once the residual is
    at most ``tolerance`` (``stats[1]`` counts converged substeps)."""
    converged_after(tolerance, chunk, residual, done, stats, last_residual)


@wp.struct
class SubstepArgs:
    """What one cloth substep reads and writes (:func:`substep_serial`)."""

    ids: wp.array[wp.int32]
    inv_mass: wp.array[float]
    particle_world: wp.array[wp.int32]
    gravity: wp.array[wp.vec3]
    use_gravity: int
    velocity_scale: float
    h: float
    inv_h: float
    inv_dt2: float
    x: wp.array[wp.vec3]
    v: wp.array[wp.vec3]
    dx: wp.array[wp.vec3]
    push: wp.array[float]
    clear_at: wp.array[wp.vec3]
    clear: wp.array[float]
    delta: wp.array[wp.vec3]
    count: wp.array[float]
    attach_count: int
    attach_particle: wp.array[wp.int32]
    attach_body: wp.array[wp.int32]
    attach_point: wp.array[wp.vec3]
    body_q: wp.array[wp.transform]
    colliders: ClothColliders
    thickness: float
    friction: float
    triangles: wp.array[wp.vec3i]
    triangle_count: int
    """Triangles whose contacts are solved (0: none)."""
    fw_iterations: int
    iterations: int
    tolerance: float
    """Residual to stop at (0: no checks)."""
    check_every: int
    residual: wp.array[float]
    done: wp.array[wp.int32]
    stats: wp.array[wp.int32]
    last_residual: wp.array[float]


@wp.kernel
def substep_serial(cons: Constraints, n: int, a: SubstepArgs):
    """A whole substep in one thread (the CPU, where a kernel's threads run one after the other anyway: the
    same order as the launches of :meth:`SolverClothXPBD.step`, so the same results): predict, attachments,
    ``iterations`` x (sweep, vertex and triangle contacts, their average, the residual check), friction, finish."""
    nc = a.ids.shape[0]
    for k in range(nc):
        predict_displacement(a.ids[k], a.inv_mass, a.particle_world, a.gravity, a.use_gravity, a.velocity_scale, a.h,
                             a.v, a.dx, a.push, a.clear)
    for k in range(a.attach_count):
        i = a.attach_particle[k]
        a.dx[i] = wp.transform_point(a.body_q[a.attach_body[k]], a.attach_point[k]) - a.x[i]
    for k in range(wp.max(n, 1)):
        cons.lam[k] = 0.0
    a.done[0] = 0
    a.residual[0] = 0.0
    a.stats[2] = a.stats[2] + 1
    col = a.colliders
    last_check = int(0)
    for it in range(a.iterations):
        if a.done[0] == 0:
            for k in range(n):
                project(cons, k, a.inv_dt2, a.inv_mass, a.x, a.dx)
            if col.count > 0:
                for k in range(nc):
                    vertex_contact(a.ids[k], a.inv_mass, a.particle_world, col, a.body_q, a.thickness, a.x, a.dx,
                                   a.push, a.clear_at, a.clear)
            for t in range(a.triangle_count):
                triangle_contact(a.triangles[t], a.inv_mass, a.particle_world, col, a.body_q, a.thickness,
                                 a.fw_iterations, a.x, a.dx, a.delta, a.count)
        if a.triangle_count > 0:
            for k in range(nc):
                apply_average(a.ids[k], a.delta, a.count, a.dx)
        if a.tolerance > 0.0 and n > 0 and ((it + 1) % a.check_every == 0 or it + 1 == a.iterations):
            if a.done[0] == 0:
                for k in range(n):
                    residual_of(cons, k, a.inv_dt2, a.x, a.dx, a.residual)
            converged_after(a.tolerance, it + 1 - last_check, a.residual, a.done, a.stats, a.last_residual)
            last_check = it + 1
    if col.count > 0 and a.friction > 0.0:
        for k in range(nc):
            vertex_friction(a.ids[k], a.inv_mass, a.particle_world, col, a.body_q, a.thickness, a.friction, a.x,
                            a.push, a.dx)
    for k in range(nc):
        i = a.ids[k]
        d = a.dx[i]
        a.v[i] = d * a.inv_h
        a.x[i] = a.x[i] + d


def color_constraints(indices: np.ndarray, fixed: np.ndarray) -> np.ndarray:
    """Greedy colouring: the smallest colour not yet used by any dynamic particle of the constraint.

    ``indices`` is C x 4 (-1 = unused); ``fixed`` marks particles that never move (they may be shared)."""
    used: dict[int, int] = {}  # particle -> bitmask of colours
    colors = np.zeros(len(indices), np.int32)
    for c, row in enumerate(indices):
        parts = [int(p) for p in row if p >= 0 and not fixed[p]]
        mask = 0
        for p in parts:
            mask |= used.get(p, 0)
        color = 0
        while mask >> color & 1:
            color += 1
        colors[c] = color
        for p in parts:
            used[p] = used.get(p, 0) | (1 << color)
    return colors


class SolverClothXPBD(SolverBase, CouplingInterface):
    """XPBD cloth over the particles that Newton's cloth builders (``add_cloth_grid``, ``add_cloth_mesh``,
    ``add_spring``) connect; every other particle of the model is left untouched.

    Constraints: distance (mesh edges and springs), triangle area and shear (from ``tri_poses``/``tri_areas``),
    dihedral bending (``edge_indices``, rest angle ``edge_rest_angle``), pins (particles of zero inverse mass
    or without ``ParticleFlags.ACTIVE`` stay put) and attachments to bodies (:meth:`attach`). Contacts with
    the model's particle-colliding shapes of the same world (see :mod:`sphere_newton.cloth.collision`).
    """

    def __init__(self, model: newton.Model, config: ClothConfig | None = None):
        super().__init__(model)
        self.config = config = config or ClothConfig()
        device = model.device
        n = model.particle_count
        ids = self._cloth_particles(model)
        self.cloth_particles = wp.array(ids, dtype=wp.int32, device=device)
        self.cloth_count = len(ids)
        is_cloth = np.zeros(max(n, 1), np.int32)
        is_cloth[ids] = 1
        self.is_cloth = wp.array(is_cloth, dtype=wp.int32, device=device)
        flags = model.particle_flags.numpy() if n else np.zeros(0, np.int32)
        inv_mass = model.particle_inv_mass.numpy().copy() if n else np.zeros(0, np.float32)
        inv_mass[(flags & int(newton.ParticleFlags.ACTIVE)) == 0] = 0.0
        mask = np.zeros(max(n, 1), np.float32)
        mask[ids] = inv_mass[ids]
        self._inv_mass_host = mask
        self.inv_mass = wp.array(mask, dtype=float, device=device)
        self._build_constraints(model, mask == 0.0)
        tris = model.tri_indices.numpy().reshape(-1, 3) if model.tri_count else np.zeros((0, 3), np.int32)
        self.triangles = wp.array(tris.astype(np.int32) if len(tris) else np.zeros((1, 3), np.int32),
                                  dtype=wp.vec3i, device=device)
        self.triangle_count = len(tris)
        self.colliders = build_cloth_colliders(model, config.mesh_search_distance)
        geo = self.colliders.geo_type.numpy()[: self.colliders.count]
        convex = (int(newton.GeoType.SPHERE), int(newton.GeoType.BOX), int(newton.GeoType.CAPSULE))
        self._convex_colliders = bool(np.isin(geo, convex).any())
        self.fused_sweeps = device.is_cpu
        """The CPU's path: one launch per substep (its sweeps, all colours in order, its contacts and checks in
        one thread; one launch per sweep with self-collision, whose grid is built between launches) instead of
        a launch per colour and per contact pass."""
        self._args = StructCache()  # the substep's struct per input set (launch_args)
        self._done = wp.zeros(1, dtype=wp.int32, device=device)
        self._residual = wp.zeros(1, dtype=float, device=device)
        self._stats = wp.zeros(3, dtype=wp.int32, device=device)
        self._last_residual = wp.zeros(1, dtype=float, device=device)
        m = max(n, 1)
        self.dx = wp.zeros(m, dtype=wp.vec3, device=device)
        self.push = wp.zeros(m, dtype=float, device=device)
        self.clear_at = wp.zeros(m, dtype=wp.vec3, device=device)
        self.clear = wp.zeros(m, dtype=float, device=device)
        self.delta = wp.zeros(m, dtype=wp.vec3, device=device)
        self.count = wp.zeros(m, dtype=float, device=device)
        self._no_bodies = wp.zeros(1, dtype=wp.transform, device=device)
        self.grid = None
        if config.self_collision and self.triangle_count:
            self.grid = wp.HashGrid(32, 32, 32, device=device)
            self.grid.reserve(m)
        self.attach_count = 0
        self._attach_particle = wp.zeros(1, dtype=wp.int32, device=device)
        self._attach_body = wp.zeros(1, dtype=wp.int32, device=device)
        self._attach_point = wp.zeros(1, dtype=wp.vec3, device=device)

    # ------------------------------------------------------------------ setup
    @staticmethod
    def _cloth_particles(model: newton.Model) -> np.ndarray:
        parts = []
        if model.tri_count:
            parts.append(model.tri_indices.numpy().ravel())
        if model.edge_count:
            parts.append(model.edge_indices.numpy().ravel())
        if model.spring_count:
            parts.append(model.spring_indices.numpy().ravel())
        if not parts:
            return np.zeros(0, np.int32)
        ids = np.unique(np.concatenate(parts))
        ids = ids[ids >= 0].astype(np.int32)
        sph = getattr(model, "sph", None)
        rest_density = getattr(sph, "rest_density", None) if sph is not None else None
        if rest_density is not None and len(ids):
            fluid = rest_density.numpy()[ids] > 0.0
            if np.any(fluid):
                raise ValueError(f"cloth elements reference fluid particles (sph:rest_density > 0): {ids[fluid][:5]}")
        return ids

    def _build_constraints(self, model: newton.Model, fixed: np.ndarray) -> None:
        cfg = self.config
        rows, kinds, rests, alphas = [], [], [], []
        seen = set()

        def add_distance(i, j, length):
            key = (min(i, j), max(i, j))
            if key in seen or i == j:
                return
            seen.add(key)
            rows.append((i, j, -1, -1))
            kinds.append(0)
            rests.append((length, 0.0, 0.0, 0.0))
            alphas.append(cfg.stretch_compliance)

        if model.edge_count:
            edges = model.edge_indices.numpy()
            edge_len = model.edge_rest_length.numpy()
            edge_angle = model.edge_rest_angle.numpy()
            for e, (_, _, k, m) in enumerate(edges):
                add_distance(int(k), int(m), float(edge_len[e]))  # an edge's own vertices are its last two
        if cfg.use_springs and model.spring_count:
            springs = model.spring_indices.numpy().reshape(-1, 2)
            spring_len = model.spring_rest_length.numpy()
            for s, (i, j) in enumerate(springs):
                add_distance(int(i), int(j), float(spring_len[s]))
        if model.tri_count:
            tris = model.tri_indices.numpy().reshape(-1, 3)
            areas = model.tri_areas.numpy()
            poses = model.tri_poses.numpy().reshape(-1, 4)
            for t, (i, j, k) in enumerate(tris):
                if areas[t] <= 0.0:
                    continue
                if cfg.use_area:
                    rows.append((i, j, k, -1))
                    kinds.append(1)
                    rests.append((float(areas[t]), 0.0, 0.0, 0.0))
                    alphas.append(cfg.area_compliance / float(areas[t]))
                if cfg.use_shear:
                    rows.append((i, j, k, -1))
                    kinds.append(2)
                    rests.append(tuple(float(v) for v in poses[t]))
                    alphas.append(cfg.shear_compliance / float(areas[t]))
        if cfg.use_bending and model.edge_count:
            for e, (i, j, k, m) in enumerate(edges):
                if i < 0 or j < 0:
                    continue
                rows.append((i, j, k, m))
                kinds.append(3)
                rests.append((float(edge_angle[e]), 0.0, 0.0, 0.0))
                alphas.append(cfg.bending_compliance)
        device = model.device
        rows = np.asarray(rows, np.int32).reshape(-1, 4)
        kinds = np.asarray(kinds, np.int32)
        rests = np.asarray(rests, np.float32).reshape(-1, 4)
        alphas = np.asarray(alphas, np.float32)
        if len(rows):
            dynamic = np.array([any(p >= 0 and not fixed[p] for p in row) for row in rows], bool)
            rows, kinds, rests, alphas = rows[dynamic], kinds[dynamic], rests[dynamic], alphas[dynamic]
        colors = color_constraints(rows, fixed) if len(rows) else np.zeros(0, np.int32)
        order = np.argsort(colors, kind="stable")
        self.constraint_count = len(rows)
        self.constraint_counts = {name: int(np.sum(kinds == k)) for k, name in KIND_NAMES.items()}
        counts = np.bincount(colors, minlength=1) if len(colors) else np.zeros(0, np.int64)
        offsets = np.concatenate([[0], np.cumsum(counts)]).astype(int)
        self.color_ranges = [(int(offsets[c]), int(counts[c])) for c in range(len(counts)) if counts[c] > 0]

        def arr(a, dtype, fill_shape):
            data = a[order] if len(a) else np.zeros(fill_shape, a.dtype)
            return wp.array(data, dtype=dtype, device=device)

        cons = Constraints()
        cons.indices = arr(rows, wp.vec4i, (1, 4))
        cons.kind = arr(kinds, wp.int32, 1)
        cons.rest = arr(rests, wp.vec4, (1, 4))
        cons.compliance = arr(alphas, float, 1)
        cons.lam = wp.zeros(max(len(rows), 1), dtype=float, device=device)
        self.constraints = cons

    def attach(self, particles, bodies, local_points=None) -> None:
        """Attach cloth ``particles`` to ``bodies``: each then follows its point in the body frame (from
        ``state.body_q``) instead of moving freely. ``local_points`` default to where the particles are now,
        relative to ``model.body_q``. Host side: call before capturing a step; replaces earlier attachments."""
        model = self.model
        device = model.device
        particles = np.asarray(particles, np.int32).ravel()
        bodies = np.asarray(bodies, np.int32).ravel()
        if bodies.size == 1 and particles.size > 1:
            bodies = np.full(particles.size, bodies[0], np.int32)
        if bodies.size != particles.size:
            raise ValueError("attach: particles and bodies must have the same length")
        is_cloth = self.is_cloth.numpy()
        if np.any(is_cloth[particles] == 0):
            raise ValueError("attach: every particle must belong to the cloth")
        if np.any((bodies < 0) | (bodies >= model.body_count)):
            raise ValueError("attach: body index out of range")
        if local_points is None:
            x = model.particle_q.numpy()[particles]
            bq = model.body_q.numpy()[bodies]
            local_points = np.array([_transform_inverse_point(bq[k], x[k]) for k in range(len(particles))])
        local_points = np.asarray(local_points, np.float32).reshape(-1, 3)
        mask = self._inv_mass_host.copy()
        mask[particles] = 0.0
        self.inv_mass = wp.array(mask, dtype=float, device=device)
        self._attach_particle = wp.array(particles, dtype=wp.int32, device=device)
        self._attach_body = wp.array(bodies, dtype=wp.int32, device=device)
        self._attach_point = wp.array(local_points, dtype=wp.vec3, device=device)
        self.attach_count = len(particles)
        # recolour: attached particles are now fixed
        self._build_constraints(model, mask == 0.0)

    # ------------------------------------------------------------------ Newton API
    def step(
        self,
        state_in: newton.State,
        state_out: newton.State,
        control: newton.Control | None,
        contacts: newton.Contacts | None,
        dt: float,
        substeps: int | None = None,
        **kwargs,
    ) -> None:
        """Advance the cloth by exactly ``dt`` seconds (``substeps`` substeps, default ``config.substeps``) from
        ``state_in`` into ``state_out``. Only cloth particles are read and written; no host synchronisation
        (capturable)."""
        if self.cloth_count == 0:
            return
        model = self.model
        device = model.device
        cfg = self.config
        ids = self.cloth_particles
        nc = self.cloth_count
        x, v = state_out.particle_q, state_out.particle_qd
        if state_out is not state_in:
            wp.launch(copy_particles, dim=nc, inputs=[ids, state_in.particle_q, state_in.particle_qd, x, v],
                      device=device)
        body_q = state_in.body_q if state_in.body_q is not None else self._no_bodies
        n_sub = cfg.substeps if substeps is None else int(substeps)
        if n_sub < 1:
            raise ValueError(f"substeps must be a positive integer; got {substeps!r}")
        h = float(dt) / n_sub
        inv_dt2 = 1.0 / (h * h)
        velocity_scale = float(np.exp(-cfg.damping * h))
        colliders = self.colliders
        dx = self.dx
        if self.fused_sweeps and self.grid is None:
            a = self._substep_args(x, v, body_q, h, inv_dt2, velocity_scale)
            for _ in range(n_sub):
                wp.launch(substep_serial, dim=1, inputs=[self.constraints, self.constraint_count, a], device=device)
            return
        for _ in range(n_sub):
            wp.launch(predict_displacements, dim=nc,
                      inputs=[ids, self.inv_mass, model.particle_world, model.gravity, int(cfg.gravity),
                              velocity_scale, h, v, dx, self.push, self.clear], device=device)
            if self.attach_count:
                wp.launch(follow_bodies, dim=self.attach_count,
                          inputs=[self._attach_particle, self._attach_body, self._attach_point, body_q, x, dx],
                          device=device)
            if self.grid is not None:
                self.grid.build(x, self.config.self_collision_radius)  # start-of-substep positions
            self._solve(x, dx, body_q, inv_dt2)
            if colliders.count and cfg.friction > 0.0:
                wp.launch(contact_friction, dim=nc,
                          inputs=[ids, self.inv_mass, model.particle_world, colliders, body_q, cfg.thickness,
                                  cfg.friction, x, self.push, dx], device=device)
            wp.launch(finish_substep, dim=nc, inputs=[ids, dx, 1.0 / h, x, v], device=device)

    def _substep_args(self, x: wp.array, v: wp.array, body_q: wp.array, h: float, inv_dt2: float,
                      velocity_scale: float) -> SubstepArgs:
        key = (x, v, body_q, self.inv_mass, self._attach_particle, self.constraints, float(h))
        return self._args.get(key, lambda: self._make_substep_args(x, v, body_q, h, inv_dt2, velocity_scale))

    def _make_substep_args(self, x: wp.array, v: wp.array, body_q: wp.array, h: float, inv_dt2: float,
                           velocity_scale: float) -> SubstepArgs:
        model = self.model
        cfg = self.config
        a = SubstepArgs()
        a.ids = self.cloth_particles
        a.inv_mass = self.inv_mass
        a.particle_world = model.particle_world
        a.gravity = model.gravity
        a.use_gravity = int(cfg.gravity)
        a.velocity_scale = velocity_scale
        a.h = h
        a.inv_h = 1.0 / h
        a.inv_dt2 = inv_dt2
        a.x = x
        a.v = v
        a.dx = self.dx
        a.push = self.push
        a.clear_at = self.clear_at
        a.clear = self.clear
        a.delta = self.delta
        a.count = self.count
        a.attach_count = self.attach_count
        a.attach_particle = self._attach_particle
        a.attach_body = self._attach_body
        a.attach_point = self._attach_point
        a.body_q = body_q
        a.colliders = self.colliders
        a.thickness = cfg.thickness
        a.friction = cfg.friction
        a.triangles = self.triangles
        a.triangle_count = self.triangle_count if self._convex_colliders and cfg.triangle_contacts else 0
        a.fw_iterations = cfg.frank_wolfe_iterations
        a.iterations = cfg.iterations
        a.tolerance = cfg.tolerance
        a.check_every = cfg.check_every
        a.residual = self._residual
        a.done = self._done
        a.stats = self._stats
        a.last_residual = self._last_residual
        return a

    def _solve(self, x: wp.array, dx: wp.array, body_q: wp.array, inv_dt2: float) -> None:
        """A substep's sweeps: constraints, then contacts, ``iterations`` times or, with a ``tolerance``, until
        the residual (checked every ``check_every`` sweeps on the device) is below it."""
        device = self.model.device
        cfg = self.config
        cons = self.constraints
        n = self.constraint_count
        done = self._done
        wp.launch(begin_solve, dim=max(n, 1), inputs=[cons, self._residual, done, self._stats], device=device)
        check = cfg.tolerance > 0.0 and n > 0
        last_check = 0
        for it in range(cfg.iterations):
            if n and self.fused_sweeps:
                wp.launch(solve_sweep, dim=1, inputs=[n, cons, inv_dt2, self.inv_mass, x, dx, done], device=device)
            elif n:
                for offset, count in self.color_ranges:
                    wp.launch(solve_color, dim=count, inputs=[offset, cons, inv_dt2, self.inv_mass, x, dx, done],
                              device=device)
            self._project_contacts(x, dx, body_q)
            if check and ((it + 1) % cfg.check_every == 0 or it + 1 == cfg.iterations):
                wp.launch(constraint_residual, dim=n, inputs=[cons, inv_dt2, x, dx, done, self._residual],
                          device=device)
                wp.launch(check_converged, dim=1, inputs=[cfg.tolerance, it + 1 - last_check, self._residual, done,
                                                          self._stats, self._last_residual], device=device)
                last_check = it + 1

    def iteration_stats(self, reset: bool = True) -> dict:
        """Substeps, sweeps run (counted with ``tolerance > 0``) and substeps converged since the last reset, and
        the last residual checked (a host read: call it between steps, never inside a captured one)."""
        sweeps, converged, substeps = (int(a) for a in self._stats.numpy())
        if reset:
            self._stats.zero_()
        if self.config.tolerance <= 0.0:
            sweeps = substeps * self.config.iterations
        return {"substeps": substeps, "sweeps": sweeps, "substeps_converged": converged,
                "residual": float(self._last_residual.numpy()[0])}

    def _project_contacts(self, x: wp.array, dx: wp.array, body_q: wp.array) -> None:
        model = self.model
        device = model.device
        cfg = self.config
        c = self.colliders
        if c.count:
            wp.launch(vertex_contacts, dim=self.cloth_count,
                      inputs=[self.cloth_particles, self.inv_mass, model.particle_world, c, body_q, cfg.thickness, x,
                              dx, self.push, self.clear_at, self.clear, self._done], device=device)
        averaged = False
        if self._convex_colliders and cfg.triangle_contacts and self.triangle_count:
            wp.launch(triangle_contacts, dim=self.triangle_count,
                      inputs=[self.triangles, self.inv_mass, model.particle_world, c, body_q, cfg.thickness,
                              cfg.frank_wolfe_iterations, x, dx, self.delta, self.count, self._done], device=device)
            averaged = True
        if self.grid is not None:
            wp.launch(self_contacts, dim=self.triangle_count,
                      inputs=[self.grid.id, self.triangles, self.is_cloth, self.inv_mass, model.particle_world,
                              cfg.self_collision_radius, cfg.thickness, x, dx, self.delta, self.count], device=device)
            averaged = True
        if averaged:
            wp.launch(apply_averaged, dim=self.cloth_count, inputs=[self.cloth_particles, self.delta, self.count, dx],
                      device=device)


def _transform_inverse_point(xform: np.ndarray, point: np.ndarray) -> np.ndarray:
    """Point in the frame of a Newton transform (p, q = x, y, z, w)."""
    p = np.asarray(xform[:3], np.float64)
    x, y, z, w = (float(a) for a in xform[3:])
    rot = np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])
    return rot.T @ (np.asarray(point, np.float64) - p)

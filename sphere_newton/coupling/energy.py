# SPDX-License-Identifier: Apache-2.0
"""Energy accounting of a closed scene: a scene without inflow never gains energy.

:class:`EnergyCheck` sums, per world and on the device, the kinetic and gravitational energy of the active fluid
particles, the cloth particles and the rigid bodies, plus the cloth's elastic energy (``C^2 / (2 alpha)`` of
every compliant XPBD constraint), and compares it on the host, at the stepper's frame boundary, with its value
at the start of the first frame. Gravitational energy ``m |g| (h - h_low)`` is measured from the lowest level
each world can reach: its lowest floor (the bottom of a static fluid container, a static ground plane facing up)
or, if lower or without one, its lowest fluid particle, cloth particle or body centre of mass at that start.
So the start energy is what the scene can release by falling and settling, and the bound is a fraction of it
(the rise itself, ``E - E0``, does not depend on the level). A rise above ``bound`` raises
:class:`~sphere_newton.sph.SimulationDivergedError` with kind ``"energy"``.

The sums go into ``STRIPES`` float64 copies per world (the solver's stripes, :mod:`sphere_newton.sph.diagnostics`),
folded on the host when the check reads them; no host read happens inside a frame.
"""

from __future__ import annotations

import math

import numpy as np
import warp as wp

import newton

from ..cloth.solver import CON_AREA, CON_DISTANCE, CON_SHEAR
from ..sph.diagnostics import STRIPES, SimulationDivergedError

E_FLUID_KINETIC = wp.constant(0)
E_FLUID_POTENTIAL = wp.constant(1)
E_CLOTH_KINETIC = wp.constant(2)
E_CLOTH_POTENTIAL = wp.constant(3)
E_CLOTH_ELASTIC = wp.constant(4)
E_BODY_KINETIC = wp.constant(5)
E_BODY_POTENTIAL = wp.constant(6)
SLOTS = 7
SLOT_NAMES = ("fluid_kinetic", "fluid_potential", "cloth_kinetic", "cloth_potential", "cloth_elastic",
              "body_kinetic", "body_potential")

PART_NONE = wp.constant(0)
PART_FLUID = wp.constant(1)
PART_CLOTH = wp.constant(2)
NO_HEIGHT = 1.0e30


@wp.func
def slot_index(world: int, tid: int, stripes: int, slot: int) -> int:
    return ((wp.max(world, 0) * stripes) + tid % stripes) * SLOTS + slot


@wp.func
def height(gravity: wp.array[wp.vec3], world: int, x: wp.vec3) -> float:
    """``-g . x`` [m^2/s^2]: the gravitational energy per mass above the origin (0 without gravity)."""
    return -wp.dot(gravity[wp.max(world, 0)], x)


@wp.kernel
def particle_low(x: wp.array[wp.vec3], mass: wp.array[float], flags: wp.array[wp.int32], part: wp.array[wp.int32],
                 world: wp.array[wp.int32], gravity: wp.array[wp.vec3], low: wp.array[float]):
    i = wp.tid()
    if part[i] == PART_NONE or mass[i] <= 0.0 or (flags[i] & int(newton.ParticleFlags.ACTIVE)) == 0:
        return
    w = wp.max(world[i], 0)
    wp.atomic_min(low, w, height(gravity, w, x[i]))


@wp.kernel
def body_low(body_q: wp.array[wp.transform], body_com: wp.array[wp.vec3], mass: wp.array[float],
             world: wp.array[wp.int32], gravity: wp.array[wp.vec3], low: wp.array[float]):
    b = wp.tid()
    if mass[b] <= 0.0:
        return
    w = wp.max(world[b], 0)
    wp.atomic_min(low, w, height(gravity, w, wp.transform_point(body_q[b], body_com[b])))


@wp.kernel
def particle_energy(x: wp.array[wp.vec3], v: wp.array[wp.vec3], mass: wp.array[float], flags: wp.array[wp.int32],
                    part: wp.array[wp.int32], world: wp.array[wp.int32], gravity: wp.array[wp.vec3],
                    low: wp.array[float], stripes: int, out: wp.array[wp.float64]):
    i = wp.tid()
    kind = part[i]
    if kind == PART_NONE or (flags[i] & int(newton.ParticleFlags.ACTIVE)) == 0:
        return
    w = wp.max(world[i], 0)
    m = wp.float64(mass[i])
    vi = v[i]
    kinetic = wp.float64(0.5) * m * wp.float64(wp.dot(vi, vi))
    potential = m * (wp.float64(height(gravity, w, x[i])) - wp.float64(low[w]))
    k_slot = E_FLUID_KINETIC
    p_slot = E_FLUID_POTENTIAL
    if kind == PART_CLOTH:
        k_slot = E_CLOTH_KINETIC
        p_slot = E_CLOTH_POTENTIAL
    wp.atomic_add(out, slot_index(w, i, stripes, k_slot), kinetic)
    wp.atomic_add(out, slot_index(w, i, stripes, p_slot), potential)


@wp.kernel
def body_energy(body_q: wp.array[wp.transform], body_qd: wp.array[wp.spatial_vector],
                body_com: wp.array[wp.vec3], mass: wp.array[float], inertia: wp.array[wp.mat33],
                world: wp.array[wp.int32], gravity: wp.array[wp.vec3], low: wp.array[float], stripes: int,
                out: wp.array[wp.float64]):
    """Newton's twist: linear velocity of the centre of mass and angular velocity, both in the world frame;
    the inertia is about the centre of mass in the body frame."""
    b = wp.tid()
    m = mass[b]
    if m <= 0.0:
        return
    w = wp.max(world[b], 0)
    q = body_q[b]
    qd = body_qd[b]
    v = wp.spatial_top(qd)
    omega = wp.quat_rotate_inv(wp.transform_get_rotation(q), wp.spatial_bottom(qd))
    kinetic = wp.float64(0.5 * m * wp.dot(v, v)) + wp.float64(0.5 * wp.dot(omega, inertia[b] * omega))
    h = height(gravity, w, wp.transform_point(q, body_com[b]))
    potential = wp.float64(m) * (wp.float64(h) - wp.float64(low[w]))
    wp.atomic_add(out, slot_index(w, b, stripes, E_BODY_KINETIC), kinetic)
    wp.atomic_add(out, slot_index(w, b, stripes, E_BODY_POTENTIAL), potential)


@wp.func
def constraint_value(kind: int, r: wp.vec4, x0: wp.vec3, x1: wp.vec3, x2: wp.vec3, x3: wp.vec3) -> float:
    """The value C of one of the cloth solver's constraints (``SolverClothXPBD``'s kinds and rest data)."""
    if kind == CON_DISTANCE:
        return wp.length(x0 - x1) - r[0]
    if kind == CON_AREA:
        return wp.length(wp.cross(x1 - x0, x2 - x0)) / (2.0 * r[0]) - 1.0
    if kind == CON_SHEAR:
        e1 = x1 - x0
        e2 = x2 - x0
        return wp.dot(e1 * r[0] + e2 * r[2], e1 * r[1] + e2 * r[3])
    # bending: dihedral angle across edge (x2, x3) between triangles (x0, x2, x3) and (x1, x3, x2)
    n1 = wp.cross(x2 - x0, x3 - x0)
    n2 = wp.cross(x3 - x1, x2 - x1)
    e = x3 - x2
    if wp.length(e) < 1.0e-9 or wp.length(n1) < 1.0e-9 or wp.length(n2) < 1.0e-9:
        return 0.0
    n1 = wp.normalize(n1)
    n2 = wp.normalize(n2)
    theta = wp.atan2(wp.dot(wp.cross(n1, n2), wp.normalize(e)), wp.dot(n1, n2))
    a = theta - r[0]
    if a > wp.pi:
        a = a - 2.0 * wp.pi
    if a < -wp.pi:
        a = a + 2.0 * wp.pi
    return a


@wp.kernel
def elastic_energy(indices: wp.array[wp.vec4i], kind: wp.array[wp.int32], rest: wp.array[wp.vec4],
                   compliance: wp.array[float], x: wp.array[wp.vec3], world: wp.array[wp.int32], stripes: int,
                   out: wp.array[wp.float64]):
    c = wp.tid()
    alpha = compliance[c]
    if alpha <= 0.0:
        return  # a rigid constraint stores no energy (its force lambda / dt^2 does work alpha lambda^2 ... -> 0)
    idx = indices[c]
    value = constraint_value(kind[c], rest[c], x[idx[0]], x[idx[1]], x[wp.max(idx[2], 0)], x[wp.max(idx[3], 0)])
    energy = wp.float64(value) * wp.float64(value) / (wp.float64(2.0) * wp.float64(alpha))
    wp.atomic_add(out, slot_index(world[idx[0]], c, stripes, E_CLOTH_ELASTIC), energy)


def constraint_arrays(cloth) -> tuple:
    """The cloth solver's constraints: indices, kinds, rest data and compliances (its ``constraints`` struct,
    or the separate ``c_*`` arrays of the solver before it)."""
    cons = getattr(cloth, "constraints", None)
    if cons is not None:
        return cons.indices, cons.kind, cons.rest, cons.compliance
    return cloth.c_indices, cloth.c_kind, cloth.c_rest, cloth.c_compliance


def check_bound(bound) -> float | None:
    """``bound`` validated: None or 0 (off), else a positive finite fraction (0.01 = 1%)."""
    if bound is None:
        return None
    if isinstance(bound, bool) or not isinstance(bound, (int, float)) or not math.isfinite(bound) or bound < 0.0:
        raise ValueError(f"energy_bound must be None or a non-negative finite fraction of the start energy "
                         f"(0.01 = 1%; None or 0 = off); got {bound!r}")
    return float(bound) if bound > 0.0 else None


class EnergyCheck:
    """Total energy of a scene's worlds and the check that it never rises above its start by more than ``bound``.

    Args:
        model: The Newton model.
        fluid: The fluid solver or None (its particles: ``sph:rest_density > 0``).
        cloth: The cloth solver or None (its particles and constraints).
        bound: Largest allowed rise, a fraction of each world's start energy (None or 0: off).
        inflow: Why energy may enter the scene (emitters, driven joints), or None: the check is then off
            whatever ``bound`` says (:attr:`disabled_reason`); the energy is still measured on request.
        count_elastic: Check the total with the cloth's elastic energy (:attr:`count_elastic`).
    """

    def __init__(self, model: newton.Model, fluid=None, cloth=None, bound: float | None = 0.01,
                 inflow: str | None = None, count_elastic: bool = False):
        self.model = model
        self.cloth = cloth
        self.hint = ""
        """What the owner of the check suggests when it fires (added to the error's message; "" for none)."""
        if not isinstance(count_elastic, bool):
            raise ValueError(f"count_elastic must be True or False; got {count_elastic!r}")
        self.count_elastic = count_elastic
        """Whether the checked energy includes the cloth's elastic energy. The start energy always does, so
        leaving it out of the current value (the default) checks a lower bound of the energy, which a scene that
        conserves energy can never push above the start: XPBD's contact projection leaves transient strain that
        counts as a gain (docs/coupling.md, "Energy check") though it never turns into motion."""
        self._bound = check_bound(bound)
        self.inflow = inflow
        device = model.device
        n = model.particle_count
        part = np.zeros(max(n, 1), np.int32)
        if fluid is not None and n:
            part[:n][fluid.rest_density.numpy() > 0.0] = int(PART_FLUID)
        if cloth is not None and cloth.cloth_count:
            part[cloth.cloth_particles.numpy()] = int(PART_CLOTH)
        self._part = wp.array(part, dtype=wp.int32, device=device)
        self.worlds = max(int(model.world_count), 1)
        self.stripes = max(1, int(STRIPES) // self.worlds)
        self._sums = wp.zeros(self.worlds * self.stripes * SLOTS, dtype=wp.float64, device=device)
        self._low = wp.full(self.worlds, NO_HEIGHT, dtype=float, device=device)
        self._gravity = model.gravity if model.gravity is not None else wp.zeros(self.worlds, dtype=wp.vec3,
                                                                                  device=device)
        self.start: np.ndarray | None = None
        """Energy per world and slot at the start of the first frame [J] (``worlds x SLOTS``), None before."""
        self.last: np.ndarray | None = None
        """Energy per world and slot at the last check [J]."""
        self.max_gain: float | None = None
        """Largest relative rise seen at a check so far (over worlds; negative: the energy fell), None before."""

    @property
    def bound(self) -> float | None:
        """Largest allowed rise as a fraction of the start energy (None: off); validated when set."""
        return self._bound

    @bound.setter
    def bound(self, value) -> None:
        self._bound = check_bound(value)

    @property
    def disabled_reason(self) -> str | None:
        """Why the check does not run, or None when it does."""
        if self._bound is None:
            return "energy_bound is None or 0"
        return self.inflow

    @property
    def enabled(self) -> bool:
        return self.disabled_reason is None

    def measure(self, state: newton.State) -> np.ndarray:
        """Launch the reductions for ``state`` and return the host copy, ``worlds x SLOTS`` [J] (synchronises)."""
        self._launch(state)
        return self._sums.numpy().reshape(self.worlds, self.stripes, SLOTS).sum(axis=1)

    def _launch(self, state: newton.State) -> None:
        model = self.model
        device = model.device
        self._sums.zero_()
        n = model.particle_count
        if n:
            wp.launch(particle_energy, dim=n,
                      inputs=[state.particle_q, state.particle_qd, model.particle_mass, model.particle_flags,
                              self._part, model.particle_world, self._gravity, self._low, self.stripes, self._sums],
                      device=device)
        if model.body_count and state.body_q is not None:
            wp.launch(body_energy, dim=model.body_count,
                      inputs=[state.body_q, state.body_qd, model.body_com, model.body_mass, model.body_inertia,
                              model.body_world, self._gravity, self._low, self.stripes, self._sums], device=device)
        cloth = self.cloth
        if cloth is not None and cloth.constraint_count:
            wp.launch(elastic_energy, dim=cloth.constraint_count,
                      inputs=[*constraint_arrays(cloth), state.particle_q, model.particle_world, self.stripes,
                              self._sums], device=device)

    def begin(self, state: newton.State) -> None:
        """Take the reference: each world's lowest point and its start energy (once; later calls do nothing)."""
        if self.start is not None:
            return
        model = self.model
        device = model.device
        self._low.fill_(NO_HEIGHT)
        if model.particle_count:
            wp.launch(particle_low, dim=model.particle_count,
                      inputs=[state.particle_q, model.particle_mass, model.particle_flags, self._part,
                              model.particle_world, self._gravity, self._low], device=device)
        if model.body_count and state.body_q is not None:
            wp.launch(body_low, dim=model.body_count,
                      inputs=[state.body_q, model.body_com, model.body_mass, model.body_world, self._gravity,
                              self._low], device=device)
        floors = floor_heights(model)
        self._low.assign(np.minimum(self._low.numpy(), floors).astype(np.float32))
        self.start = self.measure(state)
        self.last = self.start

    def gains(self, energy: np.ndarray) -> np.ndarray:
        """Relative rise of each world's checked ``energy`` (without the elastic part unless
        :attr:`count_elastic`) over its whole start energy (0 where the start energy is 0)."""
        e0 = self.start.sum(axis=1)
        e = energy.sum(axis=1) if self.count_elastic else energy.sum(axis=1) - energy[:, int(E_CLOTH_ELASTIC)]
        return np.where(e0 > 0.0, (e - e0) / np.where(e0 > 0.0, e0, 1.0), 0.0)

    def check(self, state: newton.State, frame: int) -> None:
        """At a frame boundary: measure, and raise ``SimulationDivergedError`` (kind ``"energy"``) if a world's
        energy rose above its start by more than :attr:`bound`. Does nothing while disabled."""
        if not self.enabled or self.start is None:
            return
        self.last = self.measure(state)
        gains = self.gains(self.last)
        w = int(np.argmax(gains))
        gain = float(gains[w])
        self.max_gain = gain if self.max_gain is None else max(self.max_gain, gain)
        if not gain > self._bound:
            return
        e, e0 = self.last[w], self.start[w]
        parts = ", ".join(f"{name} {e[k]:.4g} J (start {e0[k]:.4g})" for k, name in enumerate(SLOT_NAMES)
                          if e[k] or e0[k])
        raise SimulationDivergedError(
            frame, f"energy rose {gain:.2%} above its start, more than energy_bound = {self._bound:.2%}",
            f"frame {frame}, world {w}: {e.sum():.6g} J against {e0.sum():.6g} J at the start; {parts}"
            + (f". {self.hint}" if self.hint else ""), ("energy",))

    def diagnostics(self, state: newton.State | None = None) -> dict:
        """Energies summed over the worlds [J] (measured now when ``state`` is given, else those of the last
        check), the largest relative rise over its start among the worlds now (``energy_gain``) and so far at
        checks (``energy_max_gain``, None before the first), and the bound in force (None while off)."""
        if state is not None:
            if self.start is None:
                self.begin(state)
            self.last = self.measure(state)
        out = {"energy_bound": self._bound if self.enabled else None}
        if self.last is None:
            return out
        e = self.last.sum(axis=0)
        out.update({
            "energy": float(e.sum()),
            "energy_start": float(self.start.sum()),
            "energy_kinetic": float(e[[0, 2, 5]].sum()),
            "energy_potential": float(e[[1, 3, 6]].sum()),
            "energy_elastic": float(e[4]),
            "energy_gain": float(self.gains(self.last).max()),
            "energy_max_gain": self.max_gain,
        })
        return out


def inflow_reason(model: newton.Model, emitters) -> str | None:
    """Why energy may enter a scene (its emitters, driven joints), or None for a closed scene."""
    if emitters:
        return "the scene has emitters (energy flows in)"
    ke = getattr(model, "joint_target_ke", None)
    if model.joint_dof_count and ke is not None and np.any(ke.numpy() != 0.0):
        return "the scene has driven joints (joint_target_ke != 0: energy flows in)"
    return None


def floor_heights(model: newton.Model) -> np.ndarray:
    """Per world, the lowest floor of the static shapes, as ``-g . x`` [m^2/s^2] (``NO_HEIGHT`` without one):
    the bottom of each box or sphere fluid container (``sph:container = 1``) and each plane facing up."""
    worlds = max(int(model.world_count), 1)
    floors = np.full(worlds, NO_HEIGHT)
    if not model.shape_count or model.gravity is None:
        return floors
    gravity = model.gravity.numpy().reshape(-1, 3)
    types = model.shape_type.numpy()
    body = model.shape_body.numpy()
    xform = model.shape_transform.numpy()
    scale = model.shape_scale.numpy()
    shape_world = model.shape_world.numpy() if model.shape_world is not None else np.full(len(types), -1)
    sph = getattr(model, "sph", None)
    container = getattr(sph, "container", None) if sph is not None else None
    container = container.numpy() if container is not None else np.zeros(len(types), np.int32)
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], np.float64)
    for s in range(len(types)):
        if body[s] >= 0:
            continue
        p, rot = xform[s][:3], _rotation(xform[s][3:])
        targets = range(worlds) if shape_world[s] < 0 else [int(shape_world[s])]
        for w in targets:
            g = gravity[min(w, len(gravity) - 1)]
            gm = float(np.linalg.norm(g))
            if gm == 0.0:
                continue
            if types[s] == int(newton.GeoType.PLANE):
                if float(-g @ (rot @ np.array([0.0, 0.0, 1.0]))) < 0.999 * gm:
                    continue  # a tilted or overhanging plane is no floor
                h = float(-g @ p)
            elif container[s] and types[s] == int(newton.GeoType.BOX):
                h = float(np.min((p + (corners * scale[s]) @ rot.T) @ -g))
            elif container[s] and types[s] == int(newton.GeoType.SPHERE):
                h = float(-g @ p) - gm * float(scale[s][0])
            else:
                continue
            floors[w] = min(floors[w], h)
    return floors


def _rotation(q: np.ndarray) -> np.ndarray:
    x, y, z, w = (float(a) for a in q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])

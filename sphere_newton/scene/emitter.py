# SPDX-License-Identifier: Apache-2.0
"""Fluid emitters: particles pre-allocated inactive in the model and switched on, layer by layer, at a nozzle.

:func:`add_emitter` adds the particles (without ``ParticleFlags.ACTIVE``, parked in a line behind the nozzle)
and returns an :class:`Emitter`; after ``finalize`` the scene stepper calls :meth:`Emitter.emit` before each
step. A layer is a disc of particles on a square lattice across the nozzle; layer ``L`` leaves the nozzle at
``start + L spacing / speed`` and is placed where it has flown to by the end of the emitting call. It moves at
the nozzle's velocity (the inflow buffer: the ``INFLOW`` particle flag) until an emitting call finds it
``inflow_length`` (one spacing) past the nozzle, as the water in a nozzle is driven by what is behind it.

Every emitter is scheduled on the device: its layer count (``emitted``), its schedule (start, seconds between
layers) and its nozzle offsets are device arrays, and a launch switches on what is due by a device clock, so a
stepper can capture a frame with emitters in it (no host read). One :class:`Emitter` serves one world (the
stepper's clock, :meth:`Emitter.emit_clock`; :meth:`Emitter.emit` takes a host time), or the same nozzle in
every world of a replicated model (:meth:`Emitter.replicate`), each world on its own clock
(:meth:`Emitter.emit_worlds`) and reset on its own (:meth:`Emitter.reset_worlds`). A rate change is applied
between frames (:meth:`Emitter.apply_rate_change`), by rewriting the schedule array the graph reads.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import warp as wp

import newton

from ..sph.params import ACTIVE, INFLOW
from ..sph.solver import SolverSPH
from .fluid import _vec3, particle_mass


@wp.func
def layers_due(t: float, start: float, layer_dt: float, layers: int, emitted: int) -> int:
    """How many layers have left the nozzle by time ``t`` (``emitted`` if the nozzle is shut: rate 0, an
    infinite ``layer_dt``)."""
    if not wp.isfinite(layer_dt):
        return emitted
    if t < start:
        return 0
    return wp.min(layers, int(wp.floor((t - start) / layer_dt + 1.0e-6)) + 1)


@wp.kernel
def activate_due_layers(
    first: int,
    world_stride: int,
    layers: int,
    layer_size: int,
    offsets: wp.array[wp.vec3],
    origin: wp.vec3,
    velocity: wp.vec3,
    inflow_length: float,  # how far past the nozzle a particle keeps the nozzle's velocity
    schedule: wp.array[float],  # (start, seconds between layers)
    clock: wp.array[float],  # [worlds] the time of each world
    lead: float,  # emit for clock + lead (the end of the coming step)
    world_offset: wp.array[wp.vec3],  # [worlds] where each world's nozzle is moved to
    emitted: wp.array[wp.int32],  # [worlds] layers already out
    flags: wp.array[wp.int32],
    x: wp.array[wp.vec3],
    v: wp.array[wp.vec3],
):
    """Switch on the layers due by ``clock + lead``, in the inflow buffer (``INFLOW``); let the particles of the
    layers out before that leave the buffer once they are ``inflow_length`` past the nozzle."""
    tid = wp.tid()
    per_world = layers * layer_size
    w = tid / per_world
    k = tid % per_world
    layer = k / layer_size
    i = w * world_stride + first + k
    if layer < emitted[w]:
        f = flags[i]
        if (f & INFLOW) != 0:
            speed = wp.length(velocity)
            if speed == 0.0 or wp.dot(x[i] - origin - world_offset[w], velocity) >= inflow_length * speed:
                flags[i] = f & ~INFLOW
        return
    t = clock[w] + lead
    start = schedule[0]
    layer_dt = schedule[1]
    if layer >= layers_due(t, start, layer_dt, layers, emitted[w]):
        return
    age = t - (start + float(layer) * layer_dt)
    x[i] = origin + world_offset[w] + offsets[k % layer_size] + velocity * age
    v[i] = velocity
    flags[i] = flags[i] | ACTIVE | INFLOW


@wp.kernel
def count_due_layers(
    schedule: wp.array[float],
    layers: int,
    clock: wp.array[float],
    lead: float,
    emitted: wp.array[wp.int32],
):
    w = wp.tid()
    emitted[w] = wp.max(emitted[w], layers_due(clock[w] + lead, schedule[0], schedule[1], layers, emitted[w]))


@wp.kernel
def reset_world_emitters(
    mask: wp.array[wp.int32],
    offset: wp.array[wp.vec3],
    set_offset: int,
    emitted: wp.array[wp.int32],
    world_offset: wp.array[wp.vec3],
):
    w = wp.tid()
    if mask[w] == 0:
        return
    emitted[w] = 0
    if set_offset != 0:
        world_offset[w] = offset[w]


@dataclass
class Emitter:
    """A nozzle that switches on pre-allocated fluid particles (see :func:`add_emitter`), scheduled on the device.

    The device arrays are made on first use, or by :meth:`prepare` (a stepper calls it before capturing)."""

    first: int
    """Index of the emitter's first particle."""
    layers: int
    """Layers pre-allocated."""
    layer_size: int
    """Particles per layer."""
    origin: tuple[float, float, float]
    velocity: tuple[float, float, float]
    spacing: float
    start: float
    offsets: np.ndarray
    interval: float | None = None
    """Seconds between layers (None: ``spacing / |velocity|``, a solid jet)."""
    name: str = "emitter"
    """A label (the viewer's rate control shows it)."""
    worlds: int = 0
    """Worlds the emitter runs in, each on its own clock (:meth:`replicate`); 0: one world."""
    world_stride: int = 0
    """Particles per world: world ``w``'s copy of the emitter starts at ``first + w world_stride``."""
    inflow_length: float | None = None
    """How far past the nozzle [m] an emitted particle still moves at the nozzle's velocity (the inflow buffer,
    ``INFLOW`` in :mod:`sphere_newton.sph.particles`; None: one spacing). The check runs at each emitting call
    (each coupled step), so a particle is held until it is between ``inflow_length`` and ``inflow_length`` plus
    one step's flight past the nozzle. Without the buffer the sheet ahead, slowing, pushed the newest layers back
    to where the next layers are placed, which then landed on them (the seed Waterfall blew up so at 20,000
    particles: density 1.31 rest at 0.09 s). A nozzle closer than a few spacings to the water it feeds still
    places layers into it: keep it clear of the pool."""
    _offsets: wp.array | None = None
    _new_interval: float | None = None  # a rate change, applied by apply_rate_change()
    _start0: float | None = None  # the start before any rate change (reset() goes back to it)
    _emitted: wp.array | None = None  # [max(worlds, 1)] layers out in each world
    _world_offset: wp.array | None = None  # [max(worlds, 1)] nozzle offset of each world
    _schedule: wp.array | None = None  # (start, layer_dt) as the kernels read them
    _clock: wp.array | None = None  # emit()'s host time, as a device clock

    @property
    def count(self) -> int:
        return self.layers * self.layer_size

    @property
    def layer_dt(self) -> float:
        if self.interval is not None:
            return self.interval
        return self.spacing / float(np.linalg.norm(self.velocity))

    @property
    def end_time(self) -> float:
        """When the last layer leaves the nozzle [s]."""
        return self.start + (self.layers - 1) * self.layer_dt

    @property
    def rate(self) -> float:
        """Volume flow [m^3/s]: one layer of ``layer_size`` particles of ``spacing^3`` every ``layer_dt``."""
        return self.layer_size * self.spacing**3 / self.layer_dt

    @property
    def emitted(self) -> int:
        """Layers switched on so far (world 0; a host read)."""
        if self._emitted is None:
            return 0
        return int(self._emitted.numpy()[0])

    def prepare(self, device) -> None:
        """Make the device arrays on ``device`` (no allocation is left for a captured emission)."""
        if self._emitted is not None and self._emitted.device == wp.get_device(device):
            return
        n = max(self.worlds, 1)
        self._offsets = wp.array(self.offsets, dtype=wp.vec3, device=device)
        self._emitted = wp.zeros(n, dtype=wp.int32, device=device)
        self._world_offset = wp.zeros(n, dtype=wp.vec3, device=device)
        self._schedule = wp.zeros(2, dtype=float, device=device)
        self._clock = wp.zeros(1, dtype=float, device=device)
        self._write_schedule()

    def _write_schedule(self) -> None:
        self._schedule.assign(np.array([self.start, self.layer_dt], np.float32))

    def set_rate(self, rate: float) -> None:
        """Change the volume flow [m^3/s] from the next frame on (0 stops the nozzle); the layers already out
        stay where they are. Raises ``ValueError`` for a negative or non-finite rate, and for a replicated
        emitter (its worlds keep the rate they were built with)."""
        if self.worlds:
            raise ValueError("a replicated emitter (Emitter.replicate) keeps its rate")
        if not (isinstance(rate, (int, float)) and math.isfinite(rate) and rate >= 0.0):
            raise ValueError(f"emitter rate must be a finite number >= 0 m^3/s; got {rate!r}")
        self._new_interval = math.inf if rate == 0.0 else self.layer_size * self.spacing**3 / float(rate)

    @property
    def rate_change_pending(self) -> bool:
        return self._new_interval is not None

    def apply_rate_change(self, t: float) -> None:
        """Apply a :meth:`set_rate` at time ``t`` [s] (between frames: one host read of the layers out): the
        layers out so far are due, the next follows one new interval after the last."""
        if self._new_interval is None:
            return
        interval, self._new_interval = self._new_interval, None
        if self._start0 is None:
            self._start0 = self.start
        if math.isfinite(interval):
            emitted = self.emitted
            if emitted > 0:
                self.start = t - (emitted - 1) * interval
            elif t >= self.start:
                self.start = t
        self.interval = interval
        if self._schedule is not None:
            self._write_schedule()

    def emit_clock(self, model: newton.Model, state: newton.State, clock: wp.array, lead: float = 0.0) -> None:
        """Switch on the layers due by ``clock[0] + lead`` [s] (``clock`` a device array; two launches, no host
        read, capturable); for a replicated emitter ``clock`` holds one time per world."""
        self.prepare(model.device)
        worlds = max(self.worlds, 1)
        inflow = self.spacing if self.inflow_length is None else float(self.inflow_length)
        wp.launch(activate_due_layers, dim=worlds * self.count,
                  inputs=[self.first, self.world_stride, self.layers, self.layer_size, self._offsets,
                          wp.vec3(*self.origin), wp.vec3(*self.velocity), inflow, self._schedule, clock, float(lead),
                          self._world_offset, self._emitted, model.particle_flags, state.particle_q,
                          state.particle_qd], device=model.device)
        wp.launch(count_due_layers, dim=worlds, inputs=[self._schedule, self.layers, clock, float(lead), self._emitted],
                  device=model.device)

    def emit(self, model: newton.Model, state: newton.State, t: float) -> int:
        """Switch on every layer due by the host time ``t`` [s] (a pending rate change first); returns how
        many (host reads: for tools and tests, a stepper uses :meth:`emit_clock`)."""
        if self.worlds:
            raise ValueError("a replicated emitter runs on per-world clocks: use emit_worlds")
        self.prepare(model.device)
        self.apply_rate_change(t)
        before = self.emitted
        self._clock.assign(np.array([t], np.float32))
        self.emit_clock(model, state, self._clock)
        return self.emitted - before

    def reset(self) -> None:
        """No layer out, the rate the emitter was built with."""
        if self._start0 is not None:
            self.start = self._start0
        if self._emitted is not None:
            self._emitted.zero_()
            self._write_schedule()

    # ------------------------------------------------------------------ one nozzle in every world
    def replicate(self, worlds: int, world_stride: int, device=None) -> Emitter:
        """This (one world's, not yet emitting) emitter in ``worlds`` worlds of a replicated model, world ``w``'s
        particles ``w world_stride`` indices later, each world on its own clock (:meth:`emit_worlds`)."""
        if isinstance(worlds, bool) or not isinstance(worlds, int) or worlds < 1:
            raise ValueError(f"worlds must be a positive integer; got {worlds!r}")
        e = Emitter(self.first, self.layers, self.layer_size, self.origin, self.velocity, self.spacing, self.start,
                    self.offsets, interval=self.interval, name=self.name, worlds=worlds,
                    world_stride=int(world_stride), inflow_length=self.inflow_length)
        e.prepare(device)
        return e

    def emit_worlds(self, model: newton.Model, state: newton.State, clock: wp.array, lead: float = 0.0) -> None:
        """Switch on, in every world ``w``, the layers due by ``clock[w] + lead`` [s] (a replicated emitter)."""
        if not self.worlds:
            raise ValueError("emit_worlds needs a replicated emitter (Emitter.replicate)")
        self.emit_clock(model, state, clock, lead)

    def reset_worlds(self, mask: wp.array, offsets: np.ndarray | None = None) -> None:
        """No layer out in the worlds where ``mask`` (device int32, one per world) is non-zero; ``offsets``
        (worlds x 3) moves those worlds' nozzles (None: they stay where they are)."""
        set_offset = offsets is not None
        offset = (wp.array(np.asarray(offsets, np.float32).reshape(self.worlds, 3), dtype=wp.vec3,
                           device=self._emitted.device) if set_offset else self._world_offset)
        wp.launch(reset_world_emitters, dim=self.worlds, inputs=[mask, offset, int(set_offset), self._emitted,
                                                                 self._world_offset], device=self._emitted.device)

    def emitted_per_world(self) -> np.ndarray:
        """Particles switched on so far in each world (one host read)."""
        if self._emitted is None:
            return np.zeros(max(self.worlds, 1), np.int64)
        return self._emitted.numpy().astype(np.int64) * self.layer_size

    def save_state(self):
        """What :meth:`restore_state` puts back: the layers out (per world) and the schedule."""
        return (None if self._emitted is None else wp.clone(self._emitted), self.start, self.interval)

    def restore_state(self, saved) -> None:
        emitted, self.start, self.interval = saved
        if emitted is not None:
            wp.copy(self._emitted, emitted)
            self._write_schedule()
        elif self._emitted is not None:
            self._emitted.zero_()
            self._write_schedule()


def nozzle_offsets(radius: float, spacing: float, width: float | None, e1, e2, centred: bool = False) -> np.ndarray:
    """One layer of a nozzle: a disc of ``radius`` (``width`` None) or a ``width`` x ``2 radius`` slot (long
    side along ``e1``) on a square lattice of ``spacing`` spanned by ``e1`` and ``e2``; at least one point. A
    disc's lattice has the nozzle's centre between four points, or on a point with ``centred``."""
    e1, e2 = np.asarray(e1, np.float64), np.asarray(e2, np.float64)
    if width is None:
        m = int(math.ceil(radius / spacing))
        half = 0.0 if centred else 0.5
        pts = [(a + half, b + half) for a in range(-m - 1, m + 2) for b in range(-m - 1, m + 2)]
        offsets = [a * spacing * e1 + b * spacing * e2 for a, b in pts if (a * a + b * b) * spacing**2 <= radius**2]
    else:
        na = max(1, int(round(width / spacing)))
        nb = max(1, int(round(2.0 * radius / spacing)))
        offsets = [(a - 0.5 * (na - 1)) * spacing * e1 + (b - 0.5 * (nb - 1)) * spacing * e2
                   for a in range(na) for b in range(nb)]
    if not offsets:
        offsets = [np.zeros(3)]
    return np.asarray(offsets, np.float32)


def add_emitter(
    builder: newton.ModelBuilder,
    origin: Sequence[float],
    velocity: Sequence[float],
    radius: float,
    spacing: float,
    duration: float,
    start: float = 0.0,
    density: float = 1000.0,
    kernel: str = "cubic",
    width: float | None = None,
    axes: Sequence[Sequence[float]] | None = None,
    layer_dt: float | None = None,
    layers: int | None = None,
    support_ratio: float = 2.0,
    centred: bool = False,
    inflow_length: float | None = None,
) -> Emitter:
    """Pre-allocate a jet of fluid particles leaving ``origin`` with ``velocity`` for ``duration`` seconds.

    Args:
        builder: The model builder (the ``sph`` attributes are registered on it if needed).
        origin: Centre of the nozzle [m].
        velocity: Jet velocity [m/s] (non-zero); the nozzle is the disc across it.
        radius: Nozzle radius [m] (a disc; with ``width`` a ``2 radius`` x ``width`` slot, the long side
            along the horizontal perpendicular of ``velocity``, for a sheet of water).
        spacing: Particle spacing [m]; the mass is the fluid lattice's (as :func:`add_fluid_block`).
        duration: Seconds of emission (>= one layer).
        start: Time of the first layer [s].
        density: Rest density [kg/m^3].
        kernel: Smoothing kernel the mass is calibrated for.
        width: Slot length [m] (None: a round nozzle).
        axes: Two orthonormal directions spanning the nozzle (the slot's long side along the first); None:
            the horizontal perpendicular of ``velocity`` and the third direction. The USD emitter builder
            passes the prim's local X and Y, so the velocity may be oblique to the nozzle.
        layer_dt: Seconds between layers (None: ``spacing / speed``, a solid jet; larger: a sparser one, for a
            given volume flow).
        layers: Layers to pre-allocate instead of the number ``duration`` gives.
        support_ratio: Kernel support radius / spacing.
        centred: A round nozzle's lattice has a point on the nozzle's centre (False: the centre lies between
            four points).
        inflow_length: How far past the nozzle [m] a new particle keeps the nozzle's velocity
            (:attr:`Emitter.inflow_length`; None: one spacing, 0: released at the next emitting call).
    """
    o = _vec3("origin", origin)
    vel = _vec3("velocity", velocity)
    speed = float(np.linalg.norm(vel))
    if speed <= 0.0:
        raise ValueError(f"velocity must be non-zero; got {velocity!r}")
    for name, value in (("radius", radius), ("spacing", spacing), ("duration", duration), ("density", density)):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
            raise ValueError(f"{name} must be a positive number; got {value!r}")
    if width is not None and not (isinstance(width, (int, float)) and width > 0):
        raise ValueError(f"width must be a positive number or None; got {width!r}")
    if inflow_length is not None and (isinstance(inflow_length, bool) or not isinstance(inflow_length, (int, float))
                                      or not math.isfinite(inflow_length) or inflow_length < 0):
        raise ValueError(f"inflow_length must be a number >= 0 [m] or None; got {inflow_length!r}")
    d = vel / speed
    if axes is None:
        helper = np.array([0.0, 0.0, 1.0]) if abs(d[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
        e1 = np.cross(d, helper)
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(d, e1)
    else:
        e1, e2 = (_vec3("axes", a) for a in axes)
        if not (np.isclose(np.linalg.norm(e1), 1.0) and np.isclose(np.linalg.norm(e2), 1.0)
                and abs(float(e1 @ e2)) < 1e-6):
            raise ValueError(f"axes must be two orthonormal directions; got {axes!r}")
        if abs(float(np.cross(e1, e2) @ d)) < 1e-6:
            raise ValueError("velocity must not lie in the nozzle's plane (spanned by axes)")
    offsets = nozzle_offsets(radius, spacing, width, e1, e2, centred)
    interval = None
    if layer_dt is not None:
        if not (isinstance(layer_dt, (int, float)) and math.isfinite(layer_dt) and layer_dt > 0):
            raise ValueError(f"layer_dt must be a positive number or None; got {layer_dt!r}")
        interval = float(layer_dt)
    else:
        layer_dt = spacing / speed
    if layers is None:
        layers = max(1, int(math.floor(duration / layer_dt + 1e-6)) + 1)
    elif isinstance(layers, bool) or not isinstance(layers, int) or layers < 1:
        raise ValueError(f"layers must be a positive integer or None; got {layers!r}")
    SolverSPH.register_custom_attributes(builder)
    first = builder.particle_count
    n = layers * len(offsets)
    # parked behind the nozzle, one spacing per layer, inactive until emitted
    parked = [tuple(o - d * spacing * (L + 1) + off) for L in range(layers) for off in offsets]
    mass = particle_mass(spacing, density, kernel, support_ratio)
    builder.add_particles(
        pos=parked, vel=[tuple(vel)] * n, mass=[mass] * n, radius=[0.5 * spacing] * n, flags=[0] * n,
        custom_attributes={"sph:rest_density": [float(density)] * n,
                           "sph:support_radius": [support_ratio * spacing] * n,
                           "sph:spacing": [float(spacing)] * n},
    )
    return Emitter(first, layers, len(offsets), tuple(float(a) for a in o), tuple(float(a) for a in vel),
                   float(spacing), float(start), offsets, interval=interval,
                   inflow_length=None if inflow_length is None else float(inflow_length))

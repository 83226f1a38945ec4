# SPDX-License-Identifier: Apache-2.0
"""Fluid emitters: particles pre-allocated inactive in the model and switched on, layer by layer, at a nozzle.

:func:`add_emitter` adds the particles (without ``ParticleFlags.ACTIVE``, parked in a line behind the nozzle)
and returns an :class:`Emitter`; after ``finalize`` the scene stepper calls :meth:`Emitter.emit` before each
step. A layer is a disc of particles on a square lattice across the nozzle; layer ``L`` leaves the nozzle at
``start + L spacing / speed`` and is placed where it has flown to by the end of the emitting call.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import warp as wp

import newton

from ..sph.params import ACTIVE
from ..sph.solver import SolverSPH
from .fluid import _vec3, particle_mass


@wp.kernel
def activate_layers(
    first: int,
    layer_size: int,
    layer_begin: int,
    offsets: wp.array[wp.vec3],
    origin: wp.vec3,
    velocity: wp.vec3,
    layer_dt: float,
    start: float,
    t_now: float,
    flags: wp.array[wp.int32],
    x: wp.array[wp.vec3],
    v: wp.array[wp.vec3],
):
    k = wp.tid()
    layer = layer_begin + k / layer_size
    i = first + layer * layer_size + k % layer_size
    age = t_now - (start + float(layer) * layer_dt)
    x[i] = origin + offsets[k % layer_size] + velocity * age
    v[i] = velocity
    flags[i] = flags[i] | ACTIVE


@dataclass
class Emitter:
    """A nozzle that switches on pre-allocated fluid particles (see :func:`add_emitter`)."""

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
    emitted: int = 0
    """Layers switched on so far."""
    interval: float | None = None
    """Seconds between layers (None: ``spacing / |velocity|``, a solid jet)."""
    name: str = "emitter"
    """A label (the viewer's rate control shows it)."""
    _offsets: wp.array | None = None
    _new_interval: float | None = None  # a rate change, applied at the next emit()
    _start0: float | None = None  # the start before any rate change (reset() goes back to it)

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

    def set_rate(self, rate: float) -> None:
        """Change the volume flow [m^3/s] from the next emission on (0 stops the nozzle); the layers already
        out stay where they are. Raises ``ValueError`` for a negative or non-finite rate."""
        if not (isinstance(rate, (int, float)) and math.isfinite(rate) and rate >= 0.0):
            raise ValueError(f"emitter rate must be a finite number >= 0 m^3/s; got {rate!r}")
        self._new_interval = math.inf if rate == 0.0 else self.layer_size * self.spacing**3 / float(rate)

    def _apply_rate(self, t: float) -> None:
        interval, self._new_interval = self._new_interval, None
        if self._start0 is None:
            self._start0 = self.start
        if math.isfinite(interval):
            if self.emitted > 0:
                self.start = t - (self.emitted - 1) * interval  # the layers out so far are due; the next follows
            elif t >= self.start:
                self.start = t
        self.interval = interval

    def emit(self, model: newton.Model, state: newton.State, t: float) -> int:
        """Switch on every layer due by time ``t`` [s] (host scheduling, one launch); returns how many."""
        if self._new_interval is not None:
            self._apply_rate(t)
        if not math.isfinite(self.layer_dt):
            return 0  # rate 0: the nozzle is shut
        due = min(self.layers, int(math.floor((t - self.start) / self.layer_dt + 1e-6)) + 1) if t >= self.start else 0
        new = due - self.emitted
        if new <= 0:
            return 0
        if self._offsets is None or self._offsets.device != model.device:
            self._offsets = wp.array(self.offsets, dtype=wp.vec3, device=model.device)
        wp.launch(activate_layers, dim=new * self.layer_size,
                  inputs=[self.first, self.layer_size, self.emitted, self._offsets, wp.vec3(*self.origin),
                          wp.vec3(*self.velocity), self.layer_dt, self.start, float(t), model.particle_flags,
                          state.particle_q, state.particle_qd], device=model.device)
        self.emitted = due
        return new

    def reset(self) -> None:
        self.emitted = 0
        if self._start0 is not None:
            self.start = self._start0


def nozzle_offsets(radius: float, spacing: float, width: float | None, e1, e2) -> np.ndarray:
    """One layer of a nozzle: a disc of ``radius`` (``width`` None) or a ``width`` x ``2 radius`` slot (long
    side along ``e1``) on a square lattice of ``spacing`` spanned by ``e1`` and ``e2``; at least one point."""
    e1, e2 = np.asarray(e1, np.float64), np.asarray(e2, np.float64)
    if width is None:
        m = int(math.ceil(radius / spacing))
        pts = [(a + 0.5, b + 0.5) for a in range(-m - 1, m + 1) for b in range(-m - 1, m + 1)]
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
    offsets = nozzle_offsets(radius, spacing, width, e1, e2)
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
                   float(spacing), float(start), offsets, interval=interval)

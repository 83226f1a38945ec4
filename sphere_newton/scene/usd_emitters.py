# SPDX-License-Identifier: Apache-2.0
"""The default emitter builder of the USD reader: an emitter prim (:class:`~.usd_schema.EmitterSpec`) becomes
an :class:`~.emitter.Emitter` (:func:`~.emitter.add_emitter`); ``load_usd``'s default ``emitter_builder``.

The mapping (docs/usd.md, "Emitter"): the nozzle is the prim's local XY plane at its origin, its lattice
spanned by the prim's local X and Y (a ``rectangle``'s long side along X: ``width = 2 half_extents[0]``,
``radius = half_extents[1]``), sizes scaled by the prim's transform; the jet leaves with ``world_velocity``;
``rate`` sets the time between layers (``layer volume / rate``; without a rate one layer per
``spacing / normal speed``: a solid jet); ``start_time``/``end_time`` bound the layers and ``max_particles``
caps them (whole layers).
"""

from __future__ import annotations

import math

from .emitter import Emitter, add_emitter, nozzle_offsets
from .usd_schema import SPH_NS, EmitterSpec, UsdSchemaError


def emitter_layout(spec: EmitterSpec, spacing: float) -> tuple[int, float, int]:
    """(particles per layer, seconds between layers, layers) of ``spec`` at ``spacing``."""
    axes = spec.axes
    a, b = spec.world_size
    width = None if spec.shape == "circle" else 2.0 * a
    layer_size = len(nozzle_offsets(b if width is not None else a, spacing, width, axes[0], axes[1]))
    vn = spec.normal_speed
    if spec.rate is None:
        layer_dt = spacing / vn
    else:
        layer_dt = layer_size * spacing**3 / spec.rate
        if vn * layer_dt < 0.5 * spacing:
            raise UsdSchemaError(spec.path, SPH_NS + "rate",
                                 f"{spec.rate:g} m^3/s is more than twice what the nozzle passes at this velocity "
                                 f"(about {layer_size * spacing**2 * vn:g} m^3/s at spacing {spacing:g} m): the "
                                 "layers would be less than half a spacing apart")
    layers = math.inf
    if math.isfinite(spec.end_time):
        layers = int(math.floor((spec.end_time - spec.start_time) / layer_dt + 1e-6)) + 1
    if spec.max_particles is not None:
        cap = spec.max_particles // layer_size
        if cap < 1:
            raise UsdSchemaError(spec.path, SPH_NS + "max_particles",
                                 f"{spec.max_particles} is less than one layer of the nozzle ({layer_size} particles "
                                 f"at spacing {spacing:g} m)")
        layers = min(layers, cap)
    return layer_size, layer_dt, int(layers)


def build_usd_emitter(builder, spec: EmitterSpec, config) -> Emitter:
    """Pre-allocate the emitter's particles in ``builder`` (one world) at ``spec.spacing``; returns the
    :class:`Emitter` (the loader makes one per world for the stepper)."""
    spacing = spec.spacing
    _, layer_dt, layers = emitter_layout(spec, spacing)
    axes = spec.axes
    a, b = spec.world_size
    circle = spec.shape == "circle"
    return add_emitter(builder, tuple(spec.origin), tuple(spec.world_velocity), a if circle else b, spacing,
                       duration=layers * layer_dt, start=spec.start_time, density=spec.rest_density,
                       kernel=config.kernel, width=None if circle else 2.0 * a, axes=(axes[0], axes[1]),
                       layer_dt=layer_dt, layers=layers, support_ratio=spec.support_ratio)


def replicate_emitter(e: Emitter, offset: int) -> Emitter:
    """The same emitter in another world whose particles start ``offset`` indices later."""
    return Emitter(e.first + offset, e.layers, e.layer_size, e.origin, e.velocity, e.spacing, e.start, e.offsets,
                   interval=e.interval)

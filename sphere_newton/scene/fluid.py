# SPDX-License-Identifier: Apache-2.0
"""Fluid builders: add blocks of SPH particles to a Newton ``ModelBuilder``."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

import newton

from ..sph.smoothing import lattice_sums
from ..sph.solver import SolverSPH


def _vec3(name: str, value: Sequence[float]) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be three finite numbers; got {value!r}")
    return arr


def particle_mass(spacing: float, density: float, kernel: str = "cubic", support_ratio: float = 2.0) -> float:
    """Mass that puts a cubic lattice of ``spacing`` exactly at ``density`` (support radius ``support_ratio``
    x spacing)."""
    sum_w, _ = lattice_sums(spacing, support_ratio * spacing, kernel)
    return density / sum_w


def lattice_points(lower, upper, spacing: float) -> np.ndarray:
    """Cell centres of the cubic lattice of whole cells in ``[lower, upper]`` (N x 3 [m]; empty where an axis holds
    less than a cell): the positions :func:`add_fluid_block` fills."""
    lo, hi = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    counts = np.floor((hi - lo) / spacing + 1e-6).astype(int)
    if np.any(counts < 1):
        return np.zeros((0, 3))
    grid = np.stack(np.meshgrid(*[np.arange(c) for c in counts], indexing="ij"), axis=-1).reshape(-1, 3)
    return lo + (grid + 0.5) * spacing


def add_fluid_block(
    builder: newton.ModelBuilder,
    lower: Sequence[float],
    upper: Sequence[float],
    spacing: float,
    density: float = 1000.0,
    velocity: Sequence[float] = (0.0, 0.0, 0.0),
    jitter: float = 0.0,
    seed: int | None = None,
    kernel: str = "cubic",
    support_ratio: float = 2.0,
) -> range:
    """Fill the box ``[lower, upper]`` with fluid particles on a cubic lattice, in the builder's current world.

    Particles sit at the lattice cell centres, so a block touching a wall starts half a spacing from it.
    Each gets ``sph:rest_density = density`` and ``sph:support_radius = support_ratio x spacing``, radius
    ``spacing / 2`` and the mass that puts the lattice at rest density.

    Args:
        builder: The Newton model builder (the ``sph`` attributes are registered on it if needed).
        lower, upper: Opposite corners of the block [m].
        spacing: Particle spacing [m] (> 0).
        density: Rest density [kg/m^3] (> 0).
        velocity: Initial velocity [m/s].
        jitter: Random offset of each particle, as a fraction of the spacing, in [0, 0.5).
        seed: Seed of the jitter.
        kernel: Smoothing kernel the mass is calibrated for (``"cubic"`` or ``"wendland_c2"``).
        support_ratio: Kernel support radius over spacing, in [1.5, 6] (2: about 30 neighbours, the seed's;
            4: about 268, SPHERIC Test 2's published benchmarks).

    Returns:
        The range of the new particles' indices.
    """
    lo, hi = _vec3("lower", lower), _vec3("upper", upper)
    vel = _vec3("velocity", velocity)
    if not (isinstance(spacing, (int, float)) and math.isfinite(spacing) and spacing > 0.0):
        raise ValueError(f"spacing must be a positive number [m]; got {spacing!r}")
    if not (isinstance(density, (int, float)) and math.isfinite(density) and density > 0.0):
        raise ValueError(f"density must be a positive number [kg/m^3]; got {density!r}")
    if not (0.0 <= jitter < 0.5):
        raise ValueError(f"jitter must be in [0, 0.5) (a fraction of the spacing); got {jitter!r}")
    if not (isinstance(support_ratio, (int, float)) and 1.5 <= support_ratio <= 6.0):
        raise ValueError(f"support_ratio must be in [1.5, 6] (support radius / spacing); got {support_ratio!r}")
    if np.any(hi - lo < spacing):
        raise ValueError(f"upper - lower must be at least one spacing on every axis; got lower={lo}, upper={hi}")
    pos = lattice_points(lo, hi, spacing)
    if jitter > 0.0:
        rng = np.random.default_rng(seed)
        pos = pos + rng.uniform(-jitter, jitter, pos.shape) * spacing
    return add_fluid_particles(builder, pos, spacing, density, vel, kernel=kernel, support_ratio=support_ratio)


def add_fluid_particles(
    builder: newton.ModelBuilder,
    positions,
    spacing: float,
    density: float = 1000.0,
    velocities=(0.0, 0.0, 0.0),
    radii=None,
    kernel: str = "cubic",
    support_ratio: float = 2.0,
) -> range:
    """Add fluid particles at given ``positions`` (N x 3 [m]) as :func:`add_fluid_block` does for a lattice:
    mass from ``spacing``, ``density``, ``kernel`` and ``support_ratio``; radius ``spacing / 2`` unless
    ``radii`` (N or scalar [m]) is given; ``velocities`` is one vector or N x 3 [m/s]. Returns the index range."""
    pos = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    n = len(pos)
    vel = np.broadcast_to(np.asarray(velocities, dtype=np.float64), (n, 3))
    rad = np.broadcast_to(np.asarray(0.5 * spacing if radii is None else radii, dtype=np.float64), (n,))
    SolverSPH.register_custom_attributes(builder)
    start = builder.particle_count
    mass = particle_mass(spacing, density, kernel, support_ratio)
    builder.add_particles(
        pos=[tuple(p) for p in pos],
        vel=[tuple(v) for v in vel],
        mass=[mass] * n,
        radius=[float(r) for r in rad],
        flags=[int(newton.ParticleFlags.ACTIVE)] * n,
        custom_attributes={"sph:rest_density": [float(density)] * n,
                           "sph:support_radius": [support_ratio * spacing] * n,
                           "sph:spacing": [float(spacing)] * n},
    )
    return range(start, start + n)


def spacing_for_count(volume: float, count: int) -> float:
    """Lattice spacing that puts about ``count`` particles into ``volume`` [m^3]."""
    if count < 1:
        raise ValueError(f"particle count must be >= 1; got {count}")
    return (volume / count) ** (1.0 / 3.0)

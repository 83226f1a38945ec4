# SPDX-License-Identifier: Apache-2.0
"""What the USD reader parses a stage into (the schema: docs/usd.md): the attribute namespaces, the error that
names a prim and an attribute, and one description per prim of ours (:class:`FluidSpec`, :class:`EmitterSpec`,
:class:`ClothSpec`) gathered in a :class:`SceneDescription`. Plain data: the reader
(:mod:`~sphere_newton.scene.usd_reader`) fills it, the builders (:mod:`~sphere_newton.scene.usd_emitters`) read it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

SPH_NS = "newton:sph:"
CLOTH_NS = "newton:cloth:"
ROLES = ("fluid", "emitter", "surface")  # "surface": the recorder's water surface, an output a load leaves out
EMITTER_SHAPES = ("circle", "rectangle")
FLUID_GEOMETRY = ("Cube", "Sphere", "Mesh", "Points")

class UsdSchemaError(ValueError):
    """A prim of the stage does not follow the schema (docs/usd.md); names the prim and the attribute."""

    def __init__(self, prim_path: str, attribute: str | None, message: str):
        self.prim_path = str(prim_path)
        self.attribute = attribute
        where = f"{self.prim_path}" + (f".{attribute}" if attribute else "")
        super().__init__(f"{where}: {message}")


# ---------------------------------------------------------------------------------------------- descriptions
@dataclass
class FluidSpec:
    """A fluid volume (``Cube``, ``Sphere``, watertight ``Mesh``: filled at ``spacing``) or a ``Points`` prim
    (particles where its points are)."""

    path: str
    geometry: str
    spacing: float
    rest_density: float
    support_ratio: float
    velocity: np.ndarray
    jitter: float
    seed: int
    local_to_world: np.ndarray  # 4 x 4, row-vector convention (USD's): p_world = [p, 1] @ M
    volume: float  # [m^3] in world space; 0 for Points
    size: float | None = None  # Cube edge length (local)
    radius: float | None = None  # Sphere radius (local)
    mesh_points: np.ndarray | None = None  # Mesh (local) or Points (world) positions
    mesh_triangles: np.ndarray | None = None
    point_velocities: np.ndarray | None = None  # Points: velocities (world)
    point_widths: np.ndarray | None = None  # Points: widths [m]


@dataclass
class EmitterSpec:
    """An emitter prim, parsed and validated; built by the emitter builder (``load_usd(emitter_builder=...)``;
    the default one is :func:`sphere_newton.scene.usd_emitters.build_usd_emitter`).

    The nozzle lies in the prim's local XY plane at its origin; ``velocity`` [m/s] is given in the prim's
    local frame and ``world_velocity`` is it rotated into the world. ``rate`` is a volume flow [m^3/s] (None:
    the nozzle's full flow, a solid jet), so a reduced resolution emits the same water; ``capacity`` is about
    the number of particles emitted at the authored spacing (the builder pre-allocates the exact number of
    whole layers)."""

    path: str
    shape: str
    rate: float
    velocity: np.ndarray
    world_velocity: np.ndarray
    spacing: float
    rest_density: float
    support_ratio: float
    start_time: float
    end_time: float
    capacity: int
    local_to_world: np.ndarray
    radius: float | None = None
    half_extents: np.ndarray | None = None
    max_particles: int | None = None
    """The authored ``newton:sph:max_particles`` (a cap on the particle count at any spacing)."""

    @property
    def origin(self) -> np.ndarray:
        return self.local_to_world[3, :3].copy()

    @property
    def axes(self) -> np.ndarray:
        """Rows: the prim's local X, Y (the nozzle's plane) and Z in the world, unit length."""
        lin = self.local_to_world[:3, :3]
        return lin / np.linalg.norm(lin, axis=1)[:, None]

    @property
    def world_size(self) -> tuple[float, float]:
        """The nozzle in the world [m]: (radius, radius) of a circle or the rectangle's half extents."""
        sx, sy = np.linalg.norm(self.local_to_world[:3, :3], axis=1)[:2]
        if self.shape == "circle":
            return float(self.radius * sx), float(self.radius * sy)
        return float(self.half_extents[0] * sx), float(self.half_extents[1] * sy)

    @property
    def normal_speed(self) -> float:
        """Speed across the nozzle's plane [m/s]."""
        return abs(float(self.world_velocity @ self.axes[2]))

    @property
    def flow(self) -> float:
        """Volume flow [m^3/s]: ``rate``, or the nozzle's area times the normal speed (a solid jet)."""
        if self.rate is not None:
            return self.rate
        a, b = self.world_size
        area = math.pi * a * a if self.shape == "circle" else 4.0 * a * b
        return area * self.normal_speed

    def expected_count(self, spacing: float) -> int:
        """About how many particles the emitter emits at ``spacing``: ``flow (end - start) / spacing^3``,
        capped by ``max_particles``."""
        n = math.inf if not math.isfinite(self.end_time) else self.flow * (self.end_time - self.start_time) / spacing**3
        if self.max_particles is not None:
            n = min(n, self.max_particles)
        return max(1, int(math.ceil(n)))


@dataclass
class ClothSpec:
    """A cloth ``Mesh``: world-space vertices and triangles, material, pins."""

    path: str
    points: np.ndarray
    triangles: np.ndarray
    material: str
    areal_density: float
    pinned: np.ndarray
    velocity: np.ndarray
    particle_radius: float
    config_overrides: dict


@dataclass
class SceneDescription:
    """Everything :func:`read_stage` found: our prims parsed, and what Newton's ``add_usd`` will import."""

    path: str
    stage: Any
    up_axis: str
    frame_rate: float
    time_steps_per_second: float | None
    fluids: list[FluidSpec] = field(default_factory=list)
    emitters: list[EmitterSpec] = field(default_factory=list)
    cloths: list[ClothSpec] = field(default_factory=list)
    sph_settings: dict = field(default_factory=dict)  # SPHConfig fields from the fluid prims
    sph_settings_source: dict = field(default_factory=dict)  # field -> prim path that set it
    ignore_paths: list[str] = field(default_factory=list)  # our prims: add_usd must not import them as shapes
    fluid_ignored: list[str] = field(default_factory=list)  # colliders with newton:sph:particle_collision = 0

    @property
    def spacing(self) -> float | None:
        spacings = [f.spacing for f in self.fluids] + [e.spacing for e in self.emitters]
        return spacings[0] if spacings else None

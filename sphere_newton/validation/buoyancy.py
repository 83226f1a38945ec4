# SPDX-License-Identifier: Apache-2.0
"""Buoyancy (Archimedes): a free box on water, stepped by Newton's ``SolverMuJoCo`` and pushed by the fluid.

A box of height ``H`` and density ``rho_b`` floats with the draft ``d = H rho_b / rho_f`` (its weight equals
the weight of the water it displaces). The box starts with its bottom on the water at rest in a tank, settles,
and its draft is measured as the water level minus the box's bottom, both averaged over the last ``average``
seconds. The level is read by the fluid's volume (:func:`~.water_level.volume_level`: the particles' lattice
volume over the tank's cross-section, the box's submerged volume added), the ruler checked on the hydrostatic
column (:func:`~.water_level.check_rulers`); the pressure profile's zero (:func:`~.water_level.pressure_level`)
and the kernel-sum crossing are reported beside it. A box denser than water (2000 kg/m^3) must sink to the
tank floor: at rest with its bottom less than one particle spacing above it (the last layer of water under it
is held by the two walls, the fluid's resolution). ``benchmarks/buoyancy_sweep.py`` runs :func:`run_box` over
the ``DENSITIES`` x ``SPACINGS`` of issue 17 (docs/validation.md, Buoyancy: the 3% is not met yet).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence

import numpy as np
import warp as wp

import newton

from ..coupling.stepper import SceneStepper
from ..scene.bodies import add_free_box, add_rigid_floor, make_rigid_solver
from ..scene.colliders import add_box_container
from ..scene.fluid import add_fluid_block, add_fluid_particles, lattice_points
from ..sph.body_surface import shape_distance
from ..sph.config import SPHConfig
from ..sph.solver import SolverSPH
from .water_level import kernel_level, pressure_level, volume_level

TANK = 0.2  # tank width and length [m]
TANK_HEIGHT = 0.3  # [m]
DEPTH = 0.1  # water depth at rest, before the box [m]
BOX_HEIGHT = 0.08  # [m]
BOX_HALF_WIDTH = 0.06  # [m]
RHO_WATER = 1000.0  # [kg/m^3]
GRAVITY = 9.81  # [m/s^2]
DRAFT_TOLERANCE = 0.03
DENSITIES = (150.0, 310.0, 470.0, 630.0, 790.0, 950.0)  # the sweep's boxes [kg/m^3]
SPACINGS = (0.02, 0.016, BOX_HEIGHT / 6.0)  # the box 4, 5 and 6 particles tall [m]


def _check(box_density: float, spacing: float, tank: float = TANK, depth: float = DEPTH) -> None:
    if not (isinstance(box_density, (int, float)) and box_density > 0.0):
        raise ValueError(f"box_density must be positive; got {box_density!r}")
    _check_tank(spacing, tank, depth)


def _check_tank(spacing: float, tank: float, depth: float) -> None:
    if not (isinstance(spacing, (int, float)) and 0.0 < spacing <= BOX_HEIGHT / 4.0 + 1e-12):
        raise ValueError(f"spacing must be in (0, {BOX_HEIGHT / 4.0:g}] m (the box at least four particles tall); "
                         f"got {spacing!r}")
    if not (isinstance(tank, (int, float)) and tank >= 2.0 * BOX_HALF_WIDTH + 4.0 * spacing):
        raise ValueError(f"tank must leave at least two spacings between the box ({2.0 * BOX_HALF_WIDTH:g} m wide) "
                         f"and each wall; got {tank!r}")
    if not (isinstance(depth, (int, float)) and depth > BOX_HEIGHT):
        raise ValueError(f"depth must be more than the box's height ({BOX_HEIGHT:g} m); got {depth!r}")


def tank_height(depth: float = DEPTH) -> float:
    """The tank's height: :data:`TANK_HEIGHT`, or two box heights above deeper water [m]."""
    return max(TANK_HEIGHT, depth + 2.0 * BOX_HEIGHT)


def _tank_builder(tank: float, height: float) -> newton.ModelBuilder:
    """A builder with one world begun and the square tank (``tank`` wide, ``height`` tall) in it."""
    builder = newton.ModelBuilder(up_axis=newton.Axis.Z, gravity=(0.0, 0.0, -GRAVITY))
    SolverSPH.register_custom_attributes(builder)
    builder.begin_world()
    add_box_container(builder, (0.0, 0.0, height / 2), (tank / 2, tank / 2, height / 2))
    return builder


def _water(model: newton.Model, method: str) -> SolverSPH:
    """The cases' fluid: ``method``, artificial viscosity 0.1."""
    return SolverSPH(model, SPHConfig(method=method, viscosity_alpha=0.1))


def build_water(spacing: float = 0.02, device=None, method: str = "wcsph", tank: float = TANK,
                depth: float = DEPTH):
    """The buoyancy tank and its water at rest without a box (``depth`` deep, whole layers); returns (model,
    fluid, stepper)."""
    _check_tank(spacing, tank, depth)
    builder = _tank_builder(tank, tank_height(depth))
    add_fluid_block(builder, (-tank / 2, -tank / 2, 0.0), (tank / 2, tank / 2, depth), spacing)
    builder.end_world()
    model = builder.finalize(device=device)
    fluid = _water(model, method)
    return model, fluid, SceneStepper(model, fluid=fluid, frame_dt=1.0 / 60.0, substeps=10)


class UnreachableStart(ValueError):
    """:func:`placed_in_water` cannot put the box ``start`` spacings from its draft in this tank."""


def _check_start(start) -> None:
    if start is not None and not (isinstance(start, (int, float)) and not isinstance(start, bool)
                                  and math.isfinite(start)):
        raise ValueError(f"start must be None (the box's bottom on the water) or a finite offset from Archimedes' "
                         f"position in particle spacings; got {start!r}")


def placed_in_water(box_density: float, spacing: float, start: float, tank: float = TANK,
                    depth: float = DEPTH) -> tuple[np.ndarray, float, float]:
    """The tank's lattice (:func:`~sphere_newton.scene.add_fluid_block`'s) without the particles closer than half a
    spacing to a box placed with its bottom ``start`` spacings above its Archimedes position (negative: below),
    against the level the remaining particles give (:func:`~.water_level.volume_level`). Half a spacing is where a
    wall's first layer sits (0.4 spacings, what :func:`held_body_force` leaves around a held body, pressed a free
    150 kg/m^3 box hard enough to raise the energy 9-59% in the first frame). The lattice takes the
    whole layers that bring that level closest to where a box of this density floating on ``depth`` of water puts
    it (the particles in the box's place are lost, above the level too), so the box starts as far above the floor
    as one released on the surface ends. Returns the particles, the box's bottom [m] and the offset reached
    [spacings]: particles leave in whole layers, so the level moves in steps as the box goes down; the nearest
    bottom on a scan of 0.01 spacings is taken, and one more than 0.1 spacings from ``start`` raises."""
    half = (BOX_HALF_WIDTH, BOX_HALF_WIDTH, BOX_HEIGHT / 2)
    draft = BOX_HEIGHT * box_density / RHO_WATER
    layers = int(math.floor(depth / spacing + 1e-6))
    target = volume_level(layers * spacing * tank * tank + (2.0 * BOX_HALF_WIDTH) ** 2 * draft, tank * tank)
    best = None
    for extra in range(int(math.ceil(BOX_HEIGHT / spacing)) + 2):
        top = (layers + extra) * spacing
        grid = lattice_points((-tank / 2, -tank / 2, 0.0), (tank / 2, tank / 2, top), spacing)

        def offset(bottom: float, grid=grid) -> tuple[float, float, np.ndarray]:
            sdf = shape_distance(grid - np.array([0.0, 0.0, bottom + half[2]]), int(newton.GeoType.BOX), half)[:, 0]
            keep = sdf >= 0.5 * spacing
            level = volume_level(keep.sum() * spacing**3, tank * tank, bottom, (2.0 * BOX_HALF_WIDTH) ** 2,
                                 BOX_HEIGHT)
            return (bottom - (level - draft)) / spacing, level, keep

        bottoms = np.arange(0.5 * spacing, top + spacing, 0.01 * spacing)
        misses = [abs(offset(b)[0] - start) for b in bottoms]
        bottom = float(bottoms[int(np.argmin(misses))])
        reached, level, keep = offset(bottom)
        if abs(reached - start) <= 0.1 and (best is None or abs(level - target) < abs(best[3] - target)):
            best = (grid[keep], bottom, float(reached), level)
    if best is None:
        raise UnreachableStart(f"start = {start!r} spacings cannot be reached in this tank (the box's bottom at least "
                               "half a spacing above the floor)")
    return best[:3]


def build_buoyancy(box_density: float, spacing: float = 0.02, device=None, substeps: int = 10,
                   method: str = "wcsph", tank: float = TANK, depth: float = DEPTH, body_force: str = "surface",
                   start: float | None = None):
    """Tank (``tank`` wide and long), water at rest (``depth`` deep, whole layers), a free box resting on the
    surface (``start=None``) or placed in the water with its bottom ``start`` spacings above its Archimedes
    position (:func:`placed_in_water`: negative, below it; the particles where the box is are left out);
    returns (model, fluid, stepper, body). The fluid runs ``method`` (a method that gives two-way rigid
    coupling its wall reaction: WCSPH, DFSPH, IISPH); the box feels it by ``body_force``
    (:class:`~sphere_newton.coupling.FluidRigidCoupling`)."""
    _check(box_density, spacing, tank, depth)
    _check_start(start)
    builder = _tank_builder(tank, tank_height(depth))
    if start is None:
        add_fluid_block(builder, (-tank / 2, -tank / 2, 0.0), (tank / 2, tank / 2, depth), spacing)
        bottom = _lattice_top(spacing, depth)
    else:
        particles, bottom, _ = placed_in_water(box_density, spacing, start, tank, depth)
        add_fluid_particles(builder, particles, spacing)
    add_rigid_floor(builder)
    body = add_free_box(builder, (0.0, 0.0, bottom + BOX_HEIGHT / 2),
                        (BOX_HALF_WIDTH, BOX_HALF_WIDTH, BOX_HEIGHT / 2), box_density)
    builder.end_world()
    model = builder.finalize(device=device)
    fluid = _water(model, method)
    stepper = SceneStepper(model, fluid=fluid, rigid=make_rigid_solver(model), frame_dt=1.0 / 60.0,
                           substeps=substeps, body_force=body_force)
    return model, fluid, stepper, body


def _lattice_top(spacing: float, depth: float = DEPTH) -> float:
    """The top of the fluid block's lattice (it holds whole layers)."""
    return math.floor(depth / spacing + 1e-6) * spacing


def probes(tank: float = TANK) -> tuple[tuple[float, float], ...]:
    """The four pressure lines, midway between the box's sides and the tank's walls [m]."""
    r = 0.5 * (BOX_HALF_WIDTH + 0.5 * tank)
    return ((r, 0.0), (-r, 0.0), (0.0, r), (0.0, -r))


def fluid_volume(fluid: SolverSPH, spacing: float) -> float:
    """The volume the fluid fills at rest density: its particles times their lattice cell."""
    return fluid.fluid_count * spacing**3


def tilt_degrees(q: Sequence[float]) -> float:
    """Angle [deg] between a body's z axis and the world's, from its quaternion (x, y, z, w)."""
    x, y = float(q[0]), float(q[1])
    return math.degrees(math.acos(min(1.0, max(-1.0, 1.0 - 2.0 * (x * x + y * y)))))


def run_box(box_density: float, spacing: float = 0.02, duration: float = 3.0, average: float = 0.5, device=None,
            progress: Callable[[int, int], None] | None = None, method: str = "wcsph", tank: float = TANK,
            depth: float = DEPTH, body_force: str = "surface", start: float | None = None) -> dict:
    """Put one box on the water (or in it, ``start``), let it settle for ``duration`` seconds and report where it
    floats (the tank, the water's depth, the body force and the start as :func:`build_buoyancy`'s).
    ``reaction_weight`` and ``surface_weight`` are the vertical wall reaction ``R`` and surface force ``S`` of a
    coupled step over the box's weight, averaged like the draft (``S``: NaN with ``body_force="reaction"``): at rest
    the box gets ``R + s (S - R)``, ``s`` from the energy tank (coupling/fluid_rigid.py)."""
    model, fluid, stepper, body = build_buoyancy(box_density, spacing, device, method=method, tank=tank,
                                                 depth=depth, body_force=body_force, start=start)
    frames = int(round(duration / stepper.frame_dt))
    keep = max(1, int(round(average / stepper.frame_dt)))
    volume = fluid_volume(fluid, spacing)
    area, box_area = tank * tank, (2.0 * BOX_HALF_WIDTH) ** 2
    bottoms, levels, tilts, reactions, surfaces = [], [], [], [], []
    coupling = stepper.fluid_rigid
    weight = box_density * box_area * BOX_HEIGHT * GRAVITY
    step_dt = stepper.frame_dt / stepper.substeps
    for frame in range(frames):
        stepper.step()
        if frame >= frames - keep:
            q = stepper.state.body_q.numpy()[body]
            tilt = tilt_degrees(q[3:7])
            bottom = float(q[2]) - 0.5 * BOX_HEIGHT * math.cos(math.radians(tilt))
            bottoms.append(bottom)
            tilts.append(tilt)
            levels.append(volume_level(volume, area, bottom, box_area, BOX_HEIGHT))
            # the last coupled step's vertical reaction R and surface force S (impulses over the step) per weight
            reactions.append(float(coupling.impulse.numpy()[body][2]) / step_dt / weight)
            surfaces.append(float(coupling.surface_impulse.numpy()[body][2]) / step_dt / weight)
        if progress is not None:
            progress(frame + 1, frames)
    state = stepper.state
    top = tank_height(depth)
    p_level, p_slope = pressure_level(fluid, state, probes(tank), top, bottom=2.0 * spacing,
                                      margin=fluid.support_radius)
    q = state.body_q.numpy()[body]
    qd = state.body_qd.numpy()[body]
    bottom, level = float(np.mean(bottoms)), float(np.mean(levels))
    exact = BOX_HEIGHT * box_density / RHO_WATER
    draft = level - bottom
    return {
        "box_density": float(box_density),
        "body_force": body_force,
        "start": "surface" if start is None else float(start),
        "spacing": float(spacing),
        "tank": float(tank),
        "depth": float(depth),
        "box_particles_tall": BOX_HEIGHT / spacing,
        "particles": fluid.fluid_count,
        "draft_exact": exact,
        "draft": draft,
        "draft_error_signed": (draft - exact) / exact,
        "draft_error_rel": abs(draft - exact) / exact,
        "bottom": bottom,
        "level": level,
        "level_pressure": p_level,
        "pressure_slope": p_slope,
        "level_kernel": kernel_level(fluid, state, probes(tank), top),
        "draft_pressure": p_level - bottom,
        "bottom_spread": float(np.ptp(bottoms)),
        "tilt_deg": float(np.mean(tilts)),
        "tilt_deg_max": float(np.max(tilts)),
        "drift": float(np.hypot(q[0], q[1])),
        "speed": float(np.linalg.norm(qd[:3])),
        "particles_lost": fluid.diagnostics()["particles_lost"],
        "reaction_weight": float(np.mean(reactions)),
        "surface_weight": float(np.mean(surfaces)) if body_force == "surface" else float("nan"),
    }


def validate_buoyancy(device=None, spacing: float = 0.02, duration: float = 3.0, density: float | None = None,
                      progress=None, body_force: str = "surface") -> dict:
    """Floating box (``density`` < 1000; default 500 kg/m^3): draft within 3% of Archimedes', upright;
    sinking box (``density`` > 1000; by default also a 2000 kg/m^3 box): at rest on the floor."""
    if density is not None and not (isinstance(density, (int, float)) and density > 0.0
                                    and density != RHO_WATER):
        raise ValueError(f"density must be positive and not the water's {RHO_WATER:g}; got {density!r}")
    _check(500.0 if density is None else density, spacing)
    start = time.perf_counter()
    light = heavy = None
    if density is None or density < RHO_WATER:
        light = run_box(500.0 if density is None else density, spacing, duration, device=device, progress=progress,
                        body_force=body_force)
    if density is None or density > RHO_WATER:
        heavy = run_box(2000.0 if density is None else density, spacing, duration, device=device, progress=progress,
                        body_force=body_force)
    result = {"case": "buoyancy", "method": "wcsph", "body_force": body_force, "spacing": spacing,
              "box_height": BOX_HEIGHT}
    passed = True
    if light is not None:
        result.update({k: light[k] for k in ("box_density", "particles", "draft_exact", "draft", "draft_error_rel",
                                             "draft_error_signed", "level", "level_pressure", "draft_pressure",
                                             "level_kernel", "bottom", "bottom_spread", "tilt_deg", "speed")})
        passed &= light["draft_error_rel"] <= DRAFT_TOLERANCE and light["tilt_deg"] < 5.0
    if heavy is not None:
        on_floor = bool(heavy["bottom"] < spacing and heavy["speed"] < 0.01)
        result.update({"heavy_box_density": heavy["box_density"], "heavy_box_bottom": heavy["bottom"],
                       "heavy_box_speed": heavy["speed"], "heavy_box_on_floor": on_floor})
        passed &= on_floor
    result["particles_lost"] = sum(r["particles_lost"] for r in (light, heavy) if r is not None)
    result["wall_seconds"] = time.perf_counter() - start
    result["passed"] = bool(passed and result["particles_lost"] == 0)
    return result


HELD_SHAPES = ("box", "sphere", "capsule")
"""The shapes :func:`held_body_force` submerges (each about 0.1 m across)."""


def held_body_force(shape: str = "box", spacing: float = 0.02, body_force: str = "surface", method: str = "wcsph",
                    settle: float = 1.5, average: float = 0.5, device=None) -> dict:
    """A body held still under water (its centre 0.09 m up in 0.2 m of water in a 0.2 m tank; the fluid stepped
    alone, the body never moves): the vertical force the fluid gives it (``FluidRigidCoupling`` with
    ``body_force``), averaged over the last ``average`` of ``settle`` seconds, against Archimedes' ``rho g V``,
    which no water-level ruler enters. ``shape``: a 0.12 x 0.08 x 0.06 m box, a sphere of radius 0.05 m or a
    capsule of radius 0.03 m and half height 0.04 m (along z). The water is a lattice without the particles
    closer than 0.4 spacings to the body."""
    from ..coupling.fluid_rigid import FluidRigidCoupling

    if shape not in HELD_SHAPES:
        raise ValueError(f"shape must be one of {HELD_SHAPES}; got {shape!r}")
    if body_force not in FluidRigidCoupling.BODY_FORCES:
        raise ValueError(f"body_force must be one of {FluidRigidCoupling.BODY_FORCES}; got {body_force!r}")
    if not (isinstance(spacing, (int, float)) and 0.0 < spacing <= 0.02):
        raise ValueError(f"spacing must be in (0, 0.02] m; got {spacing!r}")
    if not 0.0 < average <= settle:
        raise ValueError(f"average must be in (0, settle]; got average={average!r}, settle={settle!r}")
    tank, depth, centre = 0.2, 0.2, np.array([0.0, 0.0, 0.09])
    builder = _tank_builder(tank, TANK_HEIGHT)
    n, nz = int(round(tank / spacing)), int(round(depth / spacing))
    xy = (np.arange(n) + 0.5) * tank / n - tank / 2
    z = (np.arange(nz) + 0.5) * depth / nz
    grid = np.stack(np.meshgrid(xy, xy, z, indexing="ij"), axis=-1).reshape(-1, 3) - centre
    body = builder.add_body(xform=wp.transform(wp.vec3(*centre), wp.quat_identity()), mass=1.0,
                            inertia=wp.mat33(np.eye(3) * 1.0e-3), label="held")
    cfg = newton.ModelBuilder.ShapeConfig(density=0.0)
    if shape == "box":
        scale = (0.06, 0.04, 0.03)
        builder.add_shape_box(body, hx=scale[0], hy=scale[1], hz=scale[2], cfg=cfg)
        geo, volume = newton.GeoType.BOX, 8.0 * math.prod(scale)
    elif shape == "sphere":
        scale = (0.05, 0.0, 0.0)
        builder.add_shape_sphere(body, radius=scale[0], cfg=cfg)
        geo, volume = newton.GeoType.SPHERE, 4.0 / 3.0 * math.pi * scale[0] ** 3
    else:
        scale = (0.03, 0.04, 0.0)  # radius, half height (along z)
        builder.add_shape_capsule(body, radius=scale[0], half_height=scale[1], cfg=cfg)
        geo = newton.GeoType.CAPSULE
        volume = 4.0 / 3.0 * math.pi * scale[0] ** 3 + math.pi * scale[0] ** 2 * 2.0 * scale[1]
    sdf = shape_distance(grid, int(geo), scale, device=device)[:, 0]
    add_fluid_particles(builder, grid[sdf >= 0.4 * spacing] + centre, spacing)
    builder.end_world()
    model = builder.finalize(device=device)
    fluid = _water(model, method)
    stepper = SceneStepper(model, fluid=fluid, frame_dt=1.0 / 60.0, substeps=10, energy_bound=None)
    coupling = FluidRigidCoupling(fluid, model, body_force=body_force)
    fluid.substep_hooks.append(coupling)
    frames = int(round(settle / stepper.frame_dt))
    keep = max(1, int(round(average / stepper.frame_dt)))
    start = time.perf_counter()
    forces = []
    for frame in range(frames):
        coupling.begin()
        stepper.step()
        coupling.apply(stepper.state, stepper.frame_dt)  # the body at rest: the surface correction in full
        if frame >= frames - keep:
            forces.append(coupling.applied.numpy()[body][:3] / stepper.frame_dt)
    force = np.mean(forces, axis=0)
    archimedes = RHO_WATER * GRAVITY * volume
    return {"shape": shape, "spacing": float(spacing), "body_force": body_force, "method": method,
            "particles": fluid.fluid_count, "archimedes_N": archimedes, "force_z_N": float(force[2]),
            "error": float(force[2] / archimedes - 1.0), "force_side_N": float(np.hypot(force[0], force[1])),
            "force_z_spread_N": float(np.ptp(np.asarray(forces)[:, 2])), "particles_lost": fluid.particles_lost,
            "wall_seconds": time.perf_counter() - start}


__all__ = ["DENSITIES", "HELD_SHAPES", "SPACINGS", "build_buoyancy", "build_water", "fluid_volume", "held_body_force",
           "placed_in_water", "probes", "run_box", "tank_height", "tilt_degrees", "UnreachableStart",
           "validate_buoyancy"]

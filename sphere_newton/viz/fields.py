# SPDX-License-Identifier: Apache-2.0
"""Per-particle fields the viewers colour the fluid by: speed, density, pressure (NumPy, from Model/State).

Each field comes with its default colour range, chosen from the scene so that the ramp means the same thing
in every scene:

- ``speed`` [m/s]: 0 .. the free-fall speed over the container height (:func:`reference_speed`).
- ``density``: the ratio rho / rho0, 0.9 .. 1.1 (1 = rest density: the middle of the ramp).
- ``pressure`` [Pa]: 0 .. rho0 g H, the hydrostatic pressure at the bottom of a column as high as the
  container (rho0 v_ref^2 / 2 with v_ref the reference speed).
"""

from __future__ import annotations

import numpy as np

from .colors import colormap, reference_speed
from .rerun import fluid_particle_mask

FIELDS = ("speed", "density", "pressure")
UNITS = {"speed": "m/s", "density": "rho/rho0", "pressure": "Pa"}


def field_values(scene, mode: str, mask: np.ndarray | None = None) -> np.ndarray:
    """The field ``mode`` (one of :data:`FIELDS`) of the active fluid particles (``mask``: which particles;
    default :func:`~sphere_newton.viz.rerun.fluid_particle_mask`)."""
    if mode not in FIELDS:
        raise ValueError(f"unknown colour field {mode!r}; available: {', '.join(FIELDS)}")
    model, state = scene.model, scene.state
    if mask is None:
        mask = fluid_particle_mask(model)
    if mode == "speed":
        return np.linalg.norm(state.particle_qd.numpy()[mask], axis=1)
    if mode == "density":
        return state.sph.density.numpy()[mask] / model.sph.rest_density.numpy()[mask]
    return state.sph.pressure.numpy()[mask]


def field_range(scene, mode: str) -> tuple[float, float]:
    """The default colour range of ``mode`` for ``scene`` (see the module docstring)."""
    if mode == "speed":
        return 0.0, reference_speed(scene)
    if mode == "density":
        return 0.9, 1.1
    if mode == "pressure":
        rest = scene.model.sph.rest_density.numpy()
        rho0 = float(rest[rest > 0.0].max()) if np.any(rest > 0.0) else 1000.0
        return 0.0, 0.5 * rho0 * reference_speed(scene) ** 2
    raise ValueError(f"unknown colour field {mode!r}; available: {', '.join(FIELDS)}")


def field_colors(values: np.ndarray, vmin: float, vmax: float, name: str = "viridis") -> np.ndarray:
    """``(N, 3)`` float32 RGB in [0, 1] for the viewers (the :func:`~sphere_newton.viz.colors.colormap` ramp)."""
    return colormap(values, vmin, vmax, name).astype(np.float32) / 255.0


def initial_densities(scene) -> None:
    """Give a scene that has not been stepped its initial densities and pressures (the fluid solver's
    :meth:`~sphere_newton.sph.SolverSPH.compute_density`), so that a recording's frame 0 shows them instead of
    zeros; does nothing once a step has written them."""
    fluid = getattr(scene, "fluid", None)
    sph = getattr(scene.state, "sph", None)
    if fluid is None or sph is None or getattr(sph, "density", None) is None or not hasattr(fluid, "compute_density"):
        return
    mask = fluid_particle_mask(scene.model)
    if mask.any() and not np.any(sph.density.numpy()[mask]):
        fluid.compute_density(scene.state)


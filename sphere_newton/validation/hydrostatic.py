# SPDX-License-Identifier: Apache-2.0
"""Hydrostatic column: a settled column in a closed box against p = rho g (H - z)."""

from __future__ import annotations

import numpy as np

from ..scene.scenes import make_scene
from ..sph.methods import all_methods, get_method
from .timing import StepTimer

# pass thresholds per method (issue #2): density error mean (the method's own), pressure relative L2
THRESHOLDS = {m.name: {"density_error_mean": m.hydrostatic_tolerance} for m in all_methods()}
PRESSURE_L2_MAX = 0.05


def validate_hydrostatic(
    method: str = "wcsph", particles: int = 1024, device: str | None = None, settle_time: float = 2.0,
    average_time: float = 0.5, progress=None, fixed_dt: float | None = None, **config,
) -> dict:
    """Let a column settle for ``settle_time`` seconds, then measure over ``average_time`` more.

    Density errors are |rho - rho0| / rho0 over particles with a full neighbourhood (deeper than one support
    radius below the free surface; wall neighbours included, since walls are part of the kernel support).
    ``pressure_error_l2`` is the relative L2 norm of the SPH pressure field against ``rho g (H - z)``, with
    H the column's rest height (fluid volume / base area): the field is the Shepard interpolant of the
    particle pressures (:meth:`SolverSPH.sample`), evaluated at every fluid particle and averaged over
    ``average_time``. ``pressure_error_l2_particles`` is the same norm of the raw per-particle pressures,
    which also contains the particle-to-particle noise of the pressure solver.

    ``fixed_dt`` runs at that fixed step instead of the adaptive one (:func:`make_scene`). The result also
    has the mean step ``dt_mean`` and ``seconds_per_sim_second``, the wall-clock cost of the steps (first
    frame, with any kernel loading, excluded).
    """
    for key, value in get_method(method).validation_overrides.items():
        config.setdefault(key, value)
    scene = make_scene("hydrostatic", particles=particles, method=method, device=device, fixed_dt=fixed_dt, **config)
    timer = StepTimer(scene)
    stepper = scene.stepper
    rho0 = 1000.0
    g = 9.81
    height = scene.info["height"]
    settle_frames = int(round(settle_time / stepper.frame_dt))
    avg_frames = max(1, int(round(average_time / stepper.frame_dt)))
    p_sum = None
    field_sum = None
    rho_err_means, rho_err_maxs = [], []
    for frame in range(settle_frames + avg_frames):
        timer.step()
        if progress:
            progress(frame + 1, settle_frames + avg_frames)
        if frame < settle_frames:
            continue
        x = scene.state.particle_q.numpy()
        rho = scene.state.sph.density.numpy()
        p = scene.state.sph.pressure.numpy()
        p_sum = p.copy() if p_sum is None else p_sum + p
        field = scene.fluid.sample(scene.state, x)[:, 0]
        field_sum = field if field_sum is None else field_sum + field
        z = x[:, 2]
        interior = z < z.max() - scene.fluid.support_radius
        err = np.abs(rho[interior] / rho0 - 1.0)
        rho_err_means.append(float(err.mean()))
        rho_err_maxs.append(float(err.max()))
    x = scene.state.particle_q.numpy()
    p_exact = rho0 * g * np.clip(height - x[:, 2], 0.0, None)
    norm = np.linalg.norm(p_exact)
    l2 = float(np.linalg.norm(field_sum / avg_frames - p_exact) / norm)
    l2_particles = float(np.linalg.norm(p_sum / avg_frames - p_exact) / norm)
    layer = np.round(x[:, 2] / scene.spacing - 0.5).astype(int)
    profile = [(float(x[layer == k, 2].mean()), float(field_sum[layer == k].mean() / avg_frames),
                float(p_exact[layer == k].mean())) for k in np.unique(layer)]
    diag = scene.fluid.diagnostics()
    result = {
        "case": "hydrostatic",
        "method": method,
        "particles": scene.fluid.fluid_count,
        "spacing": scene.spacing,
        "density_error_mean": float(np.mean(rho_err_means)),
        "density_error_max": float(np.max(rho_err_maxs)),
        "pressure_error_l2": l2,
        "pressure_error_l2_particles": l2_particles,
        "particles_lost": diag["particles_lost"],
        "max_speed": diag["max_speed"],
        "substeps_last_frame": diag["substeps"],
        **timer.summary(),
        "iterations_last_substep": diag["iterations"],
        "profile_z": [r[0] for r in profile],
        "profile_pressure": [r[1] for r in profile],
        "profile_pressure_exact": [r[2] for r in profile],
    }
    limit = THRESHOLDS[method]["density_error_mean"]
    result["passed"] = bool(
        result["density_error_mean"] <= limit and l2 <= PRESSURE_L2_MAX and result["particles_lost"] == 0
    )
    return result

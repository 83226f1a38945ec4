# SPDX-License-Identifier: Apache-2.0
"""Stability study: for each method, raise a fixed time step until the run fails, and say how it failed.

Each run is a validation case at a fixed step (``fixed_dt``) with two extra checks switched on, so every
failure ends in :class:`~sphere_newton.sph.SimulationDivergedError` and never in NaNs:

- ``diverged``: a non-finite value, a density above ``max_density_ratio`` (1.3) x rest, a speed above Mach 1;
- ``density error``: a substep whose mean compression is above :data:`DENSITY_ERROR_BOUND`
  (``SPHConfig.max_density_error``): the pressure solver no longer holds the fluid incompressible;
- ``particles escaping``: a particle left the domain (``SPHConfig.max_particles_lost = 0``).

The step grows by :data:`DT_FACTOR` per run, from the case's start step, and stops at the first failure.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

from ..sph import SimulationDivergedError
from ..sph.config import METHODS
from ..sph.methods import DEFAULT_METHOD
from ..validation import CASES

DT_FACTOR = math.sqrt(2.0)
DENSITY_ERROR_BOUND = 0.03
DT_START = {"dambreak": 1.0e-4, "hydrostatic": 1.0e-4}
MAX_RUNS = 16
PARTICLES = {"dambreak": 2048, "hydrostatic": 1024}
CASE_OPTIONS = {"hydrostatic": {"settle_time": 1.0, "average_time": 0.25}}
ERROR_METRIC = {"dambreak": "surge_front_error_mean", "hydrostatic": "density_error_mean"}
FAILURE_KINDS = {
    "nan": "diverged (NaN/inf)",
    "density": "diverged (density blow-up)",
    "speed": "diverged (speed blow-up)",
    "dt": "diverged (CFL step collapse)",
    "density_error": "density error over the bound",
    "escaped": "particles escaping",
}


def run_fixed_dt(case: str, method: str, dt: float, particles: int | None = None, device: str | None = None) -> dict:
    """One run of ``case`` with ``method`` at the fixed step ``dt``: a record for the study's table."""
    particles = particles or PARTICLES[case]
    record = {"case": case, "method": method, "particles": particles, "dt_requested": dt}
    start = time.perf_counter()
    try:
        result = CASES[case](
            method=method, particles=particles, device=device, fixed_dt=dt, max_density_error=DENSITY_ERROR_BOUND,
            max_particles_lost=0, **CASE_OPTIONS.get(case, {}),
        )
    except SimulationDivergedError as e:
        record.update(stable=False, failure=" and ".join(FAILURE_KINDS.get(k, k) for k in e.kinds) or "diverged",
                      detection=f"SimulationDivergedError at substep {e.step}: {e.cause}", error=None)
    else:
        record.update(stable=True, failure="", detection="", error=result[ERROR_METRIC[case]],
                      dt=result["dt_mean"], iterations_per_substep=result["pressure_iterations_per_substep"],
                      density_error_worst=result["substep_density_error_worst"])
    record["wall_seconds"] = time.perf_counter() - start
    record.setdefault("dt", dt)
    return record


def stability_study(
    cases=("dambreak", "hydrostatic"), methods=METHODS, device: str | None = None,
    particles: dict[str, int] | None = None, progress: Callable[[dict], None] | None = None,
) -> list[dict]:
    """Run the dt ladder for every case and method; returns all runs (the last of each ladder failed, unless
    :data:`MAX_RUNS` stable runs came first)."""
    runs = []
    for case in cases:
        for method in methods:
            dt = DT_START[case]
            for _ in range(MAX_RUNS):
                record = run_fixed_dt(case, method, dt, (particles or {}).get(case), device)
                runs.append(record)
                if progress:
                    progress(record)
                if not record["stable"]:
                    break
                dt *= DT_FACTOR
    return runs


def summarize(runs: list[dict]) -> list[dict]:
    """Per case and method: the largest stable dt, the first failing dt, and how that run failed."""
    rows = {}
    for r in runs:
        key = (r["case"], r["method"])
        row = rows.setdefault(key, {"case": r["case"], "method": r["method"], "particles": r["particles"],
                                    "largest_stable_dt": None, "error_at_largest": None, "failed_dt": None,
                                    "failure": "none within the ladder", "detection": ""})
        if r["stable"]:
            if row["largest_stable_dt"] is None or r["dt"] > row["largest_stable_dt"]:
                row["largest_stable_dt"] = r["dt"]
                row["error_at_largest"] = r["error"]
        elif row["failed_dt"] is None:
            row.update(failed_dt=r["dt"], failure=r["failure"], detection=r["detection"])
    out = list(rows.values())
    for case in {r["case"] for r in out}:
        base = next((r["largest_stable_dt"] for r in out if r["case"] == case and r["method"] == DEFAULT_METHOD), None)
        for r in out:
            if r["case"] == case and base and r["largest_stable_dt"]:
                r["dt_vs_wcsph"] = r["largest_stable_dt"] / base
    return out

# SPDX-License-Identifier: Apache-2.0
"""SPH fluid: :class:`SolverSPH`, its pressure methods (:mod:`~sphere_newton.sph.methods`: WCSPH, PCISPH,
DFSPH, IISPH) and boundary models (:mod:`~sphere_newton.sph.boundary_models`)."""

from .boundary_models import BOUNDARY_MODELS, BoundaryModel
from .methods import PRESSURE_METHODS, get_method

__all__ = ["BOUNDARY_MODELS", "PRESSURE_METHODS", "BoundaryModel", "PressureMethod", "SPHConfig",
           "SimulationDivergedError", "SolverSPH", "get_method"]

_LAZY = {
    "SPHConfig": ".config",
    "SolverSPH": ".solver",
    "SimulationDivergedError": ".diagnostics",
    "PressureMethod": ".methods.base",
}


def __getattr__(name: str):
    # Warp and Newton load on first use: the CLI reads the registries' choices without them
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    import importlib  # noqa: PLC0415

    return getattr(importlib.import_module(module, __name__), name)

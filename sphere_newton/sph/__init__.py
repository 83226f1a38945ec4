# SPDX-License-Identifier: Apache-2.0
"""SPH fluid: :class:`SolverSPH`, its pressure methods (:mod:`~sphere_newton.sph.methods`: WCSPH, PCISPH,
DFSPH, IISPH) and boundary models (:mod:`~sphere_newton.sph.boundary_models`)."""

from .boundary_models import BOUNDARY_MODELS, BoundaryModel
from .config import SPHConfig
from .diagnostics import SimulationDivergedError
from .methods import PRESSURE_METHODS, get_method
from .methods.base import PressureMethod
from .solver import SolverSPH

__all__ = ["BOUNDARY_MODELS", "PRESSURE_METHODS", "BoundaryModel", "PressureMethod", "SPHConfig",
           "SimulationDivergedError", "SolverSPH", "get_method"]

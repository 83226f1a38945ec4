# SPDX-License-Identifier: Apache-2.0
"""SPH fluid: :class:`SolverSPH` with WCSPH and PCISPH pressure solvers."""

from .config import SPHConfig
from .diagnostics import SimulationDivergedError
from .solver import SolverSPH

__all__ = ["SPHConfig", "SimulationDivergedError", "SolverSPH"]

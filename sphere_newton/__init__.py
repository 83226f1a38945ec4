# SPDX-License-Identifier: Apache-2.0
"""sphere-newton: real-time SPH fluid for NVIDIA Newton (on Warp)."""

from .sph import SimulationDivergedError, SolverSPH, SPHConfig

__version__ = "0.1.0"
__all__ = ["SPHConfig", "SimulationDivergedError", "SolverSPH", "__version__"]

# SPDX-License-Identifier: Apache-2.0
"""SPH fluid: :class:`SolverSPH` with WCSPH and PCISPH pressure solvers."""

from .config import SPHConfig

__all__ = ["SPHConfig", "SimulationDivergedError", "SolverSPH"]


def __getattr__(name: str):
    # Warp and Newton load on first use: the CLI reads the config's choices without them
    if name == "SolverSPH":
        from .solver import SolverSPH  # noqa: PLC0415

        return SolverSPH
    if name == "SimulationDivergedError":
        from .diagnostics import SimulationDivergedError  # noqa: PLC0415

        return SimulationDivergedError
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

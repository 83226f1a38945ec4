# SPDX-License-Identifier: Apache-2.0
"""sphere-newton: real-time SPH fluid for NVIDIA Newton (on Warp)."""

from __future__ import annotations

__version__ = "0.1.0"
__all__ = ["SPHConfig", "SimulationDivergedError", "SolverSPH", "__version__"]


def __getattr__(name: str):
    # Warp and Newton load on first use, so that ``sphere-newton --help`` answers at once
    if name in ("SPHConfig", "SimulationDivergedError", "SolverSPH"):
        from . import sph  # noqa: PLC0415

        return getattr(sph, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

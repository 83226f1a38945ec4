# SPDX-License-Identifier: Apache-2.0
"""The solvers sphere-newton adds to Newton (also advertised under the ``newton.solvers`` entry point)."""

from .sph import SolverSPH

__all__ = ["SolverSPH"]

# SPDX-License-Identifier: Apache-2.0
"""Validation cases, run by ``sphere-newton validate CASE``: each returns a dict of metrics and ``passed``."""

from .dambreak import validate_dambreak
from .hydrostatic import validate_hydrostatic

CASES = {"hydrostatic": validate_hydrostatic, "dambreak": validate_dambreak}

__all__ = ["CASES", "validate_dambreak", "validate_hydrostatic"]

# SPDX-License-Identifier: Apache-2.0
"""Validation cases, run by ``sphere-newton validate CASE``: each returns a dict of metrics and ``passed``.

``CASES`` are the fluid cases (they take a method, a resolution and a fixed step); ``CLOTH_CASES`` the cloth
ones (hanging chain, catenary, drapes), which take only a device.
"""

from functools import partial

from .catenary import validate_catenary
from .chain import validate_chain
from .dambreak import validate_dambreak
from .drape import validate_drape
from .hydrostatic import validate_hydrostatic

CASES = {"hydrostatic": validate_hydrostatic, "dambreak": validate_dambreak}
CLOTH_CASES = {
    "chain": validate_chain,
    "catenary": validate_catenary,
    "drape_sphere": partial(validate_drape, "sphere"),
    "drape_box": partial(validate_drape, "box"),
}

__all__ = ["CASES", "CLOTH_CASES", "validate_catenary", "validate_chain", "validate_dambreak", "validate_drape",
           "validate_hydrostatic"]

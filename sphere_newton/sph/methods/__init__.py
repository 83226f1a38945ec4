# SPDX-License-Identifier: Apache-2.0
"""Pressure methods: one module each, one line each in :data:`PRESSURE_METHODS`.

A method is a :class:`~sphere_newton.sph.methods.base.PressureMethod` subclass exported as ``METHOD`` by
its module. It owns its per-particle arrays, its options (fields ``<name>_<option>`` of
:class:`~sphere_newton.sph.SPHConfig`), its part of the substep, its carried state (warm starts, which
save/restore and cell reordering handle), and says what it can couple to. Everything else that lists
methods (the config's choices, the USD reader, the CLI, validation, reports and plots) reads this registry.
"""

from __future__ import annotations

import importlib

PRESSURE_METHODS: dict[str, str] = {
    "wcsph": "wcsph",
    "pcisph": "pcisph",
    "dfsph": "dfsph",
    "iisph": "iisph",
}
"""``SPHConfig.method`` name -> module of :mod:`sphere_newton.sph.methods` that defines ``METHOD``."""

DEFAULT_METHOD = "wcsph"

METHOD_NAMES: tuple[str, ...] = tuple(PRESSURE_METHODS)


def get_method(name: str):
    """The :class:`~sphere_newton.sph.methods.base.PressureMethod` subclass registered as ``name``."""
    module = PRESSURE_METHODS.get(name)
    if module is None:
        raise ValueError(f"SPHConfig.method must be one of {', '.join(PRESSURE_METHODS)}; got {name!r}")
    return importlib.import_module(f"{__name__}.{module}").METHOD


def all_methods() -> list:
    """Every registered method class, in registry order."""
    return [get_method(name) for name in PRESSURE_METHODS]

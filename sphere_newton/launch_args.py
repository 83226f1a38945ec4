# SPDX-License-Identifier: Apache-2.0
"""Launch-argument structs kept for the arrays and values they were made for.

Filling a Warp struct on the host costs about 4 us a field, so a solver that launches one kernel with a struct
of 30-40 fields every substep (the cloth's CPU substep, the fluid-cloth resolve) builds it once per distinct
set of inputs and reuses it.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any


def _same(a: Any, b: Any) -> bool:
    """Arrays (and other objects) by identity, plain numbers and flags by value."""
    if a is b:
        return True
    return isinstance(a, (bool, int, float)) and type(a) is type(b) and a == b


class StructCache:
    """The last ``size`` structs made by :meth:`get`, each under its key (a tuple of arrays and numbers)."""

    def __init__(self, size: int = 8):
        self.size = size
        self._entries: list[tuple[tuple, Any]] = []

    def get(self, key: tuple, build: Callable[[], Any]) -> Any:
        """The struct made for ``key``, or ``build()``'s, kept in place of the oldest."""
        for k, struct in self._entries:
            if len(k) == len(key) and all(_same(p, q) for p, q in zip(k, key, strict=True)):
                return struct
        struct = build()
        self._entries = [*self._entries[-(self.size - 1):], (key, struct)]
        return struct

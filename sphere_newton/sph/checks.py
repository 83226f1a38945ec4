# SPDX-License-Identifier: Apache-2.0
"""Validation helpers for configuration fields: errors that name the field."""

from __future__ import annotations

import math


def check_choice(name: str, value: str, allowed) -> None:
    allowed = tuple(allowed)
    if value not in allowed:
        raise ValueError(f"SPHConfig.{name} must be one of {', '.join(allowed)}; got {value!r}")


def check_range(name: str, value, lo: float | None, hi: float | None, lo_open=False, hi_open=False) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ValueError(f"SPHConfig.{name} must be a finite number; got {value!r}")
    bad_lo = lo is not None and (value <= lo if lo_open else value < lo)
    bad_hi = hi is not None and (value >= hi if hi_open else value > hi)
    if bad_lo or bad_hi:
        left = "(" if lo_open else "["
        right = ")" if hi_open else "]"
        rng = f"{left}{'-inf' if lo is None else lo}, {'inf' if hi is None else hi}{right}"
        raise ValueError(f"SPHConfig.{name} must be in {rng}; got {value!r}")


def check_int(name: str, value, lo: int | None = None, hi: int | None = None) -> None:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ValueError(f"SPHConfig.{name} must be an integer; got {value!r}")
    check_range(name, value, lo, hi)


def check_bool(name: str, value) -> None:
    if not isinstance(value, bool):
        raise ValueError(f"SPHConfig.{name} must be True or False; got {value!r}")

# SPDX-License-Identifier: Apache-2.0
"""Martin & Moyce dam break at CI resolution: surge front, particle conservation, methods agree."""

import numpy as np
import pytest

from sphere_newton.validation import validate_dambreak

_RESULTS = {}


def _result(method):
    if method not in _RESULTS:
        _RESULTS[method] = validate_dambreak(method=method, particles=2000)
    return _RESULTS[method]


@pytest.mark.parametrize("method", ["wcsph", "pcisph", "dfsph", "iisph"])
def test_dambreak_surge_front(method):
    r = _result(method)
    assert r["surge_front_error_mean"] <= 0.05, r["surge_front_error_mean"]  # 4.0% at 2048 (validation.md)
    assert r["particles_lost"] == 0
    z = np.asarray(r["Z_series"])
    assert np.all(np.diff(z) >= -1e-6)  # the front only advances
    assert r["passed"]


def test_dfsph_front_matches_wcsph():
    assert abs(_result("dfsph")["surge_front_error_mean"] - _result("wcsph")["surge_front_error_mean"]) <= 0.01

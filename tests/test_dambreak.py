# SPDX-License-Identifier: Apache-2.0
"""Martin & Moyce dam break at CI resolution: surge front, residual column, particle conservation, methods
agree."""

import numpy as np
import pytest

from sphere_newton.validation import validate_dambreak
from sphere_newton.validation.dambreak import COLUMN_ERROR_MAX, ERROR_MAX

_RESULTS = {}


def _result(method):
    if method not in _RESULTS:
        _RESULTS[method] = validate_dambreak(method=method, particles=2000)
    return _RESULTS[method]


@pytest.mark.parametrize("method", ["wcsph", "pcisph", "dfsph", "iisph"])
def test_dambreak_surge_front(method):
    r = _result(method)
    # no-slip, mirroring walls: 9.7% at 2048 (WCSPH), 8.8-10.2% from 512 to 4608 (validation.md)
    assert r["surge_front_error_mean"] <= ERROR_MAX, r["surge_front_error_mean"]
    assert r["particles_lost"] == 0
    z = np.asarray(r["Z_series"])
    assert np.all(np.diff(z) >= -1e-6)  # the front only advances
    assert r["passed"]
    # once the column has collapsed the front runs at the measured speed (1.34 a per unit T from T = 2 to 3)
    T, z_exp, z_sim = (np.asarray(r[k]) for k in ("T", "Z_experiment", "Z_simulated"))
    late = T >= 1.95
    slope_exp = np.polyfit(T[late], z_exp[late], 1)[0]
    slope_sim = np.polyfit(T[late], z_sim[late], 1)[0]
    assert abs(slope_sim - slope_exp) <= 0.1 * slope_exp, (slope_sim, slope_exp)


@pytest.mark.parametrize("method", ["wcsph", "pcisph", "dfsph", "iisph"])
def test_dambreak_column_height(method):
    """The residual column at the back wall, Martin & Moyce's second measurement: it falls on time (within 3%
    at every station to tau = 1.3: the experiment's release is not late) and drains close to the measured
    rate (4.1-4.6% mean at 2048 particles; the earlier wall-viscosity fit, whose front is within 4%, 8.9%)."""
    r = _result(method)
    assert r["column_height_error_mean"] <= COLUMN_ERROR_MAX, r["column_height_error_mean"]
    tau, h_exp, h_sim = (np.asarray(r[k]) for k in ("tau", "H_experiment", "H_simulated"))
    early = tau <= 1.3
    assert early.sum() >= 4
    assert np.all(np.abs(h_sim[early] - h_exp[early]) <= 0.03 * h_exp[early]), (h_sim, h_exp)
    h = np.asarray(r["H_series"])
    assert h[0] == 1.0 and np.all(np.diff(h) <= 0.01)  # the column only drains


def test_dfsph_front_matches_wcsph():
    assert abs(_result("dfsph")["surge_front_error_mean"] - _result("wcsph")["surge_front_error_mean"]) <= 0.01

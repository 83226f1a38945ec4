# SPDX-License-Identifier: Apache-2.0
"""Martin & Moyce dam break at CI resolution: surge front, particle conservation."""

import numpy as np

from sphere_newton.validation import validate_dambreak


def test_dambreak_surge_front_wcsph():
    r = validate_dambreak(method="wcsph", particles=2000)
    assert r["surge_front_error_mean"] <= 0.10, r["surge_front_error_mean"]
    assert r["particles_lost"] == 0
    # the front only advances
    z = np.asarray(r["Z_series"])
    assert np.all(np.diff(z) >= -1e-6)
    assert r["passed"]


def test_dambreak_surge_front_pcisph():
    r = validate_dambreak(method="pcisph", particles=2000)
    assert r["surge_front_error_mean"] <= 0.10, r["surge_front_error_mean"]
    assert r["particles_lost"] == 0
    assert r["passed"]

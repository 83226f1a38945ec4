# SPDX-License-Identifier: Apache-2.0
"""A settled column in a closed box: density and pressure against rho g (H - z)."""

from sphere_newton.validation import validate_hydrostatic


def test_hydrostatic_wcsph():
    r = validate_hydrostatic(method="wcsph", particles=1024)
    assert r["density_error_mean"] <= 0.01, r
    assert r["pressure_error_l2"] <= 0.05, r
    assert r["particles_lost"] == 0
    assert r["passed"]


def test_hydrostatic_pcisph():
    r = validate_hydrostatic(method="pcisph", particles=1024, settle_time=1.0, average_time=0.25)
    assert r["density_error_mean"] <= 0.001, r
    assert r["pressure_error_l2"] <= 0.05, r
    assert r["particles_lost"] == 0
    assert r["passed"]


def test_hydrostatic_pcisph_small_column_with_mirroring_walls():
    """A 5 x 5 x 10 column, every particle but the central row beside a mirroring wall: PCISPH with the mirror
    unweighted (or without the mirror's share in delta) diverged here at substeps 530-623 (docs/solver.md 4b)."""
    r = validate_hydrostatic(method="pcisph", particles=250)
    assert r["density_error_mean"] <= 0.001, r
    assert r["pressure_error_l2"] <= 0.05, r
    assert r["particles_lost"] == 0
    assert r["passed"]

# SPDX-License-Identifier: Apache-2.0
"""Accuracy targets: the cheapest measured configuration that meets the error asked for."""

import csv

import pytest

from sphere_newton.scene.front import FRONT_CSV, cheapest_configuration, load_front
from sphere_newton.scene import make_scene

ROWS = [
    # method, particles, error, seconds per simulated second
    ("wcsph", 1024, 0.12, 40.0),
    ("dfsph", 1024, 0.11, 25.0),
    ("wcsph", 4096, 0.09, 400.0),
    ("dfsph", 4096, 0.095, 150.0),
]


@pytest.fixture
def front(tmp_path):
    path = tmp_path / "accuracy.csv"
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["card", "device_kind", "case", "method", "particles", "error", "seconds_per_sim_second"])
        for method, n, err, cost in ROWS:
            w.writerow(["CPU", "cpu", "dambreak", method, n, err, cost])
        w.writerow(["CPU", "cpu", "dambreak", "pcisph", 8192, "", ""])  # a diverged run has no result
    return path


def test_loose_target_is_cheaper_than_tight(front):
    loose = cheapest_configuration("dambreak", 0.115, path=front)
    tight = cheapest_configuration("dambreak", 0.092, path=front)
    assert (loose.method, loose.particles) == ("dfsph", 1024)
    assert (tight.method, tight.particles) == ("wcsph", 4096)
    assert loose.seconds_per_sim_second < tight.seconds_per_sim_second
    assert tight.expected_error <= 0.092


def test_unreachable_or_bad_target_is_a_clear_error(front):
    with pytest.raises(ValueError, match="best measured is 0.09"):
        cheapest_configuration("dambreak", 0.01, path=front)
    with pytest.raises(ValueError, match="positive"):
        cheapest_configuration("dambreak", -1.0, path=front)
    with pytest.raises(ValueError, match="case"):
        cheapest_configuration("cube", 0.1, path=front)


def test_shipped_front_selects_by_target():
    rows = [r for r in load_front(FRONT_CSV) if r["case"] == "dambreak" and r["device_kind"] == "cpu"]
    errors = sorted(r["error"] for r in rows)
    loose = cheapest_configuration("dambreak", errors[-1])
    tight = cheapest_configuration("dambreak", errors[0])
    assert loose.seconds_per_sim_second <= tight.seconds_per_sim_second
    assert tight.expected_error == errors[0]


def test_scene_from_accuracy_target():
    rows = [r for r in load_front(FRONT_CSV) if r["case"] == "hydrostatic" and r["device_kind"] == "cpu"]
    loose_target = max(r["error"] for r in rows)
    scene = make_scene("hydrostatic", accuracy=loose_target, device="cpu")
    choice = scene.info["choice"]
    assert scene.fluid.config.method == choice.method
    assert choice.expected_error <= loose_target
    with pytest.raises(ValueError, match="either accuracy"):
        make_scene("hydrostatic", accuracy=0.01, method="wcsph", device="cpu")

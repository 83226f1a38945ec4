# SPDX-License-Identifier: Apache-2.0
"""Bad input raises clear errors naming the field."""

import pytest

from sphere_newton import SPHConfig
from sphere_newton.scene import add_fluid_block, make_scene

import newton


@pytest.mark.parametrize(
    "field, value",
    [
        ("method", "sph"),
        ("kernel", "gauss"),
        ("viscosity", "laminar"),
        ("boundary", "sticky"),
        ("cfl", 0.0),
        ("cfl", 1.5),
        ("viscosity_alpha", -0.1),
        ("restitution", 2.0),
        ("dt_min", -1.0),
        ("pcisph_max_iterations", 0),
        ("pcisph_tolerance", 0.5),
        ("max_density_ratio", 0.9),
        ("support_radius", 0.0),
        ("speed_of_sound", float("nan")),
        ("check_interval", 1.5),
        ("dfsph_tolerance", 0.5),
        ("dfsph_max_iterations", 0),
        ("dfsph_divergence_tolerance", 0.0),
        ("dfsph_warm_start", 1),
        ("iteration_target", -1),
        ("max_density_error", 0.0),
        ("max_particles_lost", -1),
    ],
)
def test_bad_config_names_field(field, value):
    with pytest.raises(ValueError, match=field):
        SPHConfig(**{field: value})


def test_domain_must_be_ordered():
    with pytest.raises(ValueError, match="domain_lower"):
        SPHConfig(domain_lower=(0, 0, 0), domain_upper=(1, -1, 1))


def test_unknown_override_and_scene():
    with pytest.raises(ValueError, match="no field"):
        SPHConfig().replace(speed=3.0)
    with pytest.raises(ValueError, match="unknown scene"):
        make_scene("waterpark")


@pytest.mark.parametrize("kwargs, field", [({"spacing": 0.0}, "spacing"), ({"density": -1.0}, "density"),
                                           ({"jitter": 0.7}, "jitter")])
def test_bad_fluid_block(kwargs, field):
    args = {"spacing": 0.1, "density": 1000.0}
    args.update(kwargs)
    with pytest.raises(ValueError, match=field):
        add_fluid_block(newton.ModelBuilder(), (0, 0, 0), (1, 1, 1), **args)

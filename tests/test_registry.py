# SPDX-License-Identifier: Apache-2.0
"""The pressure-method and boundary-model registries: everything that lists methods reads them, nothing
compares a method's name, and each method's options are validated config fields."""

import re
from dataclasses import fields
from pathlib import Path

import pytest

from sphere_newton import SPHConfig
from sphere_newton.sph import BOUNDARY_MODELS, PRESSURE_METHODS, get_method
from sphere_newton.sph.config import BOUNDARY_MODES, METHODS
from sphere_newton.sph.methods import all_methods
from sphere_newton.sph.methods.base import PressureMethod

ROOT = Path(__file__).resolve().parent.parent
NAMES = "|".join(PRESSURE_METHODS)
COMPARISON = re.compile(rf"""(==|!=|\bin\b)\s*[\(\[{{]?\s*["']({NAMES})["']|["']({NAMES})["']\s*(==|!=|\bin\b)""")


def test_every_registered_method_is_a_pressure_method_with_its_options_in_the_config():
    assert METHODS == tuple(PRESSURE_METHODS)
    config_fields = {f.name for f in fields(SPHConfig)}
    for name in PRESSURE_METHODS:
        method = get_method(name)
        assert issubclass(method, PressureMethod) and method.name == name
        for f in fields(method.Options):
            assert f"{name}_{f.name}" in config_fields
        options = SPHConfig(method=name).method_options
        assert isinstance(options, method.Options)


def test_unknown_method_and_boundary_name_the_field():
    with pytest.raises(ValueError, match="SPHConfig.method"):
        get_method("sph")
    with pytest.raises(ValueError, match="SPHConfig.boundary"):
        SPHConfig(boundary="sticky")
    assert BOUNDARY_MODES == tuple(BOUNDARY_MODELS)


def test_method_options_are_validated_naming_the_flat_field():
    with pytest.raises(ValueError, match="iisph_relaxation"):
        SPHConfig(method="iisph", iisph_relaxation=1.5)
    with pytest.raises(ValueError, match="iisph_max_iterations"):
        SPHConfig(iisph_max_iterations=0)
    assert SPHConfig().replace(iisph_tolerance=1e-4).iisph_tolerance == 1e-4


def test_no_method_name_is_compared_outside_the_registry():
    """Methods are told apart by their traits (PressureMethod's class attributes), never by name."""
    offenders = []
    for folder in ("sphere_newton", "envs", "benchmarks"):
        for path in (ROOT / folder).rglob("*.py"):
            if "methods" in path.relative_to(ROOT).parts:
                continue
            for k, line in enumerate(path.read_text().splitlines(), 1):
                if COMPARISON.search(line):
                    offenders.append(f"{path.relative_to(ROOT)}:{k}: {line.strip()}")
    assert not offenders, "\n".join(offenders)


def test_traits_describe_every_method():
    explicit = [m.name for m in all_methods() if m.explicit]
    assert explicit == ["wcsph"]
    assert {m.name for m in all_methods() if m.two_way_rigid} == {"wcsph", "dfsph", "iisph"}
    assert len({m.style for m in all_methods()}) == len(PRESSURE_METHODS)  # each its own look in the plots

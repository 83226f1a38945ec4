# SPDX-License-Identifier: Apache-2.0
"""What a built scene hands its users: :class:`Scene` (the model, its solvers in a stepper, what the viewers and
validators need), the :class:`Container` list the viewers draw, and :class:`SceneSpec`, an entry of the named
scene registry (:data:`sphere_newton.scene.scenes.SCENES`)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import newton

from ..coupling.stepper import SceneStepper
from ..sph.solver import SolverSPH


@dataclass
class Container:
    """What the viewers draw of a container: ``kind`` is ``"box"`` (half extents) or ``"sphere"`` (radius)."""

    kind: str
    center: tuple[float, float, float]
    size: tuple[float, float, float] | float


@dataclass
class Scene:
    """A ready scene: the model, its solvers in a stepper, and what the viewers and validators need."""

    name: str
    model: newton.Model
    fluid: SolverSPH | None
    stepper: SceneStepper
    spacing: float
    containers: list[Container] = field(default_factory=list)
    info: dict = field(default_factory=dict)
    cloth: Any = None
    """The cloth solver (:class:`~sphere_newton.cloth.SolverClothXPBD`), if the scene has cloth."""
    rigid: Any = None
    """The rigid-body solver (``newton.solvers.SolverMuJoCo``), if the scene has rigid bodies."""

    @property
    def state(self) -> newton.State:
        return self.stepper.state

    @property
    def frame_dt(self) -> float:
        return self.stepper.frame_dt


@dataclass
class SceneSpec:
    """A named scene: ``build(particles, config, device, worlds, capture) -> Scene`` and its defaults."""

    name: str
    description: str
    build: Callable[..., Scene]
    default_particles: int
    default_method: str = "wcsph"

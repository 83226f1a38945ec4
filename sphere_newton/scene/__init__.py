# SPDX-License-Identifier: Apache-2.0
"""Builders and named scenes."""

from .colliders import add_box_container, add_box_obstacle, add_sphere_container
from .fluid import add_fluid_block, particle_mass
from .scenes import SCENES, Container, Scene, make_scene

__all__ = ["SCENES", "Container", "Scene", "add_box_container", "add_box_obstacle", "add_fluid_block",
           "add_sphere_container", "make_scene", "particle_mass"]

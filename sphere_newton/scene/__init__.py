# SPDX-License-Identifier: Apache-2.0
"""Builders, named scenes, and USD scenes (:func:`load_usd`; the schema is in docs/usd.md).

The modules import one way: the builders (``fluid``, ``colliders``, ``bodies``, ``emitter``) and the USD schema
(``usd_schema``) at the bottom; ``usd_emitters`` builds emitter prims with ``emitter``; ``usd_reader`` builds a
:class:`Scene` (``base``) from a stage with all of them; ``coupled`` names scenes loaded from USD; ``scenes``
holds the registry of named scenes (``SCENES``, ``make_scene``) and picks configurations from ``front``."""

from .base import Container, Scene, SceneSpec
from .bodies import add_free_box, add_rigid_floor, make_rigid_solver
from .colliders import add_box_container, add_box_obstacle, add_mesh_collider, add_sphere_container, bunny_mesh
from .emitter import Emitter, add_emitter
from .fluid import add_fluid_block, add_fluid_particles, particle_mass
from .scenes import SCENES, make_scene
from .usd_check import check_usd
from .usd_emitters import build_usd_emitter
from .usd_reader import ASSET_DIR, load_usd, open_stage, read_stage
from .usd_schema import ClothSpec, EmitterSpec, FluidSpec, SceneDescription, UsdSchemaError

__all__ = ["ASSET_DIR", "SCENES", "ClothSpec", "Container", "Emitter", "EmitterSpec", "FluidSpec", "Scene",
           "SceneDescription", "SceneSpec", "UsdSchemaError", "add_box_container", "add_box_obstacle", "add_emitter",
           "add_fluid_block", "add_fluid_particles", "add_free_box", "add_mesh_collider", "add_rigid_floor",
           "add_sphere_container", "build_usd_emitter", "bunny_mesh", "check_usd", "load_usd", "make_rigid_solver",
           "make_scene", "open_stage", "particle_mass", "read_stage"]

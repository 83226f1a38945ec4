# SPDX-License-Identifier: Apache-2.0
"""XPBD cloth: :class:`SolverClothXPBD`, its :class:`ClothConfig` and material presets, and an .obj loader."""

from .assets import add_cloth_obj, read_obj
from .config import MATERIALS, ClothConfig, ClothMaterial
from .solver import SolverClothXPBD

__all__ = ["MATERIALS", "ClothConfig", "ClothMaterial", "SolverClothXPBD", "add_cloth_obj", "read_obj"]

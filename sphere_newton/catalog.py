# SPDX-License-Identifier: Apache-2.0
"""What ``sphere-newton scenes`` lists, readable without Warp or Newton (the command answers at once).

The scenes themselves are registered in :data:`sphere_newton.scene.scenes.SCENES`; tests/test_cli_ux.py checks
that this table says the same (names, default particle counts, descriptions)."""

from __future__ import annotations

from pathlib import Path

ASSET_DIR = Path(__file__).resolve().parent / "assets"

SCENE_CATALOG: dict[str, tuple[int, str]] = {
    "bunny": (20_000, "seed Bunny: a bunny collider (Newton's bunny.usd) wearing a cloth cloak pinned at the "
                      "shoulders, under a waterfall (assets/bunny.usda)"),
    "cube": (125_000, "seed Cube: a 0.5 m cube of water falls into a 1 m cubic container (assets/cube.usda)"),
    "dambreak": (2_000, "Martin & Moyce 1952 dam break: a column a x 2a collapses (quasi-2D slab)"),
    "float": (20_000, "boxes of density 250, 500 and 2000 kg/m^3 dropped into a water tank (assets/float.usda; "
                      "two-way, the boxes stepped by Newton's SolverMuJoCo)"),
    "hydrostatic": (1_024, "a water column at rest in a closed box (validation)"),
    "sphere": (125_000, "seed Sphere: a 0.5 m cube of water falls inside a 1 m spherical container "
                        "(assets/sphere.usda)"),
    "spheric2": (80_000, "SPHERIC Test 2: 3D dam break onto a box obstacle (Kleefsman et al. 2005), support 4 x "
                         "spacing as in the published GPU benchmarks"),
    "waterfall": (20_000, "a sheet of water pours off a ledge over a rock into a tank (assets/waterfall.usda; an "
                          "emitter switches on pre-allocated particles)"),
}
"""Scene name -> (default particles per world, description)."""

# SPDX-License-Identifier: Apache-2.0
"""Coupled scenes: Waterfall (emitter, obstacle), Bunny (mesh collider wearing a cloth cloak under a waterfall)
and Float (boxes of several densities dropped into a tank, stepped by Newton's SolverMuJoCo).

All three are loaded from their USD assets (``sphere_newton/assets/waterfall.usda``, ``bunny.usda``,
``float.usda``, written by ``scripts/make_seed_scenes.py``); ``particles`` rescales them (for an emitter scene
the number of particles emitted in the emission time). They are entries of the named registry
(:data:`COUPLED_SCENES`, added to :data:`~.scenes.SCENES`)."""

from __future__ import annotations

from importlib import resources

from .base import Scene, SceneSpec
from .usd_reader import ASSET_DIR, load_usd

FLOAT_BOX_DENSITIES = (250.0, 500.0, 2000.0)  # [kg/m^3], bodies 0, 1, 2 of float.usda


def cloak_asset() -> str:
    """Path of the cloak mesh (``sphere_newton/cloth/assets/cloak.obj``; ``bunny.usda`` holds it placed)."""
    return str(resources.files("sphere_newton.cloth") / "assets" / "cloak.obj")


def _from_asset(name, particles, config, device, worlds, capture) -> Scene:
    scene = load_usd(ASSET_DIR / f"{name}.usda", particles=particles, config=config, device=device, worlds=worlds,
                     capture=capture, name=name)
    if scene.stepper.emitters:
        scene.info["emitted_max"] = sum(e.count for e in scene.stepper.emitters)
    return scene


def build_waterfall(particles, config, device, worlds, capture) -> Scene:
    return _from_asset("waterfall", particles, config, device, worlds, capture)


def build_bunny(particles, config, device, worlds, capture) -> Scene:
    scene = _from_asset("bunny", particles, config, device, worlds, capture)
    (spec,) = scene.info["usd"].cloths
    scene.info["cloak_top"] = float(spec.points[spec.pinned, 2].max())
    return scene


def build_float(particles, config, device, worlds, capture) -> Scene:
    scene = _from_asset("float", particles, config, device, worlds, capture)
    scene.info["box_densities"] = list(FLOAT_BOX_DENSITIES)
    return scene


COUPLED_SCENES = (
    SceneSpec("waterfall", "a sheet of water pours off a ledge over a rock into a tank (assets/waterfall.usda; an "
              "emitter switches on pre-allocated particles)", build_waterfall, 20_000),
    SceneSpec("bunny", "seed Bunny: a bunny collider (Newton's bunny.usd) wearing a cloth cloak pinned at the "
              "shoulders, under a waterfall (assets/bunny.usda)", build_bunny, 20_000, default_method="dfsph"),
    SceneSpec("float", "boxes of density 250, 500 and 2000 kg/m^3 dropped into a water tank (assets/float.usda; "
              "two-way, the boxes stepped by Newton's SolverMuJoCo)", build_float, 20_000),
)
"""The coupled scenes, registered in :data:`sphere_newton.scene.scenes.SCENES`."""

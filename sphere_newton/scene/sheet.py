# SPDX-License-Identifier: Apache-2.0
"""A hand-authored coupled scene: a block of water falls onto a cloth pinned at its four corners.

Written with Newton's builder alone (no USD asset), it is the third scene of the coupled-cost ratio
(``benchmarks/bench_coupled_cost.py``, docs/performance.md) and the scene that showed an inextensible cloth
gaining energy when its lock-step substep shortened (``tests/test_energy.py``, docs/coupling.md)."""

from __future__ import annotations

import warp as wp

import newton

from ..cloth import ClothConfig, SolverClothXPBD
from ..coupling import SceneStepper
from ..sph import SolverSPH, SPHConfig
from .colliders import add_box_container
from .fluid import add_fluid_block


def build_sheet(particles: int, device, capture: bool = False, coupled: bool = True,
                fixed_cloth_substep: bool | int = 24, contact_approach_only: bool = True):
    """A DFSPH block of water (about ``particles``, 0.12 m a side) falls 5 cm onto a 12 x 12 cloth (0.24 m,
    inextensible, 8 sweeps, one substep a piece) pinned at its four corners, in a 0.3 m box tank.

    ``coupled=False`` leaves the cloth out of the stepper (the fluid-only run of the same model). The two
    energy options default to the ones that hold the sheet's energy (``SceneStepper``'s arguments of the same
    names): without them it gained 25% at 2000 particles. Returns (model, fluid, stepper)."""
    side = 0.12
    spacing = side / max(2, round(particles ** (1.0 / 3.0)))
    b = newton.ModelBuilder(up_axis=newton.Axis.Z)
    SolverSPH.register_custom_attributes(b)
    add_box_container(b, (0.0, 0.0, 0.2), (0.15, 0.15, 0.2))
    add_fluid_block(b, (-0.5 * side, -0.5 * side, 0.2), (0.5 * side, 0.5 * side, 0.2 + side), spacing)
    cells = 12
    cell = 0.24 / cells
    first = b.particle_count
    b.add_cloth_grid(pos=wp.vec3(-0.12, -0.12, 0.15), rot=wp.quat_identity(), vel=wp.vec3(0.0), dim_x=cells,
                     dim_y=cells, cell_x=cell, cell_y=cell, mass=2.0e-3, particle_radius=0.004)
    for i in (first, first + cells, first + cells * (cells + 1), first + (cells + 1) ** 2 - 1):
        b.particle_mass[i] = 0.0  # pinned corners
    model = b.finalize(device=device)
    fluid = SolverSPH(model, SPHConfig(method="dfsph"))
    cloth = SolverClothXPBD(model, ClothConfig(substeps=1, iterations=8)) if coupled else None
    stepper = SceneStepper(model, fluid=fluid, frame_dt=1.0 / 60.0, capture=capture, cloth=cloth,
                           fixed_cloth_substep=fixed_cloth_substep, contact_approach_only=contact_approach_only)
    return model, fluid, stepper

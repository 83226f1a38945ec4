# SPDX-License-Identifier: Apache-2.0
"""Momentum of the fluid, a cloth and a free body over 12 frames without external force (the scene of
``tests/test_coupling.py::test_momentum_exchange_is_equal_and_opposite``): its drift as a share of what the body
and the cloth exchanged, for each method and body force (docs/coupling.md, Fluid-rigid).

    python benchmarks/momentum_exchange.py
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from test_coupling import _free_flying_model, _momentum  # noqa: E402

from sphere_newton.cloth import ClothConfig, SolverClothXPBD  # noqa: E402
from sphere_newton.coupling.stepper import SceneStepper  # noqa: E402
from sphere_newton.scene.bodies import make_rigid_solver  # noqa: E402
from sphere_newton.sph import SolverSPH, SPHConfig  # noqa: E402
from sphere_newton.sph.methods import all_methods  # noqa: E402


def main() -> int:
    for method in [m.name for m in all_methods() if m.two_way_rigid]:  # the methods two-way coupling takes
        for body_force in ("reaction", "surface"):
            model, body, fluid_ids, cloth_ids = _free_flying_model()
            fluid = SolverSPH(model, SPHConfig(method=method, speed_of_sound=20.0, viscosity_alpha=0.05))
            cloth = SolverClothXPBD(model, ClothConfig(damping=0.0, substeps=1, iterations=4))
            stepper = SceneStepper(model, fluid=fluid, frame_dt=1.0 / 60.0, cloth=cloth,
                                   rigid=make_rigid_solver(model), body_force=body_force)
            mass = float(model.body_mass.numpy()[body])

            def totals():
                s = stepper.state
                return (_momentum(model, s, fluid_ids), _momentum(model, s, cloth_ids),
                        mass * s.body_qd.numpy()[body][:3])

            f0, c0, b0 = totals()
            for _ in range(12):
                stepper.step()
            f1, c1, b1 = totals()
            exchanged = np.linalg.norm(b1 - b0) + np.linalg.norm(c1 - c0)
            drift = np.linalg.norm((f1 + c1 + b1) - (f0 + c0 + b0))
            print(f"{method:6} {body_force:8} exchanged {exchanged:.4f} N s, drift {drift:.5f} N s = "
                  f"{100 * drift / exchanged:.2f}%", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

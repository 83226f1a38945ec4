# SPDX-License-Identifier: Apache-2.0
"""The dam break's surge front against the depth of its quasi-2D slab (docs/validation.md, "The slab's depth").

The slab's two sides are free-slip, so its depth in particle layers should not change the front. Each run
prints the mean front error against Martin & Moyce and the relative difference to it at every station:

    python benchmarks/dambreak_slab_depth.py --per-a 12 --layers 4 16 --method dfsph
    python benchmarks/dambreak_slab_depth.py --per-a 16 --layers 2 8 --walls free --boundary pressure
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import sphere_newton.scene.scenes as scenes  # noqa: E402
from sphere_newton.validation.dambreak import validate_dambreak  # noqa: E402

NO_SLIP = {"default": None, "free": (False, False, False), "all": (True, True, True),
           "ends-free": (False, False, True)}
"""The tank's no-slip faces (x: the end walls, y: the slab's sides, z: the floor) for ``--walls``."""


def set_no_slip(walls: str) -> None:
    """Build the dam break's tank with the no-slip faces ``NO_SLIP[walls]`` (``"default"``: the scene's own)."""
    if NO_SLIP[walls] is None:
        return
    add = scenes.add_box_container

    def add_box_container(b, center, size, wall_viscosity=None, no_slip=None, **kw):
        return add(b, center, size, wall_viscosity=wall_viscosity, no_slip=NO_SLIP[walls], **kw)
    scenes.add_box_container = add_box_container


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--per-a", type=int, default=12, help="particles across the column's width a")
    ap.add_argument("--layers", type=int, nargs="+", default=[4, 16], help="slab depths in particle layers")
    ap.add_argument("--method", default="dfsph")
    ap.add_argument("--boundary", default="noslip", help="SPHConfig.boundary")
    ap.add_argument("--walls", choices=sorted(NO_SLIP), default="default",
                    help="no-slip faces: the scene's (floor and end walls), none, all six, or the floor only")
    ap.add_argument("--device", default="cpu")
    args = ap.parse_args()
    set_no_slip(args.walls)
    print("| layers | particles | error | relative difference to the experiment at each station |")
    print("| --- | --- | --- | --- |")
    for layers in args.layers:
        scenes.DAMBREAK_LAYERS = layers
        r = validate_dambreak(method=args.method, particles=2 * layers * args.per_a**2, device=args.device,
                              boundary=args.boundary)
        rel = " ".join(f"{(s - e) / e:+.3f}" for e, s in zip(r["Z_experiment"], r["Z_simulated"]))
        print(f"| {layers} | {r['particles']} | {100 * r['surge_front_error_mean']:.2f}% | {rel} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

# SPDX-License-Identifier: Apache-2.0
"""The density pass alone, ``"cells"`` against ``"tiles"`` (issue 18): the solver's own pass on one scene state.

Each variant's scene is stepped ``--warmup`` frames, then its density pass (``compute_density``, or the
tiled launch) is timed over ``--calls`` calls on the same neighbour build, and the build (with the task list for
``tiles``) likewise; ``--repeats`` rounds, the variants alternating; ``--block-dims`` times ``tiles`` at each
block width (lanes per block; the CPU honours them only with ``--cpu-blocks``). ``--check`` first steps the
512-particle dam break 4 frames with each variant on the device and prints how far ``tiles`` and ``hashgrid``
are from ``cells`` (bit-identical on the CPU; not yet run on a GPU). The whole-step figures come from
``sphere-newton bench performance --variants cells tiles``.

    python benchmarks/bench_tiles.py --device cpu --particles 8000
    python benchmarks/bench_tiles.py --device cuda:0 --particles 125000 --check --block-dims 16 32 64
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import warp as wp

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sphere_newton.scene import make_scene  # noqa: E402
from sphere_newton.sph.particles import ParticleView  # noqa: E402


def time_pass(scene, calls: int) -> tuple[float, float]:
    """(density pass, neighbour build + task list) in ms per call, on the scene's current state."""
    f = scene.fluid
    view = f._state_view(scene.state)
    body_q = scene.state.body_q if scene.state.body_q is not None else f._no_bodies
    tag = f.neighbors.build(f.params, view.x, view.flags, view.rest_density, view.world)
    view = ParticleView(view.x, view.v, view.density, view.pressure, view.mass, view.flags, view.world,
                        view.rest_density, carried=view.carried, tag=tag)
    f._density_pass(view, body_q)
    wp.synchronize_device(f.model.device)
    t0 = time.perf_counter()
    for _ in range(calls):
        f._density_pass(view, body_q)
    wp.synchronize_device(f.model.device)
    density = (time.perf_counter() - t0) / calls
    t0 = time.perf_counter()
    for _ in range(calls):
        f.neighbors.build(f.params, view.x, view.flags, view.rest_density, view.world)
        if f.cell_tasks is not None:
            f.cell_tasks.build()
    wp.synchronize_device(f.model.device)
    build = (time.perf_counter() - t0) / calls
    return 1e3 * density, 1e3 * build


def check(device, methods=("wcsph", "dfsph")) -> None:
    """Print how far ``tiles`` and ``hashgrid`` land from ``cells`` after 4 dam-break frames on ``device``."""
    for method in methods:
        runs = {}
        for variant in ("cells", "tiles", "hashgrid"):
            scene = make_scene("dambreak", particles=512, method=method, device=device, neighbor_search=variant)
            for _ in range(4):
                scene.stepper.step()
            runs[variant] = scene.state.particle_q.numpy(), scene.state.sph.density.numpy()
        x0, rho0 = runs["cells"]
        for variant in ("tiles", "hashgrid"):
            x, rho = runs[variant]
            same = np.array_equal(x, x0) and np.array_equal(rho, rho0)
            print(f"check {method} {variant} vs cells: bit-identical {same}, "
                  f"max |dx| {np.abs(x - x0).max():.3g} m, max rel drho {(np.abs(rho - rho0) / rho0).max():.3g}",
                  flush=True)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--device", default=None)
    p.add_argument("--scene", default="cube")
    p.add_argument("--method", default="wcsph")
    p.add_argument("--particles", type=int, default=8000)
    p.add_argument("--warmup", type=int, default=2, help="frames stepped first")
    p.add_argument("--calls", type=int, default=20)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--block-dims", type=int, nargs="+", default=[32], help="lanes per block for tiles")
    p.add_argument("--cpu-blocks", action="store_true", help="wp.config.enable_cpu_blocks (CPU lanes as asked)")
    p.add_argument("--check", action="store_true", help="first compare the variants on a small dam break")
    args = p.parse_args()
    wp.config.quiet = True
    wp.config.enable_cpu_blocks = args.cpu_blocks
    if args.check:
        check(args.device)
    scenes = {}
    for variant in ["cells", *(f"tiles/{b}" for b in args.block_dims)]:
        scene = make_scene(args.scene, particles=args.particles, method=args.method, device=args.device,
                           neighbor_search=variant.split("/")[0])
        if scene.fluid.cell_tasks is not None:
            scene.fluid.cell_tasks.block_dim = int(variant.split("/")[1])
        for _ in range(args.warmup):
            scene.stepper.step()
        scenes[variant] = scene
    for rep in range(args.repeats):
        for variant, scene in scenes.items():
            density, build = time_pass(scene, args.calls)
            tasks = " + tasks" if scene.fluid.cell_tasks is not None else ""
            print(f"{rep} {variant}: density pass {density:.2f} ms, build{tasks} {build:.2f} ms "
                  f"({scene.fluid.fluid_count} particles, {args.scene}, {args.device or 'default'})", flush=True)


if __name__ == "__main__":
    main()

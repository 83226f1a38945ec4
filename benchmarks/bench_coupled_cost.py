# SPDX-License-Identifier: Apache-2.0
"""The coupled-cost ratio: a coupled scene's frame time against the same scene without its cloth and bodies,
at equal particle count (the fluid, its emitters and colliders unchanged), host-stepped and captured.

    python benchmarks/bench_coupled_cost.py --device cpu --scenes waterfall bunny sheet --particles 600 \\
        --frames 20 --warmup 3 --out /tmp/coupled_cost.json

``sheet`` is a hand-authored coupled scene (a water block falling onto a cloth pinned at its corners in a
box tank, :func:`sphere_newton.scene.sheet.build_sheet`); a scene given as a USD path is loaded with
:func:`~sphere_newton.scene.load_usd` at ``--particles`` (``benchmarks/scenes/tank_cloth_crate.usda``: a
hand-authored USD stage with fluid, cloth, a rigid crate and a mesh collider). For each scene and each of
``coupled`` / ``fluid only`` it prints frames/s, fluid substeps per frame and lock-step pieces per frame; the
ratio is fluid-only frames/s over coupled frames/s.
The two runs of a pair step their frames in turn (each frame timed on its own), so the load of a shared machine
falls on both alike.
``--breakdown`` times the parts of host-stepped coupled frames instead (ms per frame).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import warp as wp

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sphere_newton.coupling import SceneStepper  # noqa: E402
from sphere_newton.scene import load_usd, make_scene  # noqa: E402
from sphere_newton.scene.sheet import build_sheet  # noqa: E402
from sphere_newton.sph import SolverSPH  # noqa: E402


def make_run(name: str, particles: int, device, capture: bool, coupled: bool):
    """(fluid, stepper) of a named scene as shipped (``coupled``) or with a fluid-only stepper on its model."""
    if name == "sheet":
        _, fluid, stepper = build_sheet(particles, device, capture, coupled)
        return fluid, stepper
    if name.endswith((".usda", ".usdc", ".usd")):
        scene = load_usd(name, particles=particles, device=device, capture=capture)
    else:
        scene = make_scene(name, particles=particles, device=device, capture=capture)
    if coupled:
        return scene.fluid, scene.stepper
    # the same model (cloth particles stay, unstepped, and are no fluid; bodies stay where they are, as
    # colliders), a fresh fluid solver without hooks
    fluid = SolverSPH(scene.model, scene.fluid.config)
    old = scene.stepper
    return fluid, SceneStepper(scene.model, fluid=fluid, frame_dt=old.frame_dt, capture=capture,
                               substeps=old.substeps, emitters=old.emitters)


def measure_pair(name: str, particles: int, device, capture: bool, frames: int, warmup: int) -> dict:
    """The coupled run and the fluid-only run side by side, their frames interleaved (coupled, fluid only,
    coupled, ...), each frame timed on its own: a machine shared with other jobs slows both alike."""
    runs = {coupled: make_run(name, particles, device, capture, coupled) for coupled in (True, False)}
    for fluid, stepper in runs.values():
        for _ in range(warmup):
            stepper.step()
    wp.synchronize_device(device)
    start = {c: fluid.diagnostics()["substeps_total"] for c, (fluid, _) in runs.items()}
    wall = dict.fromkeys(runs, 0.0)
    pieces = dict.fromkeys(runs, 0)
    for _ in range(frames):
        for coupled, (_, stepper) in runs.items():
            t0 = time.perf_counter()
            stepper.step()  # synchronises the device at its end
            wall[coupled] += time.perf_counter() - t0
            if stepper.lockstep is not None:
                pieces[coupled] += stepper.lockstep.pieces
    rows = {}
    for coupled, (fluid, stepper) in runs.items():
        rows[coupled] = {
            "scene": name, "coupled": coupled, "captured": capture, "fluid_particles": fluid.fluid_count,
            "cloth_vertices": stepper.cloth.cloth_count if stepper.cloth is not None else 0,
            "bodies": stepper.model.body_count if stepper.rigid is not None else 0, "frames": frames,
            "frames_per_second": frames / wall[coupled],
            "substeps_per_frame": (fluid.diagnostics()["substeps_total"] - start[coupled]) / frames,
            "pieces_per_frame": pieces[coupled] / frames}
    return rows


def breakdown(name: str, particles: int, device, frames: int, warmup: int) -> dict:
    """Host-stepped coupled frames, each part timed on its own (device synchronised around it) [ms/frame]:
    the fluid step (with the contact resolve inside it), that resolve, the cloth step, the resolve after it."""
    fluid, stepper = make_run(name, particles, device, False, True)
    for _ in range(warmup):
        stepper.step()
    times: dict[str, float] = {}

    def timed(key, fn):
        def wrapper(*a, **k):
            wp.synchronize_device(device)
            t0 = time.perf_counter()
            fn(*a, **k)
            wp.synchronize_device(device)
            times[key] = times.get(key, 0.0) + time.perf_counter() - t0
        return wrapper

    fc = stepper.fluid_cloth
    fc.after_advance = timed("contact resolve in the fluid substep", fc.after_advance)
    fc.after_cloth = timed("contact resolve after the cloth step", fc.after_cloth)
    fluid.step = timed("fluid step (resolve included)", fluid.step)
    stepper.cloth.step = timed("cloth step", stepper.cloth.step)
    t0 = time.perf_counter()
    for _ in range(frames):
        stepper.step()
    times["frame"] = time.perf_counter() - t0
    return {k: 1000.0 * v / frames for k, v in times.items()}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--device", default="cpu")
    p.add_argument("--scenes", nargs="+", default=["waterfall", "bunny", "sheet"])
    p.add_argument("--particles", type=int, default=600)
    p.add_argument("--frames", type=int, default=20)
    p.add_argument("--warmup", type=int, default=3)
    p.add_argument("--capture", choices=["yes", "no", "both"], default="yes")
    p.add_argument("--breakdown", action="store_true", help="time the parts of host-stepped coupled frames instead")
    p.add_argument("--out", default=None)
    args = p.parse_args(argv)
    wp.config.quiet = True
    if args.breakdown:
        for name in args.scenes:
            for key, ms in breakdown(name, args.particles, args.device, args.frames, args.warmup).items():
                print(f"{Path(name).stem:10s} {key:40s} {ms:8.1f} ms/frame", flush=True)
        return 0
    captures = {"yes": [True], "no": [False], "both": [False, True]}[args.capture]
    rows = []
    for name in args.scenes:
        for capture in captures:
            pair = measure_pair(name, args.particles, args.device, capture, args.frames, args.warmup)
            for coupled in (True, False):
                r = pair[coupled]
                rows.append(r)
                print(f"{Path(name).stem:10s} {'coupled' if coupled else 'fluid only':10s} captured={capture!s:5s} "
                      f"{r['fluid_particles']:6d} fluid  {r['frames_per_second']:7.3f} frames/s  "
                      f"{r['substeps_per_frame']:5.1f} substeps/frame  {r['pieces_per_frame']:5.1f} pieces/frame",
                      flush=True)
            ratio = pair[False]["frames_per_second"] / pair[True]["frames_per_second"]
            pair[True]["cost_ratio"] = ratio
            print(f"{Path(name).stem:10s} coupled cost ratio (fluid-only frames/s / coupled frames/s): {ratio:.2f}",
                  flush=True)
    if args.out:
        Path(args.out).write_text(json.dumps(rows, indent=1, default=lambda v: v.item()
                                             if isinstance(v, np.generic) else str(v)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

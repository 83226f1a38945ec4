# SPDX-License-Identifier: Apache-2.0
"""GPU throughput: the seed's scenes, the neighbour-search variants, a scaling curve, time per kernel, memory
per particle, and the memory-bandwidth floor (roofline) of a substep.

A *step* is one solver substep (one CFL time step), as in the seed's figures; ``particle_steps_per_second``
is fluid particles x steps per second (the peers count their boundary particles too: see docs/performance.md).
"""

from __future__ import annotations

import time
from collections import defaultdict

import numpy as np
import warp as wp

from ..scene.scenes import make_scene
from ..sph.methods import get_method
from .accuracy import card_name

SEED_STEPS_PER_SECOND = {"cube": 691.0}  # SPHere (LuisaCompute), 125k particles, WCSPH, RX 7900 GRE
PEAK_BANDWIDTH = {"H100": 3.35e12, "H200": 4.8e12}  # HBM bytes/s (SXM parts)
# bytes per fluid particle each kernel must move at least once (its own inputs and outputs, neighbours' data
# from cache): positions 12, velocities 12, scalars 4, flags/world 4 each
KERNEL_BYTES = {
    "compute_density": 12 + 4 + 4 + 4 + 4 + 4 + 4 + 12 + 12 + 4,
    "wcsph_forces": 12 + 12 + 4 + 4 + 4 + 4 + 4 + 4 + 12 + 12 + 12,
    "nonpressure_forces": 12 + 12 + 4 + 4 + 4 + 4 + 4 + 12,
    "advance_position": 4 + 4 + 12 + 12 + 12 + 4 + 12 + 12,
    "hash_grid": 12 + 4 + 4 * 4,  # points and groups in, cell keys and sorted ids (radix sort, ~2 passes)
}


def neighbours_mean(scene) -> float:
    """Mean fluid neighbours within the support radius, over a sample of particles."""
    x = scene.state.particle_q.numpy()
    h = scene.fluid.support_radius
    sample = x[:: max(1, len(x) // 2000)]
    try:  # a k-d tree: seconds at 8M particles, where the brute-force loop below takes minutes
        from scipy.spatial import cKDTree  # noqa: PLC0415

        counts = cKDTree(x).query_ball_point(sample, h, return_length=True, workers=-1)
        return float(np.mean(counts) - 1.0)
    except Exception:  # noqa: BLE001 - no SciPy (or an old one): brute force on a smaller sample
        sample = sample[:: max(1, len(sample) * len(x) // 50_000_000)]
        return float(np.mean([int((np.linalg.norm(x - p, axis=1) < h).sum()) - 1 for p in sample]))


def memory_per_particle(scene) -> float:
    """Device bytes the fluid solver and the particle state hold, per particle (arrays reachable from the
    solver, its neighbour search, pressure solver and reorder copies, the state and the model's particle
    arrays; a HashGrid's own storage estimated from its reserve)."""
    seen, total = set(), 0

    def add(obj, depth=0):
        nonlocal total
        if isinstance(obj, wp.array):
            if obj.ptr is not None and obj.ptr not in seen:
                seen.add(obj.ptr)
                total += obj.capacity
            return
        if depth > 2 or obj is None or isinstance(obj, (int, float, str, bool)):
            return
        for v in getattr(obj, "__dict__", {}).values():
            add(v, depth + 1)

    fluid = scene.fluid
    add(fluid)
    add(scene.state)
    model = scene.model
    for name in ("particle_q", "particle_qd", "particle_mass", "particle_flags", "particle_world", "particle_radius"):
        add(getattr(model, name, None))
    n = max(model.particle_count, 1)
    if fluid.neighbors.grid is not None:  # Warp's HashGrid keeps its storage outside Python: cell starts/ends,
        total += 8 * fluid.neighbors.dim**3 + 16 * n  # keys and ids
    return total / n


def bench_scene(scene_name: str, method: str, particles: int, device: str | None, variant: str = "hashgrid",
                capture: bool = True, frames: int = 30, warmup: int = 5, frame_dt: float | None = None,
                **config) -> dict:
    """Steps/s of a scene (frames after ``warmup`` frames, which include kernel compilation and capture).
    ``frame_dt`` shortens the frames (large scenes: fewer substeps per captured graph, same substeps)."""
    scene = make_scene(scene_name, particles=particles, method=method, device=device, capture=capture,
                       neighbor_search=variant, **config)
    if frame_dt is not None:
        scene.stepper.frame_dt = float(frame_dt)
    fluid = scene.fluid
    for _ in range(warmup):
        scene.stepper.step()
    wp.synchronize_device(device)
    s0 = fluid.diagnostics()["substeps_total"]
    t0 = time.perf_counter()
    for _ in range(frames):
        scene.stepper.step()
    wp.synchronize_device(device)
    wall = time.perf_counter() - t0
    d = fluid.diagnostics()
    substeps = d["substeps_total"] - s0
    sps = substeps / wall
    n = fluid.fluid_count
    return {
        "card": card_name(device), "scene": scene_name, "method": method,
        "variant": variant + ("+graph" if capture else ""), "captured": bool(capture), "particles": n,
        "neighbours_mean": neighbours_mean(scene), "frames": frames, "substeps": substeps,
        "substeps_per_frame": substeps / frames, "frames_per_second": frames / wall, "wall_seconds": wall,
        "steps_per_second": sps, "particle_steps_per_second": sps * n,
        "bytes_per_particle": memory_per_particle(scene), "particles_lost": d["particles_lost"],
        "_scene": scene,
    }


def kernel_profile(scene, frames: int = 3) -> list[dict]:
    """Time per kernel (CUDA only; uncaptured frames under Warp's activity timing), ms per substep."""
    if not wp.get_device(scene.model.device).is_cuda:
        return []
    fluid = scene.fluid
    graph, scene.stepper.graph = scene.stepper.graph, None
    capture, scene.stepper.capture = scene.stepper.capture, False
    fixed, fluid.fixed_substeps = fluid.fixed_substeps, None
    s0 = fluid.diagnostics()["substeps_total"]
    wp.timing_begin(cuda_filter=wp.TIMING_ALL)
    for _ in range(frames):
        scene.stepper.step()
    results = wp.timing_end()
    substeps = max(fluid.diagnostics()["substeps_total"] - s0, 1)
    scene.stepper.graph, scene.stepper.capture, fluid.fixed_substeps = graph, capture, fixed
    per = defaultdict(lambda: [0.0, 0])
    for r in results:
        per[r.name][0] += r.elapsed
        per[r.name][1] += 1
    rows = [{"kernel": k, "ms_per_substep": v[0] / substeps, "launches_per_substep": v[1] / substeps}
            for k, v in per.items()]
    return sorted(rows, key=lambda r: -r["ms_per_substep"])


def roofline(card: str, particles: int, method: str) -> dict:
    """The memory-bandwidth floor of one substep: the bytes each particle's kernels must move (KERNEL_BYTES),
    over the card's peak bandwidth."""
    kernels = ["hash_grid", "compute_density", "advance_position"]
    kernels += ["wcsph_forces" if get_method(method).explicit else "nonpressure_forces"]
    bytes_per_step = particles * sum(KERNEL_BYTES[k] for k in kernels)
    peak = next((bw for name, bw in PEAK_BANDWIDTH.items() if name in card), None)
    floor = bytes_per_step / peak if peak else None
    return {"bytes_per_substep": bytes_per_step, "peak_bandwidth": peak, "floor_seconds_per_substep": floor,
            "floor_steps_per_second": 1.0 / floor if floor else None}


def run_performance(scenes=("cube",), methods=("wcsph",), variants=("hashgrid", "sorted", "cells", "tiles"),
                    particles=(125_000,), device: str | None = None, frames: int = 30, profile: bool = False,
                    command: str = "", progress=None, warmup: int = 5, frame_dt: float | None = None) -> list[dict]:
    """Every scene x method x variant x particle count, graph-captured (every shipped scene can be; a stepper
    that refuses capture runs uncaptured and its record says so: ``captured`` False, ``capture_refused``); one
    record each (see the module doc)."""
    records = []
    for scene_name in scenes:
        for n in particles:
            for method in methods:
                for variant in variants:
                    try:
                        try:
                            r = bench_scene(scene_name, method, n, device, variant, True, frames, warmup, frame_dt)
                        except ValueError as e:
                            if "capture" not in str(e):
                                raise
                            r = bench_scene(scene_name, method, n, device, variant, False, frames, warmup, frame_dt)
                            r["capture_refused"] = str(e)
                    except Exception as e:  # noqa: BLE001 - a failing configuration is reported, the rest go on
                        r = {"card": card_name(device), "scene": scene_name, "method": method, "variant": variant,
                             "particles": n, "failure": f"{type(e).__name__}: {e}"}
                    scene = r.pop("_scene", None)
                    r["command"] = command
                    if scene is not None:
                        r["roofline"] = roofline(r["card"], r["particles"], method)
                        if profile:
                            r["kernels"] = kernel_profile(scene)
                    records.append(r)
                    if progress:
                        progress(r)
                    del scene
    return records

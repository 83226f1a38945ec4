# SPDX-License-Identifier: Apache-2.0
"""Scaling over the devices of one host: env-steps/s and particle-steps/s against the number of devices.

Two measurements for each device count k in ``--counts`` (default 1, 2, 4, 8, those not above the devices
given):

- **envs**: one :class:`~sphere_envs.multi.MultiDeviceVectorEnv` of ``--worlds-per-device`` x k worlds over the
  first k devices (one Newton model per device, one thread per device), random actions, ``--warmup`` untimed
  then ``--steps`` timed steps; env-steps/s = worlds x steps / wall s.
- **scene**: the Cube scene (``make_scene("cube", particles=N, device=d)``) once per device, N =
  ``--particles`` per device, stepped concurrently (one thread per device, each ``--frames`` frames after
  ``--warmup-frames``); particle-steps/s = sum over devices of fluid particles x substeps / wall s.

Speed-up and efficiency are against k = 1 of the same run. The table names the devices; it is printed and
written to ``docs/scaling_<cpu|gpu>.csv`` and plotted (all such CSVs) in ``docs/scaling.png``.

Devices that do not exist are dropped with a message (so ``--devices cuda:0 cuda:1 cuda:2 cuda:3`` on a
two-GPU host measures 1 and 2). A device may repeat: ``--devices cpu cpu`` gives two models on the one CPU,
which share its cores, so no speed-up is to be expected there (it shows the code path works).

    python benchmarks/bench_multigpu.py --devices cpu cpu --worlds-per-device 2 --particles 1000 --steps 5
    python benchmarks/bench_multigpu.py --devices cuda:0 cuda:1 cuda:2 cuda:3 cuda:4 cuda:5 cuda:6 cuda:7
"""

from __future__ import annotations

import argparse
import csv
import sys
import threading
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_envs import device_name, timed_rollout  # noqa: E402  (the one-device benchmark's pieces)

DOCS = Path(__file__).resolve().parents[1] / "docs"


def device_label(device) -> str:
    """``bench_envs.device_name`` with the device's alias (``cuda:1 NVIDIA H100 ...``, ``CPU ...``)."""
    import warp as wp

    d = wp.get_device(device)
    return f"{d.alias} {device_name(device)}" if d.is_cuda else f"CPU {device_name(device)}"


def available(devices: list[str]) -> list[str]:
    """The devices that exist (in order), with a message for each that does not."""
    import warp as wp

    out = []
    for d in devices:
        try:
            out.append(str(wp.get_device(d)))
        except Exception as e:  # noqa: BLE001 - a missing cuda:k raises RuntimeError/ValueError
            print(f"device {d!r} not present here ({type(e).__name__}: {e}); measuring without it", flush=True)
    cuda = wp.get_cuda_device_count()
    print(f"{len(out)} of {len(devices)} requested devices present ({cuda} CUDA device(s) on this host)", flush=True)
    return out


def concurrently(fns) -> float:
    """Run the callables at once (one thread each; one alone runs in this thread); wall seconds."""
    errors = []

    def guard(fn):
        try:
            fn()
        except BaseException as e:  # noqa: BLE001 - re-raised below
            errors.append(e)

    t0 = time.perf_counter()
    if len(fns) == 1:
        guard(fns[0])
    else:
        threads = [threading.Thread(target=guard, args=(fn,)) for fn in fns]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    wall = time.perf_counter() - t0
    if errors:
        raise errors[0]
    return wall


def bench_envs(task: str, devices: list[str], worlds_per_device: int, steps: int, warmup: int,
               concurrency: str) -> dict:
    from sphere_envs.multi import MultiDeviceVectorEnv

    n = worlds_per_device * len(devices)
    t0 = time.perf_counter()
    env = MultiDeviceVectorEnv(task, num_envs=n, devices=devices, concurrency=concurrency)
    build = time.perf_counter() - t0
    wall, diverged = timed_rollout(env, steps, warmup)
    env.close()
    return {"part": "envs", "task": task, "per_device": worlds_per_device, "total": n, "steps": steps,
            "wall_s": round(wall, 4), "rate": round(n * steps / wall, 2), "unit": "env-steps/s",
            "build_s": round(build, 2), "diverged": diverged, "concurrency": concurrency}


def bench_scene(devices: list[str], particles: int, frames: int, warmup: int, method: str, capture: bool,
                frame_dt: float | None) -> dict:
    import warp as wp

    from sphere_newton.scene import make_scene

    scenes = []
    t0 = time.perf_counter()
    for d in devices:  # built one after the other (host work)
        s = make_scene("cube", particles=particles, method=method, device=d, capture=capture)
        if frame_dt is not None:
            s.stepper.frame_dt = float(frame_dt)
        scenes.append(s)
    build = time.perf_counter() - t0

    def frames_of(scene, count):
        def run():
            with wp.ScopedDevice(scene.model.device):
                for _ in range(count):
                    scene.stepper.step()
                wp.synchronize_device(scene.model.device)
        return run

    concurrently([frames_of(s, warmup) for s in scenes])
    before = [s.fluid.diagnostics()["substeps_total"] for s in scenes]
    wall = concurrently([frames_of(s, frames) for s in scenes])
    substeps = [s.fluid.diagnostics()["substeps_total"] - b for s, b in zip(scenes, before, strict=True)]
    work = sum(k * s.fluid.fluid_count for k, s in zip(substeps, scenes, strict=True))
    n = scenes[0].fluid.fluid_count
    return {"part": "scene", "task": f"cube/{method}" + ("+graph" if capture else ""), "per_device": n,
            "total": n * len(devices), "steps": int(np.mean(substeps)), "wall_s": round(wall, 4),
            "rate": round(work / wall, 1), "unit": "particle-steps/s", "build_s": round(build, 2), "diverged": 0,
            "concurrency": "threads"}


def plot(out: Path, extra: Path | None = None) -> None:
    """Every ``docs/scaling_*.csv`` (and ``extra``) on one chart at ``out``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    paths = sorted(set(DOCS.glob("scaling_*.csv")) | ({extra} if extra is not None else set()))
    for path in paths:
        rows = list(csv.DictReader(path.open()))
        for ax, part in zip(axes, ("envs", "scene"), strict=True):
            for key in sorted({(r["task"], r["concurrency"]) for r in rows if r["part"] == part}):
                sel = [r for r in rows if r["part"] == part and (r["task"], r["concurrency"]) == key]
                x = [int(r["devices"]) for r in sel]
                y = [float(r["rate"]) for r in sel]
                line, = ax.plot(x, y, "o-", label=f"{key[0]} ({key[1]}), {sel[0]['kind']}: {sel[-1]['device_names']}")
                ax.plot(x, [y[0] * k / x[0] for k in x], ":", color=line.get_color(), lw=1)
    for ax, part, unit in zip(axes, ("envs", "scene"), ("env-steps/s", "particle-steps/s"), strict=True):
        ax.set_title(f"{part}: dotted = linear scaling")
        ax.set_xlabel("devices")
        ax.set_ylabel(unit)
        ax.set_xscale("log", base=2)
        ax.set_yscale("log")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out, dpi=110)


def main(argv=None) -> list[dict]:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--devices", nargs="+", default=None,
                   help="Warp devices in order (default: every CUDA device, else 'cpu cpu')")
    p.add_argument("--counts", nargs="+", type=int, default=[1, 2, 4, 8], help="device counts to measure")
    p.add_argument("--task", default="ClothCatch", choices=["ClothCatch", "ClothTransport", "Pour"])
    p.add_argument("--worlds-per-device", type=int, default=None, help="default 2 on CPU, 256 on a GPU")
    p.add_argument("--steps", type=int, default=5)
    p.add_argument("--warmup", type=int, default=2)
    p.add_argument("--concurrency", nargs="+", default=["threads"], choices=["threads", "serial"])
    p.add_argument("--particles", type=int, default=None,
                   help="Cube particles per device (default 1000 CPU, 125000 GPU)")
    p.add_argument("--frames", type=int, default=None, help="timed Cube frames (default 2 CPU, 30 GPU)")
    p.add_argument("--warmup-frames", type=int, default=2)
    p.add_argument("--frame-dt", type=float, default=None, help="shorter frames (fewer substeps each)")
    p.add_argument("--method", default="wcsph")
    p.add_argument("--capture", choices=["auto", "on", "off"], default="auto",
                   help="CUDA graphs for the Cube frames (auto: on for CUDA devices)")
    p.add_argument("--skip", nargs="*", default=[], choices=["envs", "scene"])
    p.add_argument("--out", default=None, help="CSV (default docs/scaling_<cpu|gpu>.csv)")
    p.add_argument("--png", default=str(DOCS / "scaling.png"), help="plot of every docs/scaling_*.csv and --out")
    args = p.parse_args(argv)
    import warp as wp

    wp.config.quiet = True
    import sphere_envs  # noqa: F401

    requested = args.devices or [f"cuda:{i}" for i in range(wp.get_cuda_device_count())] or ["cpu", "cpu"]
    devices = available(requested)
    if not devices:
        print("no requested device is present", file=sys.stderr)
        return []
    counts = sorted({k for k in args.counts if 1 <= k <= len(devices)})
    skipped = [k for k in args.counts if k > len(devices)]
    if skipped:
        print(f"device counts {skipped} skipped: only {len(devices)} device(s) present", flush=True)
    gpu = wp.get_device(devices[0]).is_cuda
    kind = "gpu" if gpu else "cpu"
    wpd = args.worlds_per_device or (256 if gpu else 2)
    particles = args.particles or (125_000 if gpu else 1000)
    frames = args.frames or (30 if gpu else 2)
    capture = args.capture == "on" or (args.capture == "auto" and gpu)
    out = Path(args.out) if args.out else DOCS / f"scaling_{kind}.csv"
    shared = len(set(devices)) < len(devices)
    print("devices: " + ", ".join(f"{d} = {device_label(d)}" for d in devices))
    if shared:
        print("note: a device repeats: its models share one device (on the CPU the same cores), so no speed-up "
              "is expected; this measures the code path and its overhead")
    rows = []
    base = {}

    def emit(row, k):
        key = (row["part"], row["task"], row["concurrency"])
        base.setdefault(key, row["rate"])
        row = {"kind": "CPU" if not gpu else "GPU", "devices": k, "device_names": " | ".join(devices[:k]),
               "device_label": device_label(devices[0]), **row,
               "speedup": round(row["rate"] / base[key], 3), "efficiency": round(row["rate"] / base[key] / k, 3)}
        rows.append(row)
        print(f"{row['kind']:4s} {row['part']:6s} {row['task']:18s} {row['concurrency']:8s} devices {k}: "
              f"{row['per_device']:7d}/device {row['rate']:14.1f} {row['unit']:17s} speed-up {row['speedup']:5.2f} "
              f"(wall {row['wall_s']:.2f} s, build {row['build_s']:.1f} s)", flush=True)
        with out.open("w", newline="") as f:  # partial results as they come
            w = csv.DictWriter(f, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)

    if "envs" not in args.skip:
        for conc in args.concurrency:
            for k in counts:
                emit(bench_envs(args.task, devices[:k], wpd, args.steps, args.warmup, conc), k)
    if "scene" not in args.skip:
        for k in counts:
            emit(bench_scene(devices[:k], particles, frames, args.warmup_frames, args.method, capture,
                             args.frame_dt), k)
    if rows:
        try:
            plot(Path(args.png), out)
            print(f"wrote {out} and {args.png}")
        except ImportError:
            print(f"wrote {out} (matplotlib not installed: no plot)")
    return rows


if __name__ == "__main__":
    main()

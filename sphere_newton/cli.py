# SPDX-License-Identifier: Apache-2.0
"""The ``sphere-newton`` command line: list scenes, run and record a scene, run a validation case.

Examples::

    sphere-newton scenes
    sphere-newton run cube --particles 20000 --frames 120 --viewer rerun --out cube.rrd
    sphere-newton run dambreak --method pcisph --viewer usd --out dambreak.usda
    sphere-newton run cube --particles 4000 --frames 60 --viewer usd --surface --out cube.usda
    sphere-newton run sphere --device cuda:0 --capture --benchmark
    sphere-newton run dambreak --viewer gl
    sphere-newton run assets/bunny_cloak.usda --frames 60 --viewer usd --out out.usda
    sphere-newton usdcheck out.usda
    sphere-newton validate hydrostatic --method dfsph --json
    sphere-newton run dambreak --accuracy 0.1
    sphere-newton bench stability --json
    sphere-newton bench accuracy --device cuda:0 --json
    sphere-newton bench convergence --method dfsph --config boundary=pressure

Options follow Newton's example harness (``--device``, ``--viewer``, ``--num-frames``, ``--output-path``,
``--benchmark``); the viewers are the file recorders ``null``, ``rerun`` -> ``.rrd``, ``usd`` -> ``.usda``, and
``gl``, the interactive window (docs/viewer.md).
Exit codes: 0 on success (``validate`` also when the case fails; read ``passed``), 2 for a bad argument,
an unknown scene or case, a file that is not USD or breaks the schema, or a diverged simulation; ``usdcheck``:
1 when the file has problems. Errors are one line on stderr, ``sphere-newton: FILE: what is wrong`` (no
traceback). Warp and Newton are imported after the arguments are parsed: ``--help``, argument errors and
``scenes`` answer at once.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from collections.abc import Callable, Sequence

from .bench.peers import PEERS
from .sph.boundary_models import BOUNDARY_MODELS
from .sph.methods import DEFAULT_METHOD, METHOD_NAMES as METHODS

VIEWERS = ("null", "rerun", "usd", "gl")
DEFAULT_OUT = {"rerun": "out.rrd", "usd": "out.usda"}
EXIT_ERROR = 2


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return value


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}") from None
    if not (math.isfinite(value) and value > 0.0):
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
    return value


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``sphere-newton`` (subcommands ``scenes``, ``run``, ``validate``)."""
    parser = argparse.ArgumentParser(
        prog="sphere-newton", description="SPH fluid scenes and validation cases for NVIDIA Newton."
    )
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--verbose", action="store_true", help="Show Warp's start-up and kernel-module messages.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    sub.add_parser("scenes", parents=[common], help="List the scenes with their default particle counts.")

    run = sub.add_parser("run", parents=[common], help="Step a scene for some frames and optionally record it.")
    run.add_argument("scene", metavar="SCENE",
                     help="Scene name (see 'sphere-newton scenes') or a USD file (.usda/.usd/.usdc; a shipped asset "
                          "such as assets/bunny_cloak.usda is found from any directory).")
    run.add_argument("--method", choices=METHODS, default=None, help=f"Pressure method (default: {DEFAULT_METHOD}).")
    run.add_argument("--accuracy", type=_positive_float, default=None,
                     help="Error target instead of --method/--particles: the cheapest measured configuration.")
    run.add_argument("--dt", type=_positive_float, default=None, help="Fixed time step [s] (default: adaptive).")
    run.add_argument("--device", default=None, help="Warp device, e.g. cpu or cuda:0 (default: Warp's default).")
    run.add_argument(
        "--frames",
        "--num-frames",
        dest="frames",
        type=_positive_int,
        default=None,
        help="Frames to simulate (default: 100; with --viewer gl: until the window is closed).",
    )
    run.add_argument(
        "--particles", type=_positive_int, default=None,
        help="Fluid particles per world (default: the scene's; for a USD file: fill the fluid volumes at the spacing "
             "that gives about this many, the reduced-resolution switch for CPU runs).",
    )
    run.add_argument("--worlds", type=_positive_int, default=1, help="Independent copies of the scene (default: 1).")
    run.add_argument(
        "--viewer",
        choices=VIEWERS,
        default="null",
        help="null (nothing), rerun (.rrd file), usd (.usda file) or gl (the interactive window: Newton's "
             "ViewerGL with a control panel, docs/viewer.md; needs the viewer extra). Default: null.",
    )
    run.add_argument("--paused", action="store_true", help="--viewer gl: open the window paused.")
    run.add_argument("--surface", action="store_true",
                     help="--viewer usd/rerun: also write the water surface each frame (Newton's particle surface, "
                          "a triangle mesh beside the points; docs/usd.md).")
    run.add_argument(
        "--out",
        "--output-path",
        dest="out",
        default=None,
        help="Output file of the viewer (default: out.rrd for rerun, out.usda for usd).",
    )
    run.add_argument("--capture", action="store_true", help="Capture each frame's step in a graph and replay it.")
    run.add_argument(
        "--boundary", choices=tuple(BOUNDARY_MODELS), default=None, help="Wall model (default: the solver's, noslip)."
    )
    run.add_argument(
        "--benchmark",
        action="store_true",
        help="Also print frames/s and substeps/s (stepping only, first frame excluded as warm-up).",
    )

    val = sub.add_parser("validate", parents=[common], help="Run a validation case and report its metrics.")
    val.add_argument("case", metavar="CASE",
                     help="Validation case: hydrostatic, dambreak, spheric2 (fluid); chain, catenary, drape_sphere, "
                          "drape_box, cloth_static (cloth); buoyancy, cloth_barrier (coupled).")
    val.add_argument("--method", choices=METHODS, default=None,
                     help=f"Pressure method (default: {DEFAULT_METHOD}; spheric2: dfsph).")
    val.add_argument("--device", default=None, help="Warp device (default: Warp's default).")
    val.add_argument("--particles", type=_positive_int, default=None, help="Resolution (default: the case's).")
    val.add_argument("--accuracy", type=_positive_float, default=None,
                     help="Error target instead of --method/--particles: the cheapest measured configuration.")
    val.add_argument("--dt", type=_positive_float, default=None, help="Fixed time step [s] (default: adaptive).")
    val.add_argument("--json", action="store_true", help="Print the result as one JSON object on the last line.")
    val.add_argument("--density", type=_positive_float, default=None,
                     help="buoyancy: the box's density [kg/m^3] (default: a 500 and a 2000 kg/m^3 box).")
    val.add_argument("--spacing", type=_positive_float, default=None,
                     help="buoyancy: particle spacing [m], at most 0.02 (default: 0.02).")
    val.add_argument("--body-force", choices=("surface", "reaction"), default=None,
                     help="buoyancy: how the box feels the water: its pressure integrated over the box's surface "
                          "(surface, the default) or the reaction of the fluid's wall force (reaction).")

    check = sub.add_parser("usdcheck", parents=[common],
                           help="Validate a USD file as usdchecker does (all UsdValidation validators).")
    check.add_argument("file", metavar="FILE", help="The .usda/.usd/.usdc file.")

    bench = sub.add_parser("bench", parents=[common],
                           help="Benchmarks: the stability study, speed vs accuracy, convergence, performance.")
    bench.add_argument("study", choices=("stability", "accuracy", "convergence", "performance"),
                       help="Which benchmark.")
    bench.add_argument("--device", default=None, help="Warp device (default: Warp's default).")
    bench.add_argument("--cases", nargs="+", choices=("dambreak", "hydrostatic"), default=["dambreak", "hydrostatic"])
    bench.add_argument("--methods", nargs="+", choices=(*METHODS, *PEERS), default=None,
                       help=f"Methods (default: all; accuracy also runs the peers: {', '.join(PEERS)}).")
    bench.add_argument("--method", choices=(*METHODS, *PEERS), default=DEFAULT_METHOD,
                       help=f"convergence: the one method (default: {DEFAULT_METHOD}).")
    bench.add_argument("--config", nargs="+", default=[], metavar="KEY=VALUE",
                       help="convergence: SPHConfig fields for every resolution, e.g. boundary=noslip.")
    bench.add_argument("--boundary", default=None, help="convergence: shorthand for --config boundary=NAME.")
    bench.add_argument("--particles", type=_positive_int, nargs="+", default=None,
                       help="stability: one count per case; accuracy: the resolutions of every case; convergence: "
                            "the resolutions (default: 512 1152 2048 4608 8192 on the CPU, 8192-131072 on a GPU).")
    bench.add_argument("--scenes", nargs="+", default=["cube"], help="performance: scenes (default: cube).")
    bench.add_argument("--variants", nargs="+", default=["hashgrid", "sorted", "cells", "tiles"],
                       help="performance: neighbour searches (SPHConfig.neighbor_search: hashgrid, sorted, cells, "
                            "tiles).")
    bench.add_argument("--profile", action="store_true", help="performance: also time each kernel (CUDA).")
    bench.add_argument("--frames", type=_positive_int, default=30, help="performance: timed frames per run.")
    bench.add_argument("--warmup", type=_positive_int, default=5,
                       help="performance: untimed frames first (compilation, capture).")
    bench.add_argument("--frame-dt", type=_positive_float, default=None,
                       help="performance: simulated time per frame [s] (default: the scene's 1/60 s).")
    bench.add_argument("--out", default="docs", help="Folder for the CSV, JSON and PNG (default: docs).")
    bench.add_argument("--json", action="store_true", help="Print the records as one JSON list on the last line.")
    return parser


def _error(message: str, subject: str | None = None) -> int:
    """Print ``sphere-newton: SUBJECT: message`` (the one error style of every command) and return exit code 2."""
    print(f"sphere-newton: {subject or 'error'}: {message}", file=sys.stderr)
    return EXIT_ERROR


def _progress_bar(total: int | None, desc: str):
    from tqdm import tqdm

    return tqdm(
        total=total,
        desc=desc,
        unit="frame",
        file=sys.stderr,
        dynamic_ncols=True,
        leave=False,
        disable=not sys.stderr.isatty(),
    )


def _cmd_scenes(args: argparse.Namespace) -> int:
    from .catalog import ASSET_DIR, SCENE_CATALOG  # the table, not the builders: no Warp, no Newton

    width = max((len(name) for name in SCENE_CATALOG), default=0)
    for name in sorted(SCENE_CATALOG):
        particles, description = SCENE_CATALOG[name]
        print(f"{name:<{width}}  {particles:>8,d} particles  {description}")
    assets = sorted(p.name for p in ASSET_DIR.glob("*.usda"))
    print(f"USD assets ({ASSET_DIR}; 'sphere-newton run assets/NAME'): {', '.join(assets)}")
    return 0


def _make_recorder(args: argparse.Namespace, scene):
    if args.viewer == "null":
        return None
    out = args.out or DEFAULT_OUT[args.viewer]
    if args.viewer == "rerun":
        from .viz.rerun import RerunRecorder

        return RerunRecorder(out, scene, surface=args.surface)
    from .viz.usd import UsdRecorder

    return UsdRecorder(out, scene, num_frames=args.frames + 1, surface=args.surface)


def _report_resolution(args: argparse.Namespace, scene) -> None:
    """With ``--particles N``: say how many fluid particles were built, and why that many."""
    if args.particles is None or scene.fluid is None:
        return
    built = int(scene.fluid.fluid_count) // max(1, int(scene.model.world_count))
    why = scene.info.get("resolution") if isinstance(scene.info, dict) else None
    if why:
        print(f"{args.scene}: {built:,d} fluid particles for --particles {args.particles:,d}: {why}")
    elif built != args.particles:
        print(f"{args.scene}: {built:,d} fluid particles for --particles {args.particles:,d} (the scene's lattice "
              f"at spacing {scene.spacing:.4g} m)")


def _gl_builder(args: argparse.Namespace, overrides: dict):
    """How the window builds scenes (resets, scene switches): ``builder(name, particles, method, device)``."""
    from .viz.controller import applicable_particles

    def builder(name, particles, method, device):
        particles = applicable_particles(name, particles)
        # other scenes and resets are built as the command line built the first one (worlds, --dt, --boundary);
        # --accuracy picks the method and resolution of the scene it was given for
        chosen = args.accuracy is not None and name == args.scene and particles == args.particles
        a = argparse.Namespace(**{**vars(args), "scene": name, "particles": particles, "device": device,
                                  "method": None if chosen else method, "accuracy": args.accuracy if chosen else None})
        return _build_scene(a, overrides)

    return builder


def _run_gl(args: argparse.Namespace, overrides: dict, scene) -> int:
    """``--viewer gl``: the interactive window (sphere_newton.viz.gl) on the scene built from the arguments."""
    from .viz.gl import run_viewer

    builder = _gl_builder(args, overrides)
    try:
        return run_viewer(args.scene, particles=args.particles, method=args.method, device=args.device,
                          frames=args.frames, paused=args.paused, scene=scene, builder=builder)
    except ImportError as e:  # pyglet / imgui-bundle, imported when the window opens
        return _error(f"--viewer gl needs Newton's viewer packages (pip install 'sphere-newton[viewer]'): {e}")
    except Exception as e:  # no X display / no OpenGL: pyglet's own exception types, by name
        if type(e).__name__ in ("NoSuchDisplayException", "NoSuchConfigException", "GLException"):
            return _error(f"--viewer gl cannot open a window ({type(e).__name__}: {e}); on a machine without a "
                          "display run it under Xvfb: xvfb-run -a sphere-newton run ...")
        raise


USD_SUFFIXES = (".usd", ".usda", ".usdc")


def _build_scene(args: argparse.Namespace, overrides: dict):
    from .scene.scenes import make_scene

    if args.scene.lower().endswith(USD_SUFFIXES):
        if args.accuracy is not None:
            raise ValueError("--accuracy applies to the named scenes; for a USD file give --method/--particles")
        from .scene.usd_reader import load_usd

        return load_usd(args.scene, particles=args.particles, method=args.method, device=args.device,
                        worlds=args.worlds, capture=args.capture, fixed_dt=args.dt, **overrides)
    return make_scene(args.scene, particles=args.particles, method=args.method, device=args.device,
                      worlds=args.worlds, capture=args.capture, fixed_dt=args.dt, accuracy=args.accuracy, **overrides)


def _cmd_run(args: argparse.Namespace) -> int:
    from .catalog import SCENE_CATALOG

    if args.scene not in SCENE_CATALOG and not args.scene.lower().endswith(USD_SUFFIXES):
        return _error(f"unknown scene; available: {', '.join(sorted(SCENE_CATALOG))} or a USD file", args.scene)
    overrides = {} if args.boundary is None else {"boundary": args.boundary}
    if args.viewer == "gl" and (args.benchmark or args.out):
        return _error("--viewer gl is the interactive window: --benchmark and --out do not apply")
    if args.surface and args.viewer not in ("usd", "rerun"):
        return _error("--surface writes the water surface to the recording: give --viewer usd or --viewer rerun")
    init_warp(verbose=args.verbose)
    from .scene.usd_reader import UsdFileError  # noqa: PLC0415
    from .sph import SimulationDivergedError  # noqa: PLC0415

    try:
        scene = _build_scene(args, overrides)
    except (UsdFileError, FileNotFoundError) as e:
        return _error(e.message if isinstance(e, UsdFileError) else str(e), args.scene)
    except (ValueError, RuntimeError) as e:
        return _error(str(e), args.scene)
    _report_resolution(args, scene)
    if args.viewer == "gl":
        return _run_gl(args, overrides, scene)
    if args.frames is None:
        args.frames = 100
    if scene.fluid is None and (args.viewer == "rerun" or args.benchmark):
        return _error(f"{args.scene}: {'--viewer rerun' if args.viewer == 'rerun' else '--benchmark'} needs a fluid; "
                      "this scene has none (use --viewer usd)")

    frame_dt = scene.frame_dt
    method = scene.fluid.config.method if scene.fluid is not None else "no fluid"
    if "choice" in scene.info:
        c = scene.info["choice"]
        print(f"accuracy {args.accuracy:g}: {c.method}, {scene.fluid.fluid_count} particles (measured on {c.case}: "
              f"error {c.expected_error:.3g}, {c.seconds_per_sim_second:.3g} s per simulated s on {c.card})")
    try:
        recorder = _make_recorder(args, scene)
    except ImportError as e:  # a recorder's package (rerun-sdk, usd-core) is missing
        return _error(f"cannot write {args.viewer} output: {e}")
    except OSError as e:
        return _error(f"cannot write {args.viewer} output: {e}")
    step_times: list[float] = []
    substeps: list[int] = []
    done = 0
    wall_start = time.perf_counter()
    bar = _progress_bar(args.frames, args.scene)
    try:
        if recorder is not None:
            recorder.log_frame(0, 0.0, scene, None)
        for frame in range(1, args.frames + 1):
            scene.stepper.step()
            done = frame
            step_times.append(scene.stepper.step_time)
            if args.benchmark:
                substeps.append(scene.stepper.frame_substeps)  # all of the frame's fluid substeps
            if recorder is not None:
                recorder.log_frame(frame, frame * frame_dt, scene, scene.stepper.step_time)
            bar.update(1)
    except SimulationDivergedError as e:
        bar.close()
        print(f"sphere-newton: {args.scene}: frame {done + 1}: {e}", file=sys.stderr)
        return EXIT_ERROR
    finally:
        bar.close()
        if recorder is not None:
            recorder.close()
    wall = time.perf_counter() - wall_start

    stepping = sum(step_times)
    rate = done / stepping if stepping > 0 else math.inf
    parts = []
    if scene.fluid is not None:
        parts.append(f"{scene.fluid.fluid_count} particles")
    if scene.cloth is not None:
        parts.append(f"{scene.cloth.cloth_count} cloth vertices")
    if scene.rigid is not None:
        parts.append(f"{scene.model.body_count} rigid bodies")
    lost = f", {scene.fluid.diagnostics()['particles_lost']} particles lost" if scene.fluid is not None else ""
    print(
        f"{args.scene} ({method}, {scene.model.device}, {args.worlds} world{'s' if args.worlds > 1 else ''}): "
        f"{done} frames, {', '.join(parts) or 'nothing to step'}, {done * frame_dt:.4g} s simulated, "
        f"wall {wall:.3f} s (stepping {stepping:.3f} s), {rate:.3g} frames/s{lost}"
    )
    if args.benchmark:
        # the first frame carries kernel loading and graph capture; leave it out when there is more than one
        skip = 1 if done > 1 else 0
        t = sum(step_times[skip:])
        n = done - skip
        s = sum(substeps[skip:])
        fps = n / t if t > 0 else math.inf
        sps = s / t if t > 0 else math.inf
        print(
            f"benchmark: {fps:.4g} frames/s, {sps:.4g} substeps/s ({s / max(n, 1):.1f} substeps/frame, "
            f"{n} frame{'s' if n != 1 else ''} in {t:.3f} s{', first frame excluded' if skip else ''})"
        )
    if recorder is not None:
        print(f"wrote {recorder.path}")
    return 0


def _cmd_usdcheck(args: argparse.Namespace) -> int:
    init_warp(verbose=args.verbose)
    from .scene.usd_check import check_usd
    from .scene.usd_reader import UsdFileError

    try:
        errors = check_usd(args.file)
    except UsdFileError as e:
        return _error(e.message, args.file)
    for line in errors:
        print(line)
    print(f"{args.file}: {'passes' if not errors else f'{len(errors)} problem(s)'}")
    return 0 if not errors else 1


def _json_default(value):
    import numpy as np  # noqa: PLC0415

    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    return str(value)


def _format_value(value) -> str:
    import numpy as np  # noqa: PLC0415

    if isinstance(value, bool):
        return str(value)
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, (list, tuple, np.ndarray)):
        return f"[{len(value)} values]"
    return str(value)


def _cmd_validate(args: argparse.Namespace) -> int:
    init_warp(verbose=args.verbose)
    from .validation import CASES, CLOTH_CASES, COUPLED_CASES, DEFAULT_METHODS

    from .sph import SimulationDivergedError  # noqa: PLC0415

    fixed_cases = {**CLOTH_CASES, **COUPLED_CASES}
    if args.case in fixed_cases:
        kind = "cloth" if args.case in CLOTH_CASES else "coupled"
        if any(v is not None for v in (args.method, args.particles, args.accuracy, args.dt)):
            return _error(f"validate {args.case}: a {kind} case takes only --device and --json")
        extra = {k: v for k, v in (("density", args.density), ("spacing", args.spacing),
                                   ("body_force", args.body_force)) if v is not None}
        if extra and args.case != "buoyancy":
            return _error(f"validate {args.case}: --density, --spacing and --body-force are buoyancy's")
        start = time.perf_counter()
        try:
            result = fixed_cases[args.case](device=args.device, **extra)
        except ValueError as e:
            return _error(str(e))
        except SimulationDivergedError as e:
            print(f"sphere-newton: validate {args.case}: {e}", file=sys.stderr)
            if args.json:
                print(json.dumps({"case": args.case, "passed": False, "error": str(e)}))
            return EXIT_ERROR
        return _report_validation(args, result, time.perf_counter() - start)
    if args.case not in CASES:
        names = sorted([*CASES, *fixed_cases])
        return _error(f"unknown validation case; available: {', '.join(names)}", args.case)
    if args.density is not None or args.spacing is not None or args.body_force is not None:
        return _error(f"validate {args.case}: --density, --spacing and --body-force are buoyancy's")
    if args.accuracy is not None:
        if args.method is not None or args.particles is not None:
            return _error("give either --accuracy or --method/--particles, not both")
        from .scene.front import cheapest_configuration

        import warp as wp

        try:
            choice = cheapest_configuration(args.case, args.accuracy, "cuda" if wp.get_device(args.device).is_cuda
                                            else "cpu")
        except (ValueError, FileNotFoundError) as e:
            return _error(str(e))
        args.method, args.particles = choice.method, choice.particles
        print(f"accuracy {args.accuracy:g}: {choice.method}, {choice.particles} particles (measured error "
              f"{choice.expected_error:.3g}, {choice.seconds_per_sim_second:.3g} s per simulated s on {choice.card})")
    args.method = args.method or DEFAULT_METHODS.get(args.case, DEFAULT_METHOD)
    kwargs = {"method": args.method, "device": args.device, "fixed_dt": args.dt}
    if args.particles is not None:
        kwargs["particles"] = args.particles
    bar = _progress_bar(None, args.case)

    def progress(done: int, total: int) -> None:
        if bar.total != total:
            bar.total = total
        bar.n = done
        bar.refresh()

    start = time.perf_counter()
    try:
        result = CASES[args.case](progress=progress, **kwargs)
    except SimulationDivergedError as e:
        bar.close()
        print(f"sphere-newton: validate {args.case} ({args.method}): {e}", file=sys.stderr)
        if args.json:
            print(json.dumps({"case": args.case, "method": args.method, "passed": False, "error": str(e)}))
        return EXIT_ERROR
    finally:
        bar.close()
    return _report_validation(args, result, time.perf_counter() - start)


def _report_validation(args: argparse.Namespace, result: dict, wall: float) -> int:
    passed = bool(result.get("passed", False))
    what = f"{args.case} ({args.method})" if args.method else args.case
    print(f"validate {what}: {'PASSED' if passed else 'FAILED'} in {wall:.1f} s")
    shown = {k: v for k, v in result.items() if k not in ("case", "method", "passed")}
    width = max((len(k) for k in shown), default=0)
    for key, value in shown.items():
        print(f"  {key:<{width}}  {_format_value(value)}")
    print(f"passed: {passed}")
    if args.json:
        print(json.dumps(result, default=_json_default))
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    from pathlib import Path

    init_warp(verbose=args.verbose)
    from .bench import report

    out = Path(args.out)
    if args.methods is None:
        args.methods = list(METHODS) + (list(PEERS) if args.study == "accuracy" else [])
    elif args.study in ("stability", "performance") and set(args.methods) & set(PEERS):
        return _error(f"bench {args.study}: the peers ({', '.join(PEERS)}) run in bench accuracy and convergence")
    if args.study == "convergence":
        return _bench_convergence(args, out)
    if args.study == "performance":
        from .bench.performance import run_performance

        path = out / "performance.json"
        previous = json.loads(path.read_text()) if path.exists() else []
        done = []

        def show(r):
            done.append(r)  # written as each record comes, so a run stopped by a timeout keeps what it finished
            report.write_json(path, previous + done)
            if "failure" in r:
                print(f"  {r['scene']} {r['method']} {r['variant']} {r['particles']}: FAILED {r['failure']}")
                return
            print(f"  {r['card']} {r['scene']} {r['method']} {r['variant']} {r['particles']}: "
                  f"{r['steps_per_second']:.1f} steps/s, {r['particle_steps_per_second'] / 1e9:.3f} G particle-steps/s,"
                  f" {r['neighbours_mean']:.0f} neighbours, {r['bytes_per_particle']:.0f} B/particle", flush=True)

        cmd = "sphere-newton bench performance " + " ".join(sys.argv[3:] if len(sys.argv) > 3 else [])
        records = run_performance(args.scenes, args.methods, args.variants, args.particles or [125_000], args.device,
                                  args.frames, args.profile, cmd.strip(), show, args.warmup, args.frame_dt)
        report.write_json(path, previous + records)
        if args.json:
            print(json.dumps(records, default=_json_default))
        return 0
    if args.study == "stability":
        from .bench.stability import stability_study, summarize

        particles = None
        if args.particles:
            if len(args.particles) != len(args.cases):
                return _error("bench stability: give one --particles count per case")
            particles = dict(zip(args.cases, args.particles, strict=True))

        def progress(r):
            state = f"stable, error {r['error']:.4g}" if r["stable"] else f"FAILED: {r['failure']}"
            print(f"  {r['case']:<11} {r['method']:<6} dt {r['dt']:.3e} s: {state} ({r['wall_seconds']:.0f} s)",
                  flush=True)

        runs = stability_study(args.cases, args.methods, args.device, particles, progress)
        # keep the ladders of the cases and methods not re-run (one method can be added to the map)
        previous = out / "stability.json"
        if previous.exists():
            done = {(r["case"], r["method"]) for r in runs}
            runs = [r for r in json.loads(previous.read_text())["runs"] if (r["case"], r["method"]) not in done] + runs
        rows = summarize(runs)
        cols = ["case", "method", "particles", "largest_stable_dt", "dt_vs_wcsph", "error_at_largest", "failed_dt",
                "failure", "detection"]
        print(report.format_table(rows, cols))
        report.write_csv(out / "stability_runs.csv", runs,
                         ["case", "method", "particles", "dt_requested", "dt", "stable", "error", "failure",
                          "detection", "iterations_per_substep", "density_error_worst", "wall_seconds"])
        report.write_csv(out / "stability.csv", rows, cols)
        report.write_json(out / "stability.json", {"summary": rows, "runs": runs})
        if report.plot_stability(runs, out / "stability.png"):
            print(f"wrote {out / 'stability.png'}")
        if args.json:
            print(json.dumps(rows, default=_json_default))
        return 0

    from .bench.accuracy import CSV_FIELDS, accuracy_sweep, add_seconds_per_T, mark_pareto
    from .scene.front import FRONT_CSV

    resolutions = None
    if args.particles:
        resolutions = {case: tuple(args.particles) for case in args.cases}

    done = []

    def progress(r):
        got = f"error {r['error']:.4g}, {r['seconds_per_sim_second']:.4g} s/sim-s" if r["error"] is not None else (
            f"FAILED: {r['failure']}")
        print(f"  {r['case']:<11} {r['method']:<10} {r['particles']:>7} particles on {r['card']}: {got}", flush=True)
        done.append(r)
        report.write_json(out / "accuracy_partial.json", done)  # what a cut-off run leaves

    records = accuracy_sweep(args.device, args.cases, args.methods, resolutions, progress)
    # keep the points other machines, cases or methods measured (the chart holds CPU and GPU runs side by side)
    previous = out / "accuracy.json"
    done = {(r["card"], r["case"], r["method"]) for r in records}
    if previous.exists():
        kept = [r for r in json.loads(previous.read_text()) if (r["card"], r["case"], r["method"]) not in done]
        records = kept + records
    add_seconds_per_T(records)
    mark_pareto(records)
    cmd = "sphere-newton " + " ".join(sys.argv[1:]) if sys.argv[1:2] == ["bench"] else "sphere-newton bench accuracy"
    for r in records:
        r.setdefault("command", cmd)
    fields = [*CSV_FIELDS, "command"]
    report.write_csv(out / "accuracy.csv", records, fields)
    report.write_json(previous, records)
    if out.resolve() == FRONT_CSV.parents[3] / "docs":  # a source checkout's docs: refresh the shipped copy
        report.write_csv(FRONT_CSV, records, fields)
    print(report.format_table(records, ["card", "case", "method", "particles", "error", "column_error",
                                        "seconds_per_sim_second", "seconds_per_T", "dt_mean", "pareto"]))
    if report.plot_pareto(records, out / "accuracy_pareto.png"):
        print(f"wrote {out / 'accuracy_pareto.png'}")
    if args.json:
        print(json.dumps(records, default=_json_default))
    return 0


def _bench_convergence(args: argparse.Namespace, out) -> int:
    from .bench import report
    from .bench.convergence import CSV_FIELDS, convergence_study
    from .sph.config import SPHConfig, parse_overrides

    try:
        config = parse_overrides(args.config)
    except ValueError as e:
        return _error(str(e))
    if args.boundary is not None:
        config["boundary"] = args.boundary
    if config and args.method in PEERS:
        return _error(f"{args.method} runs with its example's settings: --config and --boundary do not apply")
    if config:
        try:
            SPHConfig(method=args.method, **config)
        except (TypeError, ValueError) as e:
            return _error(f"--config: {e}")

    def progress(r):
        got = (f"error {r['error']:.4g}, self-difference {r['self_difference_rel']:.4g}" if r["self_difference_rel"]
               is not None else f"error {r['error']:.4g}") if r["error"] is not None else f"FAILED: {r['failure']}"
        print(f"  dambreak {r['method']} {r['particles']:>7} particles on {r['card']}: {got} "
              f"({r['wall_seconds']:.0f} s)", flush=True)

    rows = convergence_study(args.method, tuple(args.particles) if args.particles else None, args.device, config,
                             progress)
    cmd = "sphere-newton bench convergence " + " ".join(sys.argv[3:] if len(sys.argv) > 3 else [])
    for r in rows:
        r["command"] = cmd.strip()
    report.write_csv(out / "convergence.csv", rows, [*CSV_FIELDS, "command"])
    report.write_json(out / "convergence.json", rows)
    print(report.format_table(rows, ["particles", "particles_per_a", "error", "inviscid_difference",
                                     "self_difference", "self_difference_rel", "difference_ratio", "seconds_per_T"]))
    if report.plot_convergence(rows, out / "convergence.png"):
        print(f"wrote {out / 'convergence.png'}")
    if args.json:
        print(json.dumps([{k: r.get(k) for k in CSV_FIELDS} for r in rows], default=_json_default))
    return 0


COMMANDS: dict[str, Callable[[argparse.Namespace], int]] = {
    "scenes": _cmd_scenes,
    "run": _cmd_run,
    "validate": _cmd_validate,
    "bench": _cmd_bench,
    "usdcheck": _cmd_usdcheck,
}


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``sphere-newton``; returns the exit code."""
    args = build_parser().parse_args(argv)  # before Warp and Newton load: --help and bad arguments answer at once
    return COMMANDS[args.command](args)


def init_warp(verbose: bool = False) -> None:
    """Import and initialise Warp; unless ``verbose``, quietly: no banner, no module-load lines (Newton's
    examples' ``--quiet``) and no "Could not find or load the NVIDIA CUDA driver" on a machine without a GPU
    (Warp's native library prints it to the process's stderr while it initialises, so stderr is closed then)."""
    import warp as wp  # noqa: PLC0415

    if verbose:
        wp.init()
        return
    wp.config.quiet = True
    wp.config.log_level = max(wp.config.log_level, wp.LOG_WARNING)
    sys.stderr.flush()
    try:
        saved = os.dup(2)
    except OSError:  # no stderr file descriptor (embedded interpreters)
        wp.init()
        return
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 2)
            wp.init()
    finally:
        os.dup2(saved, 2)
        os.close(saved)


if __name__ == "__main__":
    sys.exit(main())

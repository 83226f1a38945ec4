"""Run a Python command on the CPU, then compile every Warp module it used for CUDA, ahead of time.

A fresh GPU machine compiles each Warp kernel module for CUDA on first use: minutes of the scarce device time
before a benchmark prints a line (docs/performance.md, the eleventh session's H100). Warp's NVRTC runs without
a GPU, so this wrapper runs the command here (tiny sizes, device cpu: every module it launches loaded, every generic
kernel's overloads created), then, at exit, writes each loaded module's CUDA binaries into a separate kernel cache laid
out as Warp's own (``<cache>/<warp version>/<module id>/``): PTX for the default PTX architecture (what Warp
loads when the driver is at least as new as its toolkit) and a CUBIN for each ``--cubin-arch`` (what it loads
otherwise). On the GPU machine, ``WARP_CACHE_PATH=<cache>`` makes the first load read them ("(cached)" in
Warp's module log) instead of compiling.

    python benchmarks/warp_aot.py --cache .gpu/d/warp -- -m sphere_newton.cli bench performance --device cpu ...
    python benchmarks/warp_aot.py --cache .gpu/d/warp -- benchmarks/bench_cloth.py --device cpu --frames 2
    python3 benchmarks/warp_aot.py --use-cubin -- benchmarks/bench_cloth.py --device cuda:0   # the GPU machine

Several runs may share one cache; a module already there is skipped. Modules whose name starts with one of
``--skip`` (default none) are left out.
"""

from __future__ import annotations

import argparse
import atexit
import os
import runpy
import sys
import time


def compile_used_modules(cache: str, ptx_arch: int | None, cubin_archs: list[int], skip: list[str]) -> None:
    """Compile every loaded Warp module with kernels into ``cache`` for CUDA (CUBIN, and PTX if ``ptx_arch``)."""
    import warp as wp
    from warp._src import context

    wp.init()
    root = os.path.join(os.path.realpath(cache), wp.config.version)
    os.makedirs(root, exist_ok=True)
    saved = wp.config.kernel_cache_dir
    wp.config.kernel_cache_dir = root
    done = failed = 0
    t_all = time.perf_counter()
    try:
        for name, module in sorted(context.user_modules.items()):
            # only what the command loaded: importing Newton registers ~100 modules a scene never launches
            if not module.kernels or not module.execs or any(name.startswith(s) for s in skip):
                continue
            t0 = time.perf_counter()
            try:
                if ptx_arch:
                    wp.compile_aot_module(module, arch=[ptx_arch], use_ptx=True)
                for arch in cubin_archs:
                    wp.compile_aot_module(module, arch=[arch], use_ptx=False)
                done += 1
                print(f"[warp_aot] {name}: {time.perf_counter() - t0:.1f} s", file=sys.stderr, flush=True)
            except Exception as e:  # noqa: BLE001 - one module's failure must not stop the others
                failed += 1
                print(f"[warp_aot] {name}: FAILED {type(e).__name__}: {e}", file=sys.stderr, flush=True)
    finally:
        wp.config.kernel_cache_dir = saved
    print(
        f"[warp_aot] {done} modules compiled or cached, {failed} failed, {time.perf_counter() - t_all:.0f} s -> {root}",
        file=sys.stderr,
        flush=True,
    )


def main() -> None:
    argv = sys.argv[1:]
    if "--" not in argv:
        sys.exit("usage: warp_aot.py (--cache DIR [--cubin-arch 90 ...] [--skip PREFIX ...] | --use-cubin) -- "
                 "(-m MODULE | SCRIPT) ARGS")
    cut = argv.index("--")
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    mode = parser.add_mutually_exclusive_group(required=True)
    mode.add_argument("--cache", help="kernel cache root to write (WARP_CACHE_PATH on the GPU)")
    mode.add_argument("--use-cubin", action="store_true", help="only run the command, loading CUBIN modules")
    parser.add_argument("--ptx-arch", type=int, default=None, help="also PTX for this target (e.g. 75)")
    parser.add_argument("--cubin-arch", type=int, nargs="*", default=[90], help="CUBIN targets (H100/H200: 90)")
    parser.add_argument("--skip", nargs="*", default=[], help="module-name prefixes to leave out")
    args = parser.parse_args(argv[:cut])
    command = argv[cut + 1 :]
    if not command:
        sys.exit("warp_aot.py: nothing to run after --")
    if args.use_cubin:
        import warp as wp

        wp.config.cuda_output = "cubin"
    else:
        atexit.register(compile_used_modules, args.cache, args.ptx_arch, args.cubin_arch, args.skip)
    if command[0] == "-m":
        sys.argv = [command[1], *command[2:]]
        runpy.run_module(command[1], run_name="__main__", alter_sys=True)
    else:
        sys.argv = command
        sys.path.insert(0, os.path.dirname(os.path.abspath(command[0])))
        runpy.run_path(command[0], run_name="__main__")


if __name__ == "__main__":
    main()

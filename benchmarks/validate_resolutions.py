# SPDX-License-Identifier: Apache-2.0
"""Validation cases at several resolutions (the data behind docs/validation.md).

    python benchmarks/validate_resolutions.py --device cuda:0 --out docs/validation_runs.json
    python benchmarks/plot_validation.py docs/validation_runs.json   # plots, on any machine

Each record is a validation result (sphere_newton.validation) plus the card, resolution and wall time.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import warp as wp

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sphere_newton.validation import CASES  # noqa: E402

DEFAULT_RUNS = [
    ("dambreak", "wcsph", 2000), ("dambreak", "wcsph", 8000), ("dambreak", "wcsph", 32768),
    ("dambreak", "pcisph", 2000), ("dambreak", "pcisph", 8000), ("dambreak", "pcisph", 32768),
    ("hydrostatic", "wcsph", 1024), ("hydrostatic", "wcsph", 8192), ("hydrostatic", "wcsph", 31250),
    ("hydrostatic", "pcisph", 1024), ("hydrostatic", "pcisph", 8192), ("hydrostatic", "pcisph", 31250),
]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--device", default=None)
    p.add_argument("--out", default="docs/validation_runs.json")
    p.add_argument("--runs", default=None, help="comma list of case:method:particles (default: the full set)")
    p.add_argument("--config", default="", help="SPHConfig overrides for every run, e.g. viscosity_alpha=0.02")
    args = p.parse_args(argv)
    device = args.device or str(wp.get_device())
    d = wp.get_device(device)
    card = d.name if d.is_cuda else "CPU"
    runs = DEFAULT_RUNS
    if args.runs:
        runs = [(c, m, int(n)) for c, m, n in (r.split(":") for r in args.runs.split(","))]
    overrides = {k: float(v) for k, v in (kv.split("=") for kv in args.config.split(",") if kv)}
    out = Path(args.out)
    records = json.loads(out.read_text()) if out.exists() else []
    for case, method, particles in runs:
        t0 = time.perf_counter()
        try:
            r = CASES[case](method=method, particles=particles, device=device, **overrides)
        except Exception as e:  # a diverged run is a result too
            r = {"case": case, "method": method, "passed": False, "error": str(e)}
        r.update({"card": card, "requested_particles": particles, "config": overrides,
                  "wall_seconds": time.perf_counter() - t0,
                  "command": "python benchmarks/validate_resolutions.py " + " ".join(sys.argv[1:])})
        records.append(r)
        keys = [k for k in ("density_error_mean", "pressure_error_l2", "surge_front_error_mean",
                            "column_height_error_mean") if k in r]
        print(card, case, method, r.get("particles"), {k: round(r[k], 5) for k in keys}, r.get("error", ""),
              f"{r['wall_seconds']:.1f}s", flush=True)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(records, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())

# SPDX-License-Identifier: Apache-2.0
"""Plots for docs/validation.md from the records of validate_resolutions.py.

    python benchmarks/plot_validation.py docs/validation_runs.json --out docs
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sphere_newton.sph.methods import get_method  # noqa: E402
from sphere_newton.validation.dambreak import surge_table, validation_data_dir  # noqa: E402


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("records")
    p.add_argument("--out", default="docs")
    args = p.parse_args(argv)
    out = Path(args.out)
    records = [r for r in json.loads(Path(args.records).read_text()) if "error" not in r]

    # dam break: front against Martin & Moyce
    fig, ax = plt.subplots(figsize=(7, 4.5))
    table = surge_table()
    ax.plot(table[:, 0], table[:, 1], "ko", label="Martin & Moyce 1952, Table 2 (a = 2.25 in)")
    fig3 = validation_data_dir() / "martin_moyce_1952/martin_moyce_1952_surge_fig3_digitised.csv"
    rows = [r for r in csv.reader(line for line in fig3.read_text().splitlines() if not line.startswith("#"))][1:]
    small = np.array([[float(r[1]), float(r[2])] for r in rows if r[0] == "1.125"])
    ax.plot(small[:, 0], small[:, 1], "k^", mfc="none", label="Martin & Moyce, Fig. 3 (a = 1.125 in)")
    for r in records:
        if r["case"] != "dambreak" or "wall_viscosity" not in r:  # runs before the walls' viscosity: the tables
            continue
        ls = get_method(r["method"]).style[2]
        ax.plot(r["T_series"], r["Z_series"], ls,
                label=f"{r['method'].upper()} {r['particles']} particles ({r['card']}): "
                      f"{100 * r['surge_front_error_mean']:.1f}%")
    ax.set_xlim(0, 3.3)
    ax.set_ylim(1, 4.5)
    ax.set_xlabel("T = t sqrt(2g/a)")
    ax.set_ylabel("Z = front / a")
    ax.set_title("Dam break surge front (mean error over T <= 3 in the legend)")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "validation_dambreak.png", dpi=120)

    # hydrostatic profile
    fig, ax = plt.subplots(figsize=(5, 5))
    exact_done = False
    for r in records:
        if r["case"] != "hydrostatic":
            continue
        z = np.asarray(r["profile_z"])
        if not exact_done:
            zz = np.linspace(0, max(z) + 0.01, 50)
            ax.plot(1000 * 9.81 * np.clip(0.2 - zz, 0, None), zz, "k-", label="rho g (H - z)")
            exact_done = True
        mk = get_method(r["method"]).style[1]
        ax.plot(r["profile_pressure"], z, mk, ms=3, mfc="none",
                label=f"{r['method'].upper()} {r['particles']} ({r['card']}): L2 {100 * r['pressure_error_l2']:.1f}%")
    ax.set_xlabel("pressure [Pa] (layer means of the SPH pressure field)")
    ax.set_ylabel("z [m]")
    ax.set_title("Hydrostatic column, H = 0.2 m")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "validation_hydrostatic.png", dpi=120)

    with open(out / "validation_runs.csv", "w", newline="") as f:
        keys = ["card", "case", "method", "particles", "spacing", "density_error_mean", "density_error_max",
                "pressure_error_l2", "pressure_error_l2_particles", "surge_front_error_mean",
                "column_height_error_mean", "particles_lost",
                "wall_seconds", "passed"]
        w = csv.DictWriter(f, fieldnames=keys, extrasaction="ignore")
        w.writeheader()
        w.writerows(records)
    return 0


if __name__ == "__main__":
    sys.exit(main())

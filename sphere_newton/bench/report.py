# SPDX-License-Identifier: Apache-2.0
"""Tables, CSV/JSON files and plots of the benchmarks (plots need matplotlib: ``pip install -e .[plots]``)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

from ..sph.methods import all_methods
from .accuracy import pareto_front

METHOD_STYLE = {m.name: m.style[:2] for m in all_methods()}
"""Colour and marker of each registered pressure method's rows (``PressureMethod.style``)."""


def format_table(rows: list[dict], columns: list[str]) -> str:
    """A Markdown table of ``rows`` (floats to 4 significant digits, missing values as '-')."""

    def cell(v):
        if v is None or v == "":
            return "-"
        if isinstance(v, float):
            return f"{v:.4g}"
        return str(v)

    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    lines += ["| " + " | ".join(cell(r.get(c)) for c in columns) + " |" for r in rows]
    return "\n".join(lines)


def write_csv(path: Path, rows: list[dict], fields: list[str] | tuple[str, ...]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(fields), extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in fields})


def write_json(path: Path, data) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data, indent=1, default=str) + "\n")


def _pyplot():
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib is not installed (pip install -e .[plots]); no plot written")
        return None
    return plt


def plot_stability(runs: list[dict], path: Path) -> bool:
    """Error against the fixed dt, one panel per case, one line per method; failed runs as crosses."""
    plt = _pyplot()
    if plt is None:
        return False
    cases = sorted({r["case"] for r in runs})
    fig, axes = plt.subplots(1, len(cases), figsize=(5.5 * len(cases), 4.2), squeeze=False)
    for ax, case in zip(axes[0], cases, strict=True):
        for method, (color, marker) in METHOD_STYLE.items():
            ok = [r for r in runs if r["case"] == case and r["method"] == method and r["stable"]]
            bad = [r for r in runs if r["case"] == case and r["method"] == method and not r["stable"]]
            if ok:
                ax.plot([r["dt"] for r in ok], [100 * r["error"] for r in ok], marker=marker, color=color,
                        label=f"{method}")
            for r in bad:
                top = max((100 * x["error"] for x in ok), default=1.0)
                ax.plot([r["dt"]], [top], marker="x", color=color, markersize=10, linestyle="none")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("fixed time step dt [s]")
        metric = "surge-front error [%]" if case == "dambreak" else "density error [%]"
        ax.set_ylabel(metric)
        ax.set_title(f"{case}: error vs dt (x = first failing dt)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend()
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return True


def plot_pareto(records: list[dict], path: Path) -> bool:
    """Error against wall-clock seconds per simulated second; CPU points filled, GPU points hollow and
    labelled with the card; the Pareto front of each device kind as a dashed line."""
    plt = _pyplot()
    if plt is None:
        return False
    cases = sorted({r["case"] for r in records})
    fig, axes = plt.subplots(1, len(cases), figsize=(6.5 * len(cases), 4.8), squeeze=False)
    for ax, case in zip(axes[0], cases, strict=True):
        rows = [r for r in records if r["case"] == case and r.get("error") is not None]
        for r in rows:
            color, marker = METHOD_STYLE[r["method"]]
            gpu = r["device_kind"] == "cuda"
            ax.plot(r["seconds_per_sim_second"], 100 * r["error"], marker=marker, markersize=8, linestyle="none",
                    color=color, markerfacecolor="none" if gpu else color)
            ax.annotate(f"{r['particles'] // 1000}k" if r["particles"] >= 1000 else str(r["particles"]),
                        (r["seconds_per_sim_second"], 100 * r["error"]), textcoords="offset points", xytext=(4, 4),
                        fontsize=7)
        for kind, style in (("cpu", "k--"), ("cuda", "k:")):
            front = pareto_front([r for r in rows if r["device_kind"] == kind])
            if front:
                card = front[0]["card"]
                ax.plot([r["seconds_per_sim_second"] for r in front], [100 * r["error"] for r in front], style,
                        linewidth=1, label=f"front: {card}")
        for method, (color, marker) in METHOD_STYLE.items():
            ax.plot([], [], marker=marker, color=color, linestyle="none", label=method)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("wall-clock seconds per simulated second")
        ax.set_ylabel("surge-front error [%]" if case == "dambreak" else "density error [%]")
        ax.set_title(f"{case}: filled = CPU, hollow = GPU (labels: particles)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return True

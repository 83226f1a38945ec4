# SPDX-License-Identifier: Apache-2.0
"""docs/performance.md's generated block and docs/performance.json from the results of benchmarks/gpu_all.sh.

    tar xzf results.tgz -C docs/gpu/2026-12-16_H100        # what one gpu_all.sh call brought back
    python benchmarks/perf_report.py docs/gpu/2026-12-16_H100 [more result folders] --docs docs

A result folder holds card.txt (the card's name, first line), status.txt (one line per part), the
``performance.json`` of each ``sphere-newton bench performance`` part (cube_*, scaling_*, spheric2,
waterfall, bunny), long/long.json (benchmarks/bench_long.py), envs/*.csv (benchmarks/bench_envs.py) and
cloth_bench.md (benchmarks/bench_cloth.py). Every number is written beside its card (H100 or H200).

docs/performance.json is rewritten: the records of the folders given (``status: "current"``, ``source``: the
folder), then the records of older code kept from the file before (``status: "older code"``: every record that
came from no folder given, e.g. the H200 runs of 711/837 steps/s before the neighbour-search rebuild); the
generated tables use the current records only. The block between ``<!-- perf_report:begin -->`` and
``<!-- perf_report:end -->`` of docs/performance.md is replaced (the hand-written text around it stays), and
the scaling curve goes to docs/performance_scaling.png.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sphere_newton.bench.report import _pyplot, format_table  # noqa: E402

GOAL_METHOD = "wcsph"
"""The method the Cube goals and the roofline are stated for (issue 18: the 125k Cube, WCSPH)."""


def _find_peers() -> Path:
    name = "shared/validation_data/perf_sph_benchmarks_H100_spheric_test2.csv"
    for parent in Path(__file__).resolve().parents:  # ../shared beside the checkout (or a worktree's parents)
        if (parent / name).exists():
            return parent / name
    return Path("/work") / name


PEERS = _find_peers()
BEGIN, END = "<!-- perf_report:begin -->", "<!-- perf_report:end -->"
PEAK_BANDWIDTH = {"H100": 3.35e12, "H200": 4.8e12}  # HBM bytes/s, SXM parts
GOAL_CUBE_STEPS = 7000.0
GOAL_LARGE_PSTEPS = 1.5e9
GOAL_FPS = 60.0
GOAL_ENV_STEPS = 20000.0


def short_card(card: str) -> str:
    for name in ("H100", "H200", "A100", "RTX", "CPU"):
        if name in str(card):
            return name
    return str(card)


def peers() -> list[dict]:
    if not PEERS.exists():
        return []
    lines = [ln for ln in PEERS.read_text().splitlines() if ln and not ln.startswith("#")]
    return list(csv.DictReader(lines))


# --------------------------------------------------------------------------------------------------- loading


def load_folder(folder: Path) -> dict:
    """Everything one gpu_all.sh call brought back."""
    res = {"folder": str(folder), "records": [], "long": None, "envs": [], "cloth": "", "status": [], "card": ""}
    card = folder / "card.txt"
    if card.exists():
        lines = card.read_text().splitlines()
        res["card"] = lines[0].split(",")[0].strip() if lines else ""
        res["commit"] = next((ln.split()[1] for ln in lines if ln.startswith("commit ")), "")
    if (folder / "status.txt").exists():
        res["status"] = (folder / "status.txt").read_text().splitlines()
    for path in sorted(folder.rglob("performance.json")):
        part = path.parent.relative_to(folder).as_posix()
        if part.split("/")[0] == "warm":  # gpu_all.sh's warm-up at 1,000 particles: loads kernels, times nothing
            continue
        for r in json.loads(path.read_text()):
            r.update(part=part, source=str(folder), status="current")
            if res.get("commit"):
                r.setdefault("commit", res["commit"])
            res["records"].append(r)
    long = folder / "long" / "long.json"
    if long.exists():
        res["long"] = json.loads(long.read_text())
    for path in sorted((folder / "envs").glob("*.csv")) if (folder / "envs").exists() else []:
        res["envs"] += list(csv.DictReader(path.open()))
    if (folder / "cloth_bench.md").exists():
        res["cloth"] = (folder / "cloth_bench.md").read_text()
    return res


def ok(records, **match):
    return [r for r in records if all(r.get(k) == v for k, v in match.items()) and "failure" not in r]


def base_variant(r) -> str:
    return r["variant"].split("+")[0]


# --------------------------------------------------------------------------------------------------- tables

COLS = ["card", "scene", "method", "variant", "captured", "particles", "neighbours", "steps/s",
        "G particle-steps/s", "steps/frame", "B/particle"]


def fmt_record(r: dict) -> dict:
    if "failure" in r:
        return {"card": short_card(r["card"]), "scene": r["scene"], "method": r["method"].upper(),
                "variant": r["variant"], "particles": f"{r['particles']:,}",
                "steps/s": "failed: " + r["failure"][:90].replace("|", "/")}
    fps = r.get("frames_per_second", r["steps_per_second"] / max(r.get("substeps_per_frame", 1), 1e-9))
    return {
        "card": short_card(r["card"]),
        "scene": r["scene"],
        "method": r["method"].upper(),
        "variant": base_variant(r),
        "captured": "yes" if r.get("captured", "+graph" in r["variant"]) else "no",
        "particles": f"{r['particles']:,}",
        "neighbours": f"{r['neighbours_mean']:.0f}",
        "steps/s": f"{r['steps_per_second']:,.0f}",
        "G particle-steps/s": f"{r['particle_steps_per_second'] / 1e9:.3f}",
        "steps/frame": f"{r.get('substeps_per_frame', 0):.1f}",
        "B/particle": f"{r.get('bytes_per_particle', 0):,.0f}",
        "frames/s": f"{fps:.1f}",
    }


def _kernel_bytes() -> dict:
    try:
        from sphere_newton.bench.performance import KERNEL_BYTES

        return dict(KERNEL_BYTES)
    except Exception:  # noqa: BLE001 - the report also runs without Warp
        return {}


def roofline_rows(r: dict) -> list[dict]:
    """Per kernel of a profiled record: measured ms per substep, the bytes it must move at least (those of
    sphere_newton.bench.performance.KERNEL_BYTES x particles), and the bandwidth that achieves against the
    card's peak."""
    peak = next((bw for name, bw in PEAK_BANDWIDTH.items() if name in r["card"]), None)
    kb = _kernel_bytes()
    rows, tot_ms, tot_bytes = [], 0.0, 0
    for k in r["kernels"]:
        name = k["kernel"].replace("forward kernel ", "")
        ms = k["ms_per_substep"]
        tot_ms += ms
        key = next((key for key in kb if name == key or name.startswith(key + "_") or name.startswith(key)), None)
        nbytes = kb[key] * r["particles"] if key else None
        row = {"kernel": name[:60], "launches/substep": f"{k['launches_per_substep']:.2f}",
               "ms/substep": f"{ms:.4f}", "share": ""}
        if nbytes and ms > 0:
            tot_bytes += nbytes
            bw = nbytes / (ms * 1e-3)
            row.update({"bytes/substep (floor)": f"{nbytes / 1e6:.2f} MB", "achieved": f"{bw / 1e9:,.0f} GB/s"})
            if peak:
                row["of peak"] = f"{100 * bw / peak:.1f}%"
        rows.append(row)
    for row in rows:
        row["share"] = f"{100 * float(row['ms/substep']) / max(tot_ms, 1e-12):.0f}%"
    floor = r.get("roofline", {}) or {}
    total = {"kernel": "**all kernels**", "ms/substep": f"{tot_ms:.4f}", "share": "100%"}
    if floor.get("bytes_per_substep"):
        b = floor["bytes_per_substep"]
        total["bytes/substep (floor)"] = f"{b / 1e6:.2f} MB"
        total["achieved"] = f"{b / (tot_ms * 1e-3) / 1e9:,.0f} GB/s"
        if peak:
            total["of peak"] = f"{100 * b / (tot_ms * 1e-3) / peak:.1f}%"
    rows.append(total)
    return rows


def is_gpu(card) -> bool:
    return short_card(card) in ("H100", "H200", "A100", "RTX") or "NVIDIA" in str(card)


def goals(current: list[dict], long: dict | None, envs: list[dict]) -> str:
    """The issue's goals against the GPU records (a CPU record, e.g. of a SMOKE run, counts for none)."""
    current = [r for r in current if is_gpu(r.get("card", ""))]
    envs = [e for e in envs if is_gpu(e.get("device", ""))]
    long = long if long and is_gpu(long.get("card", "")) else None
    rows = []
    cube = [r for r in ok(current, scene="cube", method=GOAL_METHOD) if r.get("part") == "cube_wcsph"]
    best = max(cube, key=lambda r: r["steps_per_second"], default=None)
    if best:
        c = short_card(best["card"])
        met = best["steps_per_second"] >= GOAL_CUBE_STEPS
        note = "" if c == "H100" else f" (measured on an {c}; the goal names an H100)"
        rows.append({"goal": "Cube 125k WCSPH >= 7,000 steps/s (H100)",
                     "measured": f"{best['steps_per_second']:,.0f} steps/s at {best['particles']:,} particles, "
                                 f"`{base_variant(best)}`, {c}{note}",
                     "met": "yes" if met else f"no ({best['steps_per_second'] / GOAL_CUBE_STEPS:.2f}x of it)"})
    else:
        rows.append({"goal": "Cube 125k WCSPH >= 7,000 steps/s (H100)", "measured": "not measured on a GPU",
                     "met": "-"})
    large = [r for r in ok(current)
             if r["particles"] >= 1_000_000 and r.get("part", "").startswith(("scaling", "cube"))]
    bl = max(large, key=lambda r: r["particle_steps_per_second"], default=None)
    rows.append({"goal": ">= 1.5 G particle-steps/s at >= 1M particles",
                 "measured": (f"{bl['particle_steps_per_second'] / 1e9:.3f} G at {bl['particles']:,} particles "
                              f"(Cube WCSPH `{base_variant(bl)}`, {short_card(bl['card'])})")
                 if bl else "not measured on a GPU",
                 "met": ("yes" if bl["particle_steps_per_second"] >= GOAL_LARGE_PSTEPS else "no") if bl else "-"})
    sph2 = ok(current, scene="spheric2")
    b2 = max(sph2, key=lambda r: r["particle_steps_per_second"], default=None)
    p = next((r for r in peers() if r["dp_m"] == "0.0100"), None)
    if b2 and p:
        ds, tn = float(p["dualsphysics_ms_per_step"]), float(p["tnlsph_ms_per_step"])
        ms = 1e3 / b2["steps_per_second"]
        g = b2["particle_steps_per_second"] / 1e9
        dsg, tng = float(p["dualsphysics_Gparticle_steps_per_s"]), float(p["tnlsph_Gparticle_steps_per_s"])
        rows.append({"goal": "SPHERIC Test 2 faster than DualSPHysics 0.36 G / TNL-SPH 0.42 G particle-steps/s (H100)",
                     "measured": f"{g:.3f} G fluid particle-steps/s, {ms:.2f} ms/step at {b2['particles']:,} fluid "
                                 f"particles (`{base_variant(b2)}`, {short_card(b2['card'])}); peers "
                                 f"{ds:.2f} / {tn:.2f} ms/step",
                     "met": ("yes" if g > tng and ms < tn else ("against DualSPHysics only" if g > dsg and ms < ds
                                                                 else "no"))})
    else:
        rows.append({"goal": "SPHERIC Test 2 faster than DualSPHysics / TNL-SPH", "measured": "not measured on a GPU",
                     "met": "-"})
    for scene in ("waterfall", "bunny"):
        rs = ok(current, scene=scene)
        if rs:
            r = rs[0]
            f = float(fmt_record(r)["frames/s"])
            cap = "captured" if r.get("captured") else "uncaptured"
            rows.append({"goal": f"{scene.capitalize()} >= 60 frames/s",
                         "measured": f"{f:.1f} frames/s ({r['particles']:,} particles, {r['method'].upper()}, {cap}, "
                                     f"{short_card(r['card'])})", "met": "yes" if f >= GOAL_FPS else "no"})
        else:
            rows.append({"goal": f"{scene.capitalize()} >= 60 frames/s", "measured": "not measured on a GPU",
                         "met": "-"})
    e1024 = [e for e in envs if int(e["worlds"]) == 1024]
    if e1024:
        txt = ", ".join(f"{e['task']} {float(e['env_steps_per_s']):,.0f}" for e in e1024)
        met = all(float(e["env_steps_per_s"]) >= GOAL_ENV_STEPS for e in e1024)
        rows.append({"goal": ">= 20,000 env-steps/s at 1,024 worlds",
                     "measured": f"{txt} env-steps/s ({short_card(e1024[0]['device'])})",
                     "met": "yes" if met else ("some tasks" if any(float(e["env_steps_per_s"]) >= GOAL_ENV_STEPS
                                                                  for e in e1024) else "no")})
    else:
        rows.append({"goal": ">= 20,000 env-steps/s at 1,024 worlds", "measured": "not measured on a GPU", "met": "-"})
    if long:
        if "failure" in long:
            m = f"failed after {long.get('substeps', 0):,} substeps: {long['failure'][:80]}"
        else:
            m = (f"{long.get('substeps', 0):,} substeps ({long.get('stopped')}), particle count unchanged: "
                 f"{long.get('particle_count_unchanged')}, {short_card(long['card'])}")
        rows.append({"goal": "Cube 1e5 substeps, particle count unchanged, no divergence", "measured": m,
                     "met": "yes" if long.get("substeps", 0) >= 100_000 and long.get("particle_count_unchanged")
                     else ("partly (fewer substeps)" if long.get("particle_count_unchanged") else "no")})
    else:
        rows.append({"goal": "Cube 1e5 substeps, particle count unchanged, no divergence",
                     "measured": "not measured on a GPU", "met": "-"})
    return format_table(rows, ["goal", "measured", "met"])


def tables(res: list[dict]) -> str:
    current = [r for f in res for r in f["records"]]
    long = next((f["long"] for f in res if f["long"]), None)
    envs = [e for f in res for e in f["envs"]]
    out = ["### Goals", "", goals(current, long, envs), ""]
    for f in res:
        out += [f"Results folder `{f['folder']}` ({f['card'] or 'card unknown'}"
                + (f", code at commit {f['commit'][:10]}" if f.get("commit") else "") + "); parts:", ""]
        out += [f"- `{s}`" for s in f["status"]] + [""]
    cube = [r for r in current if r.get("scene") == "cube" and r.get("part", "").startswith("cube_")]
    order = {"wcsph": 0, "dfsph": 1, "pcisph": 2}
    cube.sort(key=lambda r: (order.get(r.get("method"), 9), r.get("variant", "")))
    if cube:
        out += ["### Cube, every method and neighbour variant (125k particles on a GPU)", "",
                format_table([fmt_record(r) for r in cube], COLS), "",
                f"Command (per method): `{cube[0]['command']}`", ""]
    prof = [r for r in cube if r.get("kernels") and "failure" not in r]
    wc = [r for r in prof if r["method"] == GOAL_METHOD]
    if wc:
        r = max(wc, key=lambda r: r["steps_per_second"])
        rows = roofline_rows(r)
        out += [f"### Roofline of the Cube's WCSPH substep (`{base_variant(r)}`, {short_card(r['card'])}, "
                f"peak {PEAK_BANDWIDTH.get(short_card(r['card']), 0) / 1e12:.2f} TB/s)", "",
                "Measured: Warp's activity timing of 3 uncaptured frames (CUDA events around each launch, so "
                "a little above the captured step's time). Bytes: the least each kernel must move (its own "
                "per-particle inputs and outputs once, neighbours' data from cache: "
                "`sphere_newton.bench.performance.KERNEL_BYTES`); '-' where no floor is written down.", "",
                format_table(rows, ["kernel", "launches/substep", "ms/substep", "share", "bytes/substep (floor)",
                                    "achieved", "of peak"]), ""]
    for r in prof:
        if r in wc and r is max(wc, key=lambda r: r["steps_per_second"]):
            continue
        top = [{"kernel": k["kernel"].replace("forward kernel ", "")[:60], "ms/substep": f"{k['ms_per_substep']:.4f}",
                "launches/substep": f"{k['launches_per_substep']:.2f}"} for k in r["kernels"][:8]]
        total = sum(k["ms_per_substep"] for k in r["kernels"])
        out += [f"<details><summary>Kernels, {r['method'].upper()} `{base_variant(r)}` ({short_card(r['card'])}), "
                f"{total:.3f} ms per substep</summary>", "", format_table(top, ["kernel", "ms/substep",
                                                                              "launches/substep"]), "",
                "</details>", ""]
    scaling = sorted([r for r in current if r.get("part", "").startswith("scaling")], key=lambda r: r["particles"])
    if scaling:
        out += ["### Scaling (Cube, WCSPH, best variant of the 125k runs, graph-captured)", "",
                format_table([fmt_record(r) for r in scaling], COLS), "",
                f"Commands: `{scaling[0]['command']}`; `{scaling[-1]['command']}`", ""]
    if long:
        keys = ["card", "particles", "variant", "captured", "substeps", "stopped", "wall_seconds", "steps_per_second",
                "sim_time", "particles_lost", "finite_particles_start", "finite_particles_end",
                "particle_count_unchanged", "max_speed", "max_density_ratio", "failure"]
        row = {k: long.get(k) for k in keys if k in long}
        if "card" in row:
            row["card"] = short_card(row["card"])
        out += ["### Long run (Cube, WCSPH, up to 1e5 substeps; 125k particles on a GPU)", "",
                format_table([row], list(row)), "",
                f"Command: `{long.get('command', '')}`", ""]
    sph2 = [r for r in current if r.get("scene") == "spheric2"]
    if sph2:
        out += ["### SPHERIC Test 2 at the peers' spacing, beside the peers on an H100", "",
                format_table([fmt_record(r) for r in sph2], COLS), "", f"Command: `{sph2[0]['command']}`", ""]
        p = next((r for r in peers() if r["dp_m"] == "0.0100"), None)
        if p:
            nt, nf = int(p["N_total"]), int(p["N_fluid"])
            prow = []
            for code, key in (("DualSPHysics 5.4", "dualsphysics_ms_per_step"), ("TNL-SPH", "tnlsph_ms_per_step")):
                ms = float(p[key])
                prow.append({"code": f"{code} (H100, published)", "fluid particles": f"{nf:,}",
                             "all particles": f"{nt:,} (DBC walls)", "neighbours": "~268", "ms/step": f"{ms:.2f}",
                             "G particle-steps/s (all)": f"{nt / ms / 1e6:.3f}",
                             "G fluid particle-steps/s": f"{nf / ms / 1e6:.3f}"})
            for s in ok(sph2):
                prow.append({"code": f"sphere-newton `{base_variant(s)}` ({short_card(s['card'])})",
                             "fluid particles": f"{s['particles']:,}", "all particles": "(walls are a continuum)",
                             "neighbours": f"{s['neighbours_mean']:.0f}",
                             "ms/step": f"{1e3 / s['steps_per_second']:.2f}",
                             "G particle-steps/s (all)": f"{s['particle_steps_per_second'] / 1e9:.3f}",
                             "G fluid particle-steps/s": f"{s['particle_steps_per_second'] / 1e9:.3f}"})
            out += ["Peers at dp = 0.01 m (../shared/validation_data/perf_sph_benchmarks_H100_spheric_test2.csv; "
                    "their counts include the wall particles, ours has none to count):", "",
                    format_table(prow, list(prow[0])), ""]
    seeds = [r for r in current if r.get("scene") in ("waterfall", "bunny")]
    if seeds:
        cols = ["card", "scene", "method", "variant", "captured", "particles", "steps/s", "steps/frame", "frames/s"]
        out += ["### Waterfall and Bunny at seed size", "", format_table([fmt_record(r) for r in seeds], cols), ""]
        refused = {r["scene"]: r["capture_refused"] for r in seeds if r.get("capture_refused")}
        for scene, why in refused.items():
            out += [f"- {scene}: run uncaptured, the stepper refuses capture: \"{why}\""]
        out += ["", f"Command: `{seeds[0]['command']}`", ""]
    if envs:
        rows = [{"card": short_card(e["device"]), "task": e["task"], "worlds": e["worlds"],
                 "env-steps/s": f"{float(e['env_steps_per_s']):,.0f}", "build [s]": e.get("build_s", ""),
                 "fluid particles/world": e.get("fluid_particles_per_world", ""), "substeps": e.get("substeps", ""),
                 "diverged worlds": e.get("diverged_worlds", "")} for e in envs]
        out += ["### Env throughput (benchmarks/bench_envs.py, 10 timed random-action steps)", "",
                format_table(rows, list(rows[0])), ""]
    cloth = next((f["cloth"] for f in res if f["cloth"]), "")
    if cloth:
        card = next((short_card(f["card"]) for f in res if f["cloth"]), "")
        out += [f"### Cloth solvers, hanging cloth and drape ({card}, benchmarks/bench_cloth.py)", "", cloth.strip(),
                ""]
    return "\n".join(out)


def plot_scaling(current: list[dict], path: Path) -> bool:
    plt = _pyplot()
    scaling = sorted([r for r in ok(current) if r.get("part", "").startswith("scaling") and is_gpu(r["card"])],
                     key=lambda r: r["particles"])
    if plt is None or len(scaling) < 2:  # a GPU curve only (a CPU smoke run draws none)
        return False
    fig, ax = plt.subplots(figsize=(6.5, 4.2))
    ax.plot([r["particles"] for r in scaling], [r["particle_steps_per_second"] / 1e9 for r in scaling], "o-",
            label=f"Cube WCSPH {base_variant(scaling[0])} ({short_card(scaling[0]['card'])}, "
                  f"~{scaling[-1]['neighbours_mean']:.0f} neighbours)")
    p = peers()
    if p:
        ax.plot([int(r["N_total"]) for r in p], [float(r["dualsphysics_Gparticle_steps_per_s"]) for r in p], "s--",
                label="DualSPHysics, SPHERIC Test 2 (H100, ~268 neighbours)")
        ax.plot([int(r["N_total"]) for r in p], [float(r["tnlsph_Gparticle_steps_per_s"]) for r in p], "^--",
                label="TNL-SPH, SPHERIC Test 2 (H100)")
    for s in ok(current, scene="spheric2"):
        ax.plot([s["particles"]], [s["particle_steps_per_second"] / 1e9], "k*", ms=10,
                label=f"ours, SPHERIC Test 2 {base_variant(s)} ({short_card(s['card'])})")
    ax.axhline(GOAL_LARGE_PSTEPS / 1e9, color="gray", ls=":", lw=1, label="goal 1.5 G at >= 1M")
    ax.set_xscale("log")
    ax.set_xlabel("particles")
    ax.set_ylabel("G particle-steps / s")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return True


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folders", nargs="+", help="result folders of benchmarks/gpu_all.sh (results.tgz unpacked)")
    ap.add_argument("--docs", default="docs")
    args = ap.parse_args(argv)
    docs = Path(args.docs)
    res = [load_folder(Path(f)) for f in args.folders]
    current = [r for f in res for r in f["records"]]
    if res and any(f["long"] for f in res):
        for f in res:
            if f["long"]:
                current.append({**f["long"], "scene": f["long"].get("scene", "cube"), "part": "long",
                                "source": f["folder"], "status": "current", "kind": "long_run"})
    path = docs / "performance.json"
    sources = {f["folder"] for f in res}
    old = json.loads(path.read_text()) if path.exists() else []
    older = [dict(r, status="older code") for r in old if r.get("source") not in sources]
    path.write_text(json.dumps(current + older, indent=1, default=str) + "\n")
    md = docs / "performance.md"
    text = md.read_text() if md.exists() else "# Performance\n"
    body = tables(res)
    block = f"{BEGIN}\n<!-- generated: python benchmarks/perf_report.py {' '.join(args.folders)} -->\n\n{body}\n{END}"
    if BEGIN in text:
        text = text[: text.index(BEGIN)] + block + text[text.index(END) + len(END):]
    else:
        text += "\n" + block + "\n"
    md.write_text(text)
    plot_scaling(current, docs / "performance_scaling.png")
    print(body)
    return 0


if __name__ == "__main__":
    sys.exit(main())

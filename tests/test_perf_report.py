# SPDX-License-Identifier: Apache-2.0
"""benchmarks/perf_report.py: docs/performance.md's block and docs/performance.json from a gpu_all.sh folder."""

import importlib.util
import json
from pathlib import Path

SPEC = importlib.util.spec_from_file_location(
    "perf_report", Path(__file__).resolve().parents[1] / "benchmarks" / "perf_report.py")
perf_report = importlib.util.module_from_spec(SPEC)
SPEC.loader.exec_module(perf_report)


def record(**kw):
    r = {"card": "NVIDIA H100 80GB HBM3", "scene": "cube", "method": "wcsph", "variant": "cells+graph",
         "captured": True, "particles": 125_000, "neighbours_mean": 27.0, "frames": 10, "substeps": 2000,
         "substeps_per_frame": 200.0, "frames_per_second": 40.0, "steps_per_second": 8000.0,
         "particle_steps_per_second": 1.0e9, "bytes_per_particle": 660.0,
         "command": "sphere-newton bench performance",
         "roofline": {"bytes_per_substep": 31.5e6}}
    r.update(kw)
    return r


def test_report_from_a_result_folder(tmp_path):
    res = tmp_path / "gpu" / "run"
    (res / "cube_wcsph").mkdir(parents=True)
    (res / "scaling_large").mkdir()
    (res / "card.txt").write_text("NVIDIA H100 80GB HBM3, 81559 MiB, 580\ncommit abcdef0123 msg\n")
    (res / "status.txt").write_text("cube_wcsph rc=0 wall=60s timeout=90s\n")
    kernels = [{"kernel": "forward kernel compute_density", "ms_per_substep": 0.05, "launches_per_substep": 1.0},
               {"kernel": "forward kernel cell_keys", "ms_per_substep": 0.01, "launches_per_substep": 1.0}]
    (res / "cube_wcsph" / "performance.json").write_text(json.dumps([record(kernels=kernels)]))
    (res / "scaling_large" / "performance.json").write_text(json.dumps(
        [record(particles=1_000_000, steps_per_second=1000.0, particle_steps_per_second=1.0e9)]))
    docs = tmp_path / "docs"
    docs.mkdir()
    block = "<!-- perf_report:begin -->\n<!-- perf_report:end -->"
    (docs / "performance.md").write_text(f"# Performance\n\n{block}\n\nkept\n")
    (docs / "performance.json").write_text(json.dumps([{"card": "NVIDIA H200", "steps_per_second": 711.0}]))
    assert perf_report.main([str(res), "--docs", str(docs)]) == 0
    md = (docs / "performance.md").read_text()
    assert "8,000 steps/s at 125,000 particles, `cells`, H100 | yes" in md  # the 7,000 steps/s goal
    assert "1.000 G at 1,000,000 particles" in md and "| no |" in md  # the 1.5 G goal, not met
    assert "compute_density" in md and "of peak" in md  # the roofline table
    assert md.endswith("kept\n")  # the hand-written text around the block stays
    records = json.loads((docs / "performance.json").read_text())
    assert [r["status"] for r in records] == ["current", "current", "older code"]

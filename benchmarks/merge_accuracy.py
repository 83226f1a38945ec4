# SPDX-License-Identifier: Apache-2.0
"""Merge accuracy runs measured elsewhere (e.g. the GPU machine's ``sphere-newton bench accuracy --out DIR``)
into docs/accuracy.{json,csv}, the package's copy of the front, and the Pareto plot.

    python benchmarks/merge_accuracy.py path/to/accuracy.json [more.json ...]

Runs of a card, case and method already in docs/ are replaced by the merged file's runs of that card, case and
method (so a re-run of one case or one method keeps the others' runs).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sphere_newton.bench import report  # noqa: E402
from sphere_newton.bench.accuracy import CSV_FIELDS, add_seconds_per_T, mark_pareto  # noqa: E402
from sphere_newton.scene.front import FRONT_CSV  # noqa: E402

DOCS = Path(__file__).resolve().parents[1] / "docs"


def main(paths: list[str]) -> int:
    path = DOCS / "accuracy.json"
    records = json.loads(path.read_text()) if path.exists() else []
    for p in paths:
        new = json.loads(Path(p).read_text())
        keys = {(r["card"], r["case"], r["method"]) for r in new}
        records = [r for r in records if (r["card"], r["case"], r["method"]) not in keys] + new
    add_seconds_per_T(records)
    mark_pareto(records)
    fields = [*CSV_FIELDS, "command"]
    report.write_json(path, records)
    report.write_csv(DOCS / "accuracy.csv", records, fields)
    report.write_csv(FRONT_CSV, records, fields)
    report.plot_pareto(records, DOCS / "accuracy_pareto.png")
    print(report.format_table(records, ["card", "case", "method", "particles", "error", "seconds_per_sim_second",
                                        "seconds_per_T", "pareto"]))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

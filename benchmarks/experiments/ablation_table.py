"""Table 3 at cpu scale beside the paper's: results/ablations-cpu.json and .md.

Reads the sweep's cells (RESULTS/suite/ENV-RECIPE-cpu-sSEED.json, benchmarks/experiments/sweep.py)
and the reference row from the suite's own cells (results/suite/ENV-cpu-sSEED.json).
Per recipe and column: the mean and population std over training seeds, the number of
seeds, and a dagger where the std exceeds 15 SR (the paper's collapse mark).

    python benchmarks/experiments/ablation_table.py [--sweep benchmarks/experiments/ablations.yaml]
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: _timing
import sweep  # noqa: E402
from _timing import write_result  # noqa: E402

from qantara import atomic  # noqa: E402

# (env, paradigm) columns of the paper's Table 3
COLUMNS = [("pusht", "cem"), ("cube", "cem"), ("reacher", "cem")]
COLUMNS += [("pusht", "bc"), ("pusht", "video_inverse")]
PAPER = {  # mean, pop-std over 3 train seeds (Table 3)
    "reference": [(90.1, 1.1), (93.7, 0.7), (80.9, 1.8), (82.1, 1.0), (83.2, 0.6)],
    "uniform5": [(53.3, 9.6), (86.9, 1.0), (57.5, 6.9), (81.6, 1.0), (49.7, 1.3)],
    "drop-policy": [(27.2, 32.5), (89.9, 4.5), (82.3, 4.0), (20.4, 21.3), (21.7, 22.9)],
    "drop-inverse": [(69.1, 23.7), (89.9, 0.9), (78.9, 2.2), (65.5, 25.6), (35.3, 15.7)],
    "drop-video": [(87.3, 1.7), (93.7, 0.2), (80.1, 1.7), (81.6, 1.2), (81.6, 0.3)],
    "drop-joint": [(61.7, 41.1), (91.2, 2.3), (76.7, 2.2), (56.7, 38.1), (56.8, 37.3)],
    "fwd-policy": [(88.5, 1.4), (91.9, 0.2), (76.4, 0.6), (82.3, 0.8), (7.5, 1.5)],
    "video-inverse": [(10.4, 7.7), (67.9, 4.8), (26.3, 2.2), (20.5, 9.2), (37.6, 22.4)],
    "forward-only": [(62.0, 33.9), (76.3, 7.6), (56.0, 23.4), (2.4, 0.0), (2.0, 0.0)],
}
COLLAPSE_STD = 15.0


def _cell(files: list[Path], paradigm: str) -> dict | None:
    rates = []
    for f in files:
        doc = json.loads(f.read_text())
        if paradigm in doc.get("paradigms", {}):
            rates.append(doc["paradigms"][paradigm]["success_rate"])
    if not rates:
        return None
    return {"mean": float(np.mean(rates)), "std": float(np.std(rates)), "seeds": len(rates)}


def table(doc: dict, suite: Path) -> dict:
    ablations = Path(doc.get("results", "results/experiments/ablations")) / "suite"
    rows = {}
    for recipe in ["reference", *doc["recipes"]]:
        row = []
        for env, paradigm in COLUMNS:
            if recipe == "reference":
                pattern = re.compile(rf"^{env}-cpu-s\d+\.json$")
                files = [
                    f for f in sorted(suite.glob(f"{env}-cpu-s*.json")) if pattern.match(f.name)
                ]
            else:
                files = sorted(ablations.glob(f"{env}-{recipe}-cpu-s*.json"))
            row.append(_cell(files, paradigm))
        rows[recipe] = row
    return rows


def markdown(rows: dict) -> str:
    def fmt(c):
        if c is None:
            return "not run"
        mark = "+" if c["std"] > COLLAPSE_STD else ""
        return f"{c['mean']:.1f} +- {c['std']:.1f}{mark} ({c['seeds']})"

    head = " | ".join(f"{e} {p}" for e, p in COLUMNS)
    lines = [
        "Table 3 layout at cpu scale: SR % mean +- population std over training seeds "
        "(seeds in brackets; + marks std > 15, the paper's collapse), paper beside it",
        "",
        f"| recipe | {head} |",
        "|---|" + "---|" * len(COLUMNS),
    ]
    for recipe, row in rows.items():
        paper = PAPER.get(recipe)
        cells = []
        for i, c in enumerate(row):
            ref = "-" if paper is None else f"{paper[i][0]:.1f} +- {paper[i][1]:.1f}"
            cells.append(f"{fmt(c)} / paper {ref}")
        lines.append(f"| {recipe} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sweep", type=Path, default=Path("benchmarks/experiments/ablations.yaml"))
    ap.add_argument("--suite", type=Path, default=Path("results/suite"))
    ap.add_argument("--out", type=Path, default=Path("results/ablations-cpu.json"))
    args = ap.parse_args()
    doc = sweep.load(args.sweep)
    rows = table(doc, args.suite)
    write_result(
        args.out,
        {
            "command": "python benchmarks/experiments/ablation_table.py " + " ".join(sys.argv[1:]),
            "columns": [f"{e}/{p}" for e, p in COLUMNS],
            "rows": rows,
            "paper": PAPER,
        },
    )
    atomic.write_text(args.out.with_suffix(".md"), markdown(rows))


if __name__ == "__main__":
    main()

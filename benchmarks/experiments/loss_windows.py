"""Mean of logged training terms over step windows, for every run's metrics file in the
given folders: where two runs' losses part, or whether a run ends inside other runs' spread.

    python benchmarks/experiments/loss_windows.py --column sigreg --windows 1500:2500 4500:5000 \
        --out results/experiments/loss-windows.json
    python benchmarks/experiments/loss_windows.py --suite results/suite \
        results/experiments/validation --column loss loss_z loss_a sigreg --windows 4500:5000 \
        --out results/experiments/loss-windows-final.json

The file gives runs -> column -> window -> mean.
"""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: _timing
from _timing import write_result  # noqa: E402

from qantara.report.tables import window_means  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--suite", nargs="+", default=["results/suite"], help="folders of runs")
    ap.add_argument("--column", nargs="+", default=["sigreg"])
    ap.add_argument("--windows", nargs="+", default=["1500:2500", "4500:5000"])
    ap.add_argument("--out", required=True)
    a = ap.parse_args()
    windows = [tuple(int(x) for x in w.split(":")) for w in a.windows]
    files = sorted(p for folder in a.suite for p in Path(folder).glob("*-metrics.csv"))
    runs = {
        p.name.removesuffix("-metrics.csv"): {c: window_means(p, c, windows) for c in a.column}
        for p in files
    }
    doc = {
        "command": "python benchmarks/experiments/loss_windows.py " + shlex.join(sys.argv[1:]),
        "columns": a.column,
        "runs": runs,
    }
    write_result(a.out, doc)


if __name__ == "__main__":
    main()

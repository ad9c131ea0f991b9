"""Mean of a logged training term over step windows, for every suite run's metrics file:
where two runs' losses part (README, Reacher seeds).

    python benchmarks/experiments/loss_windows.py --column sigreg --windows 1500:2500 4500:5000 \
        --out results/experiments/loss-windows.json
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
    ap.add_argument("--suite", default="results/suite")
    ap.add_argument("--column", default="sigreg")
    ap.add_argument("--windows", nargs="+", default=["1500:2500", "4500:5000"])
    ap.add_argument("--out", required=True)
    a = ap.parse_args()
    windows = [tuple(int(x) for x in w.split(":")) for w in a.windows]
    runs = {
        p.name.removesuffix("-metrics.csv"): window_means(p, a.column, windows)
        for p in sorted(Path(a.suite).glob("*-metrics.csv"))
    }
    doc = {
        "command": "python benchmarks/experiments/loss_windows.py " + shlex.join(sys.argv[1:]),
        "column": a.column,
        "runs": runs,
    }
    write_result(a.out, doc)


if __name__ == "__main__":
    main()

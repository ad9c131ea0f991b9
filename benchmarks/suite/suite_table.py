"""The cpu-scale suite table: every results/suite/ENV-cpu-sSEED.json in one file.

    python benchmarks/suite/suite_table.py [--suite results/suite] [--out results/suite-cpu.json]
        [--readme README.md]   # also replace the README's copy, between its two markers

Per environment and paradigm: the mean over training seeds of each run's success rate
(each run's own rate is already the mean over its 3 eval seeds x 50 episodes), the
population std over training seeds, and the per-seed rates. The Markdown beside it shows
the paper's two layouts (Table 1: CEM per env; Table 2: three paradigms from one
checkpoint) with the paper's full-scale numbers and this project's cpu-scale targets.
"""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: _timing
from _timing import write_result  # noqa: E402

from qantara.report.tables import PAPER, TARGET, collect, markdown, splice  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--suite", default="results/suite")
    ap.add_argument("--out", default="results/suite-cpu.json")
    ap.add_argument("--readme", help="a Markdown file whose marked block gets the table")
    args = ap.parse_args()
    envs = collect(Path(args.suite))
    doc = {
        "command": "python benchmarks/suite/suite_table.py " + shlex.join(sys.argv[1:]),
        "commands": {
            "runs": "bash benchmarks/suite/suite_run.sh ENV SEED [STEPS]",
            "table": "python benchmarks/suite/suite_table.py",
        },
        "envs": envs,
        "paper": PAPER,
        "targets_cpu": TARGET,
    }
    write_result(args.out, doc)
    table = markdown(envs)
    Path(args.out).with_suffix(".md").write_text(table)
    if args.readme:
        readme = Path(args.readme)
        tmp = readme.with_name(readme.name + ".tmp")
        tmp.write_text(splice(readme.read_text(), table))
        tmp.replace(readme)


if __name__ == "__main__":
    main()

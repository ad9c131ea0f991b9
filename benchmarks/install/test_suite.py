"""Time the CI entry point (ruff + the test suite) and write results/install/test-suite.json.

python benchmarks/install/test_suite.py [--out results/install/test-suite.json]
"""

from __future__ import annotations

import argparse
import re
import resource
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: _timing
from _timing import write_result  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default="results/install/test-suite.json")
    args = ap.parse_args()
    t0 = time.perf_counter()
    proc = subprocess.run(
        ["bash", ".ci/run"], capture_output=True, text=True, cwd=Path(__file__).parents[2]
    )
    wall = time.perf_counter() - t0
    out = proc.stdout + proc.stderr
    print(out[-3000:])
    counts = {k: int(n) for n, k in re.findall(r"(\d+) (passed|failed|error)", out)}
    secs = re.findall(r"in ([\d.]+)s", out)
    doc = {
        "command": (
            "python benchmarks/install/test_suite.py  # runs bash .ci/run; .venv already installed"
        ),
        "returncode": proc.returncode,
        "tests_passed": counts.get("passed", 0),
        "tests_failed": counts.get("failed", 0) + counts.get("error", 0),
        "pytest_seconds": float(secs[-1]) if secs else None,
        "wall_seconds_including_ruff": wall,
        "max_rss_kib_of_children": resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss,
        # pytest's short summary and each failure's last lines, when something failed
        "failures": re.findall(r"^(?:FAILED|ERROR) .*$", out, re.M),
        "failure_details": re.findall(r"^E  .*$", out, re.M)[:40],
    }
    write_result(args.out, doc)


if __name__ == "__main__":
    main()

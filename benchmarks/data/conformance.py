"""Our environments against stable-worldmodel's own code: results/data/conformance.json.

The figures tests/test_conformance.py asserts, at 100 sequences x 100 steps per
environment: max and median state divergence, sequences diverging past 1e-3 and
their median first step, success-flag mismatches, frame mean absolute difference
at 224 px and 64 px (Cube's frames on every 10th sequence: 0.3 s a frame).

    python benchmarks/data/conformance.py [--sequences 100] [--out results/data/conformance.json]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: _timing
from _timing import write_result  # noqa: E402

from qantara.envs import conformance


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sequences", type=int, default=100)
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--envs", nargs="+", default=list(conformance.ENVS))
    ap.add_argument("--out", default="results/data/conformance.json")
    args = ap.parse_args()
    envs = {}
    for name in args.envs:
        t0 = time.perf_counter()
        every = 10 if name == "cube" else 1
        seqs = conformance.run(
            name, args.sequences, args.steps, seed=1, frames_every=every, progress=True
        )
        envs[name] = {**conformance.summary(seqs), "seconds": time.perf_counter() - t0}
    ok = all(
        e["max_state_divergence"] <= 1e-3
        and e["success_mismatches"] == 0
        and max(e["frame_mean_abs_diff_max"].values()) < 2.0
        for e in envs.values()
    )
    doc = {
        "what": "our envs against stable-worldmodel 0.1.1's env code: same starts, same actions",
        "command": "python benchmarks/data/conformance.py " + " ".join(sys.argv[1:]),
        "oracle": str(conformance.root()),
        "thresholds": {"state": 1e-3, "success_mismatches": 0, "frame_mean_abs_diff": 2.0},
        "all_within_thresholds": ok,
        "kinds": {k: list(v) for k, v in conformance.KINDS.items()},
        "envs": envs,
    }
    write_result(args.out, doc)


if __name__ == "__main__":
    main()

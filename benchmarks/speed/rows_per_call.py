"""Rows per predictor call for lockstep CEM on a CPU: one big call vs cache-sized chunks.

50 episodes x 300 candidates = 15,000 rollout rows per CEM iteration, cached
rollout, the predictor in the given precision, random weights; `rows` caps the
rows of one predictor call (the policy uses CPU_ROWS_PER_CALL on a CPU).

    python benchmarks/speed/rows_per_call.py [--rows 3000 15000] \
        [--out results/speed/rows-per-call.json]
"""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: _timing
sys.path.insert(0, str(Path(__file__).resolve().parent))  # its group's scripts
from _timing import median_seconds, write_result  # noqa: E402
from planning import cem_iteration  # noqa: E402

from qantara.infer import policy as policy_mod  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--preset", default="cpu")
    ap.add_argument("--episodes", type=int, default=50)
    ap.add_argument("--rows", type=int, nargs="+", default=[3000, 15000])
    ap.add_argument("--precision", default="bf16", choices=["fp32", "bf16"])
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--out", default="results/speed/rows-per-call.json")
    args = ap.parse_args()
    call, _, plan = cem_iteration(args.preset, args.episodes, args.precision)
    rows = {}
    for r in args.rows:
        policy_mod.CPU_ROWS_PER_CALL = r
        rows[str(r)] = 1000 * median_seconds(call, args.repeats)
        print(f"{r} rows per call: {rows[str(r)]:.0f} ms per CEM iteration", flush=True)
    doc = {
        "command": "python benchmarks/speed/rows_per_call.py " + shlex.join(sys.argv[1:]),
        "preset": args.preset,
        "episodes": args.episodes,
        "candidates": plan.candidates,
        "precision": args.precision,
        "torch_threads": torch.get_num_threads(),
        "cem_iteration_ms_by_rows_per_call": rows,
    }
    write_result(args.out, doc)


if __name__ == "__main__":
    main()

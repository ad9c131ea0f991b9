"""Does torch.compile pay for CPU planning? One cached CEM iteration, eager vs compiled.

Each predictor block's forward is compiled (inductor, dynamic shapes: the number
of cached keys changes along the horizon); the first call's compile time is
reported apart. Random weights, one episode, 300 candidates.

    python benchmarks/compile_cpu.py [--preset cpu] [--out results/compile-cpu.json]
"""

from __future__ import annotations

import argparse
import shlex
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).parent))
from _timing import median_seconds, write_result  # noqa: E402
from planning import cem_iteration  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--preset", default="cpu")
    ap.add_argument("--precision", default="fp32", choices=["fp32", "bf16"])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", default="results/compile-cpu.json")
    args = ap.parse_args()
    call, pred, _ = cem_iteration(args.preset, 1, args.precision)
    eager = 1000 * median_seconds(call, args.repeats)
    for blk in pred.blocks:
        blk.forward = torch.compile(blk.forward, dynamic=True)
    t0 = time.perf_counter()
    call()  # compiles
    first = time.perf_counter() - t0
    compiled = 1000 * median_seconds(call, args.repeats)
    doc = {
        "command": "python benchmarks/compile_cpu.py " + shlex.join(sys.argv[1:]),
        "preset": args.preset,
        "precision": args.precision,
        "eager_ms": eager,
        "compiled_ms": compiled,
        "compiled_over_eager": compiled / eager,
        "first_call_with_compile_s": first,
    }
    write_result(args.out, doc)


if __name__ == "__main__":
    main()

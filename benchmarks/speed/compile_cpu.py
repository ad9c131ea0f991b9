"""Does `plan.compile` pay for CPU planning, and what does its on-disk cache save?

One cached CEM iteration (random weights, one episode, the preset's candidates), eager
against `infer.compiled` (the predictor's blocks through inductor), in two fresh
processes that share one empty cache directory: the first ("cold") compiles, the second
("warm") finds the code on disk and only re-traces. Each process reports its first
compiled call apart, then times eager and compiled interleaved repeat by repeat (this
host's speed drifts), and how far the compiled plan's tokens are from the eager ones.

    python benchmarks/speed/compile_cpu.py [--presets cpu paper] [--repeats 5] \
        [--out results/speed/compile-cpu.json]
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: _timing
sys.path.insert(0, str(Path(__file__).resolve().parent))  # its group's scripts
from _timing import interleaved, write_result  # noqa: E402


def worker(preset: str, repeats: int) -> dict:
    """One process: first compiled call, then eager and compiled interleaved."""
    from planning import cem_iteration

    from qantara.infer.compiled import cache_dir, compiled

    calls = {
        "eager": cem_iteration(preset, 1, "fp32")[0],
        "compiled": cem_iteration(preset, 1, "fp32", wrap=compiled)[0],
    }
    t0 = time.perf_counter()
    tokens_compiled = calls["compiled"]()
    first = time.perf_counter() - t0
    tokens_eager = calls["eager"]()
    times = interleaved(calls, repeats)
    return {
        "first_compiled_call_s": first,
        "eager_ms": 1000 * times["eager"]["median_s"],
        "compiled_ms": 1000 * times["compiled"]["median_s"],
        "compiled_over_eager": times["compiled"]["median_s"] / times["eager"]["median_s"],
        "runs_s": {k: v["runs_s"] for k, v in times.items()},
        "tokens_max_abs_diff": (tokens_compiled - tokens_eager).abs().max().item(),
        "cache_dir_files": sum(1 for p in cache_dir().rglob("*") if p.is_file()),
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--presets", nargs="+", default=["cpu", "paper"])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--out", default="results/speed/compile-cpu.json")
    ap.add_argument("--worker", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:  # prints its result as the last line
        print(json.dumps(worker(args.worker, args.repeats)))
        return
    rows = []
    for name in args.presets:
        with tempfile.TemporaryDirectory() as cache:
            row = {"preset": name}
            for phase in ("cold", "warm"):
                env = {**os.environ, "TORCHINDUCTOR_CACHE_DIR": cache}
                cmd = [sys.executable, __file__, "--worker", name, "--repeats", str(args.repeats)]
                out = subprocess.run(cmd, env=env, check=True, capture_output=True, text=True)
                row[phase] = json.loads(out.stdout.strip().splitlines()[-1])
                print(name, phase, {k: v for k, v in row[phase].items() if k != "runs_s"})
            rows.append(row)
    doc = {
        "command": "python benchmarks/speed/compile_cpu.py " + shlex.join(sys.argv[1:]),
        "precision": "fp32",
        "torch_threads": torch.get_num_threads(),
        "presets": rows,
    }
    write_result(args.out, doc)


if __name__ == "__main__":
    main()

"""What this machine's matrix multiply reaches: the ceiling for any GFLOP/s target.

A GFLOP/s target for the paper predictor's training step is a share of this. Whether
that is reachable depends on the CPU (AVX2 / AVX-512 / AMX) and on the shapes: the paper
predictor is 192 wide, so most of its matmuls have one side of 192, which may run below
a large square matmul. This times both in fp32 (and in bf16 where the CPU has bf16
units) at the thread count the training uses, then the paper predictor's forward +
backward itself (`train_throughput.py`'s measurement) in the same run, so that its rate
reads against what this machine can do at all.

    python benchmarks/speed/matmul_ceiling.py --out results/speed/matmul-ceiling.json
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: _timing
sys.path.insert(0, str(Path(__file__).resolve().parent))  # its group's scripts
from _timing import cpu_flags, median_seconds, precisions, write_result  # noqa: E402

# (name, m, k, n): a large square product, then the paper predictor's forward matmuls
# at B = 128 clips x 5 modes x 8 tokens = 5120 rows (width 192, 16 x 64 heads, MLP 2048)
PAPER_ROWS = 5120
SHAPES = (
    ("square_2048", 2048, 2048, 2048),
    ("qkv_192_to_3072", PAPER_ROWS, 192, 3072),
    ("attn_out_1024_to_192", PAPER_ROWS, 1024, 192),
    ("mlp_up_192_to_2048", PAPER_ROWS, 192, 2048),
    ("mlp_down_2048_to_192", PAPER_ROWS, 2048, 192),
)


def time_matmul(m: int, k: int, n: int, dtype: torch.dtype, repeats: int) -> dict:
    g = torch.Generator().manual_seed(0)
    a = torch.randn(m, k, generator=g).to(dtype)
    b = torch.randn(k, n, generator=g).to(dtype)
    out = torch.empty(m, n, dtype=dtype)
    sec = median_seconds(lambda: torch.mm(a, b, out=out), repeats=repeats, warmup=2)
    gflop = 2 * m * k * n / 1e9
    return {"ms": sec * 1e3, "gflop": gflop, "gflop_per_s": gflop / sec}


DTYPES = {"fp32": torch.float32, "bf16": torch.bfloat16}


def measure(shapes, labels: list[str], repeats: int) -> dict:
    rows = {}
    for name, m, k, n in shapes:
        rows[name] = {"m": m, "k": k, "n": n}
        for label in labels:
            rows[name][label] = time_matmul(m, k, n, DTYPES[label], repeats)
    return rows


def predictor_against_ceiling(shapes: dict, labels: list[str], repeats: int) -> dict:
    """The paper predictor's training step in both precisions, each as a share of the best
    matmul rate measured above in the same precision."""
    from train_throughput import paper_predictor

    out = {}
    for precision in labels:
        row = paper_predictor(precision, repeats)
        best = max(shape[precision]["gflop_per_s"] for shape in shapes.values())
        out[precision] = {**row, "share_of_best_matmul": row["gflop_per_s"] / best}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="results/speed/matmul-ceiling.json")
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--threads", type=int, default=2, help="torch threads (training uses 2)")
    ap.add_argument("--scale", type=float, default=1.0, help="shrink every size (tests)")
    ap.add_argument("--bf16", action="store_true", help="time bf16 even without bf16 units")
    ap.add_argument(
        "--predictor-repeats",
        type=int,
        default=3,
        help="repeats of the paper predictor's fwd+bwd (~5-10 s each); 0 leaves it out",
    )
    args = ap.parse_args()
    if not 0 < args.scale <= 1:
        ap.error(f"--scale must be in (0, 1], got {args.scale}")
    torch.set_num_threads(args.threads)
    shapes = [(nm, *(max(1, int(d * args.scale)) for d in dims)) for nm, *dims in SHAPES]
    command = "python benchmarks/speed/matmul_ceiling.py " + " ".join(sys.argv[1:])
    flags = cpu_flags()
    labels = precisions(flags, args.bf16)
    doc = {
        "command": command.strip(),
        "torch_threads": torch.get_num_threads(),
        "cpu_flags": flags,
        "precisions": labels,
        "shapes": measure(shapes, labels, args.repeats),
    }
    if "bf16" not in labels:  # why it is left out: one small product in each precision
        doc["bf16_probe_512"] = {
            label: time_matmul(*(max(1, int(512 * args.scale)),) * 3, DTYPES[label], 1)
            for label in ("fp32", "bf16")
        }
    if args.predictor_repeats > 0:
        doc["paper_predictor"] = predictor_against_ceiling(
            doc["shapes"], labels, args.predictor_repeats
        )
    write_result(args.out, doc)


if __name__ == "__main__":
    main()

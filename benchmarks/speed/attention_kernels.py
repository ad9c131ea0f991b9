"""Which attention kernel trains faster on this machine: the library's fused kernel or
explicit scores with autograd's backward (`train.attention_kernel`), fp32.

    python benchmarks/speed/attention_kernels.py [--repeats 5] \
        [--out results/speed/attention-kernels.json]

Times the paper predictor's training step (B = 128 clips x 5 modes, from latents) and
the cpu preset's full training step with each kernel, interleaved repeat by repeat in
one process (this host's speed drifts by tens of percent over minutes, so two kernels
timed one after the other compare the host as much as the kernels).
"""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: _timing
sys.path.insert(0, str(Path(__file__).resolve().parent))  # its group's scripts
from _timing import interleaved, write_result  # noqa: E402
from train_throughput import _cpu_preset_step, _paper_predictor_step  # noqa: E402

KERNELS = ("explicit", "fused")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--out", default="results/speed/attention-kernels.json")
    args = ap.parse_args()
    doc = {
        "command": "python benchmarks/speed/attention_kernels.py " + shlex.join(sys.argv[1:]),
        "torch_threads": torch.get_num_threads(),
    }
    paper = interleaved({k: _paper_predictor_step("fp32", k)[0] for k in KERNELS}, args.repeats)
    cpu = interleaved({k: _cpu_preset_step("fp32", kernel=k)[0] for k in KERNELS}, 3 * args.repeats)
    for name, row in (("paper_predictor_step", paper), ("cpu_preset_step", cpu)):
        row["explicit_over_fused"] = row["explicit"]["median_s"] / row["fused"]["median_s"]
        doc[name] = row
    write_result(args.out, doc)


if __name__ == "__main__":
    main()

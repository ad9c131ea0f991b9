"""What GroupNorm in fp32 buys bf16 training: the cpu preset's encoder, forward + backward on
one training batch's frames (64 clips x 4 = 256), in fp32, under bf16 autocast with
GroupNorm left in bf16 (CPU autocast's own choice, this code before Float32GroupNorm), and
under bf16 autocast with GroupNorm in fp32 (today's), alternated in one process.

    python benchmarks/speed/groupnorm_autocast.py [--repeats 9] \
        [--out results/speed/groupnorm-autocast.json]

Refused on a CPU without bf16 units (bf16 there is emulated; `--bf16` runs it anyway).
Random pixels: the time does not depend on the values.
"""

from __future__ import annotations

import argparse
import copy
import shlex
import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: _timing
from _timing import bf16_refusal, cpu_flags, interleaved, write_result  # noqa: E402

FRAMES = 256  # batch 64 x 4 frames, the cpu preset's step


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=9)
    ap.add_argument("--out", default="results/speed/groupnorm-autocast.json")
    ap.add_argument("--bf16", action="store_true", help="run even without bf16 units")
    args = ap.parse_args()
    flags = cpu_flags()
    refusal = bf16_refusal(flags, args.bf16)
    if refusal:
        sys.exit(f"groupnorm_autocast.py: {refusal}")
    from qantara.config import preset
    from qantara.model.encoder import Encoder
    from qantara.model.layers import Float32GroupNorm

    torch.manual_seed(0)
    ours = Encoder(preset("cpu").encoder)
    plain = copy.deepcopy(ours)
    for m in plain.modules():
        if isinstance(m, Float32GroupNorm):
            m.__class__ = torch.nn.GroupNorm  # autocast's own: runs in its input's bf16
    px = torch.randint(0, 256, (FRAMES, 64, 64, 3), dtype=torch.uint8)

    def step(enc, bf16):
        def run():
            with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
                z = enc(px)
            z.float().square().mean().backward()

        return run

    variants = {
        "fp32": step(ours, False),
        "bf16, GroupNorm in bf16": step(plain, True),
        "bf16, GroupNorm in fp32": step(ours, True),
    }
    timed = interleaved(variants, args.repeats)
    ms = {k: v["median_s"] * 1e3 for k, v in timed.items()}
    doc = {
        "command": "python benchmarks/speed/groupnorm_autocast.py " + shlex.join(sys.argv[1:]),
        "torch_threads": torch.get_num_threads(),
        "cpu_flags": flags,
        "frames": FRAMES,
        "encoder_fwd_bwd_ms": ms,
        "runs_ms": {k: [t * 1e3 for t in v["runs_s"]] for k, v in timed.items()},
        "fp32_groupnorm_over_bf16_groupnorm": ms["bf16, GroupNorm in fp32"]
        / ms["bf16, GroupNorm in bf16"],
        "bf16_over_fp32": ms["bf16, GroupNorm in fp32"] / ms["fp32"],
    }
    write_result(args.out, doc)


if __name__ == "__main__":
    main()

"""Is there room in the cpu encoder? Each conv of the cpu preset's CNN, forward + backward
on one training batch's frames (64 clips x 4 = 256), against the best `torch.mm` shape of
`matmul_ceiling.py` timed in the same run, and the whole encoder in NCHW against
channels-last, alternated.

    python benchmarks/speed/encoder_layers.py [--repeats 7] \
        [--out results/speed/encoder-layers.json]

Random pixels: the time of a conv does not depend on the values it multiplies.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: _timing
from _timing import interleaved, median_seconds, write_result  # noqa: E402

FRAMES = 256  # batch 64 x 4 frames, the cpu preset's step


def ceiling(path: Path) -> float | None:
    """The best fp32 GFLOP/s of the host's matmul-ceiling file, if it is there."""
    if not path.exists():
        return None
    shapes = json.loads(path.read_text())["shapes"].values()
    return max(s["fp32"]["gflop_per_s"] for s in shapes if "fp32" in s)


def matmul_now(repeats: int) -> float:
    """GFLOP/s of matmul-ceiling's best shape (5120 x 2048 @ 2048 x 192) timed now: this
    host's speed drifts by a third within minutes, so the shares use it, not the file's."""
    a, b = torch.randn(5120, 2048), torch.randn(2048, 192)
    return 2 * 5120 * 2048 * 192 / 1e9 / median_seconds(lambda: a @ b, repeats=repeats, warmup=2)


def conv_rows(encoder, frames: int, repeats: int) -> dict:
    """Each Conv2d of the backbone alone: its input at the size it sees in the step."""
    rows, x = {}, torch.randn(frames, 3, 64, 64)
    for i, layer in enumerate(encoder.backbone.net):
        if isinstance(layer, torch.nn.Conv2d):
            first = i == 0  # the pixels need no gradient, as in the step
            inp = x.detach().requires_grad_(not first)

            def run(layer=layer, inp=inp):
                layer(inp).sum().backward()

            out = layer(x)
            k = layer.kernel_size[0] * layer.kernel_size[1] * layer.in_channels
            passes = 2 if first else 3  # forward, weight grad (, input grad)
            gflop = passes * 2 * out.numel() * k / 1e9
            s = median_seconds(run, repeats=repeats, warmup=2)
            name = f"{i}: {layer.in_channels}->{layer.out_channels} k{layer.kernel_size[0]}"
            name += f" s{layer.stride[0]} at {out.shape[-1]}x{out.shape[-1]}"
            rows[name] = {"ms": s * 1e3, "gflop": gflop, "gflop_per_s": gflop / s}
        with torch.no_grad():
            x = layer(x)
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--ceiling", default="results/speed/matmul-ceiling.json")
    ap.add_argument("--out", default="results/speed/encoder-layers.json")
    args = ap.parse_args()
    from qantara.config import preset
    from qantara.model.encoder import Encoder

    torch.manual_seed(0)
    cfg = preset("cpu")
    nchw, cl = Encoder(cfg.encoder), Encoder(cfg.encoder)
    cl.load_state_dict(nchw.state_dict())
    cl.to(memory_format=torch.channels_last)
    px = torch.randint(0, 256, (FRAMES, 64, 64, 3), dtype=torch.uint8)

    def whole(enc, channels_last):
        def run():
            from qantara.model.encoder import preprocess

            x = preprocess(px, cfg.encoder.image_size)
            if channels_last:
                x = x.contiguous(memory_format=torch.channels_last)
            enc.projector(enc.backbone(x)).sum().backward()

        return run

    variants = {"nchw": whole(nchw, False), "channels_last": whole(cl, True)}
    timed = interleaved(variants, args.repeats)
    before = matmul_now(args.repeats)
    rows = conv_rows(nchw, FRAMES, args.repeats)
    best = (before + matmul_now(args.repeats)) / 2  # around the conv rows
    conv_ms = sum(r["ms"] for r in rows.values())
    conv_gflop = sum(r["gflop"] for r in rows.values())
    for r in rows.values():
        r["share_of_best_matmul"] = r["gflop_per_s"] / best
    doc = {
        "command": "python benchmarks/speed/encoder_layers.py " + shlex.join(sys.argv[1:]),
        "torch_threads": torch.get_num_threads(),
        "precision": "fp32",
        "frames": FRAMES,
        "best_matmul_gflop_per_s": best,
        "best_matmul_in_ceiling_file": ceiling(Path(args.ceiling)),
        "convs": rows,
        "convs_total_ms": conv_ms,
        "convs_gflop_per_s": conv_gflop / (conv_ms / 1e3),
        "encoder_fwd_bwd_ms": {k: v["median_s"] * 1e3 for k, v in timed.items()},
        "channels_last_over_nchw": timed["channels_last"]["median_s"] / timed["nchw"]["median_s"],
    }
    write_result(args.out, doc)


if __name__ == "__main__":
    main()

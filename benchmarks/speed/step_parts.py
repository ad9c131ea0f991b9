"""Where the cpu preset's training step goes: each part timed alone on one batch, eager
and under torch.compile (inductor, code cached on disk), with its matmul work counted.

    python benchmarks/speed/step_parts.py --data data/pusht-cpu.h5 [--repeats 10] \
        [--out results/speed/step-parts.json]

Parts: the encoder's forward + backward on the batch's frames, the predictor's loss and
backward over every mode's replica (from fixed latents), SIGReg, the decoder's term,
clipping + AdamW. A part's GFLOP/s against `matmul-ceiling.json`'s best shape says how
much of its time is matrix work; the rest is elementwise work and overhead.
"""

from __future__ import annotations

import argparse
import shlex
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: _timing
from _timing import median_seconds, write_result  # noqa: E402


def parts(data: str):
    from qantara.config import preset
    from qantara.data.clips import ClipDataset
    from qantara.data.hdf5 import dataset_env
    from qantara.model.world_model import WorldModel
    from qantara.train.batches import BatchPlan
    from qantara.train.loop import step_generator
    from qantara.train.objective import decoder_loss, predictor_loss, sigreg_loss
    from qantara.train.optim import make_optimizer

    torch.manual_seed(0)
    cfg = preset("cpu", env=dataset_env(data))
    ds = ClipDataset(data, cfg.num_frames, cfg.frameskip)
    cfg.with_action_dim(ds.action_dim).validate()
    model = WorldModel(cfg)
    b = ds.batch(BatchPlan(len(ds), cfg.train.batch_size, 11).indices(0))
    z0 = model.encode(b["pixels"]).detach()
    fwd = predictor_loss(model.predictor, z0, b["action"], cfg.objective, step_generator(11, 0))
    z_hat = fwd["forward_z_hat"].detach()
    opt = make_optimizer(model, cfg.train)

    def encoder(enc=model.encoder):
        enc(b["pixels"]).sum().backward()

    def predictor():
        z = z0.clone().requires_grad_()
        pred = model.predictor
        out = predictor_loss(pred, z, b["action"], cfg.objective, step_generator(11, 0))
        (out["loss_z"] + out["loss_a"]).backward()

    def sigreg():
        z = z0.clone().requires_grad_()
        sigreg_loss(z, cfg.objective, step_generator(11, 0)).backward()

    def decoder():
        decoder_loss(model.decoder, z_hat, b["pixels"][:, 1:], cfg.decoder.frames).backward()

    def optimiser():
        for p in model.parameters():
            if p.grad is None:
                p.grad = torch.zeros_like(p)
        torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.train.grad_clip)
        opt.step()

    return (
        model,
        b,
        {
            "encoder_fwd_bwd": encoder,
            "predictor_fwd_bwd": predictor,
            "sigreg": sigreg,
            "decoder": decoder,
            "clip_adamw": optimiser,
        },
    )


def flops(fn) -> float:
    from torch.utils.flop_counter import FlopCounterMode

    with FlopCounterMode(display=False) as fc:
        fn()
    return fc.get_total_flops() / 1e9


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", required=True)
    ap.add_argument("--repeats", type=int, default=10)
    ap.add_argument("--no-compile", action="store_true", help="eager only")
    ap.add_argument("--out", default="results/speed/step-parts.json")
    args = ap.parse_args()
    model, _, fns = parts(args.data)
    rows = {}
    for name, fn in fns.items():
        gflop = flops(fn)
        s = median_seconds(fn, repeats=args.repeats, warmup=2)
        rows[name] = {"ms": s * 1e3, "gflop": gflop, "gflop_per_s": gflop / s}
    doc = {
        "command": "python benchmarks/speed/step_parts.py " + shlex.join(sys.argv[1:]),
        "torch_threads": torch.get_num_threads(),
        "precision": "fp32",  # the cpu preset's training precision on a CPU
        "eager": rows,
        "eager_total_ms": sum(r["ms"] for r in rows.values()),
    }
    if not args.no_compile:  # the encoder through inductor (the predictor's blocks: compile_cpu.py)
        enc = torch.compile(model.encoder)
        run = lambda: fns["encoder_fwd_bwd"](enc)  # noqa: E731
        t0 = time.perf_counter()
        run()  # compiles
        first = time.perf_counter() - t0
        ms = median_seconds(run, repeats=args.repeats, warmup=2) * 1e3
        doc["compiled"] = {"encoder_fwd_bwd": {"first_call_s": first, "ms": ms}}
        doc["encoder_compiled_over_eager"] = ms / rows["encoder_fwd_bwd"]["ms"]
    write_result(args.out, doc)


if __name__ == "__main__":
    main()

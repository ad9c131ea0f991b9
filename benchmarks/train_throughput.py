"""Training throughput (samples/s) and peak memory of the cpu preset (and paper on a GPU).

Also times the encoder candidates considered for the cpu preset, forward + backward
on one batch of frames, which is how the preset's CNN was chosen.

    python benchmarks/train_throughput.py [--steps 6] [--out results/train-throughput.json]
"""

from __future__ import annotations

import argparse
import os
import resource
import shlex
import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).parent))
from _timing import configured, median_seconds, parse_args, write_result  # noqa: E402

from qantara.model.encoder import Encoder, EncoderConfig  # noqa: E402
from qantara.model.world_model import WorldModel  # noqa: E402
from qantara.train.loop import step_generator  # noqa: E402
from qantara.train.objective import compute_losses, training_autocast  # noqa: E402


def step_time(name: str, device: str, repeats: int) -> dict:
    cfg = configured(name).with_action_dim(2)
    B, S = cfg.train.batch_size, cfg.encoder.image_size
    model = WorldModel(cfg).to(device)
    opt = torch.optim.AdamW(model.parameters(), lr=1e-4)
    batch = {
        "pixels": torch.randint(
            0, 255, (B, cfg.num_frames, S, S, 3), dtype=torch.uint8, device=device
        ),
        "action": torch.randn(B, cfg.num_frames - 1, cfg.predictor.action_dim, device=device),
    }
    autocast = training_autocast(cfg.train.precision, device)
    step = [0]

    def one():
        with autocast:
            loss = compute_losses(model, batch, cfg, step_generator(0, step[0]), B, 0, 1)["loss"]
        opt.zero_grad()
        loss.backward()
        opt.step()
        step[0] += 1
        if device == "cuda":
            torch.cuda.synchronize()

    if device == "cuda":
        torch.cuda.reset_peak_memory_stats()
    sec = median_seconds(one, repeats=repeats, warmup=2)
    out = {
        "preset": name,
        "device": device,
        "batch_size": B,
        "predictor_rows": B * len(cfg.objective.modes),
        "seconds_per_step": sec,
        "samples_per_s": B / sec,
        "parameters": model.num_parameters(),
    }
    if device == "cuda":
        out["peak_gpu_memory_mib"] = torch.cuda.max_memory_allocated() / 2**20
    return out


def encoder_candidates(repeats: int) -> list[dict]:
    px = torch.randint(0, 255, (256, 64, 64, 3), dtype=torch.uint8)  # 64 clips x 4 frames
    cands = {
        "cnn 16-32-64-128 (chosen)": EncoderConfig(
            kind="cnn",
            image_size=64,
            cnn_channels=(16, 32, 64, 128),
            latent_dim=64,
            projector_hidden=512,
        ),
        "cnn 32-64-96-128": EncoderConfig(
            kind="cnn",
            image_size=64,
            cnn_channels=(32, 64, 96, 128),
            latent_dim=64,
            projector_hidden=512,
        ),
        "vit patch 8, width 96, depth 3": EncoderConfig(
            kind="vit",
            image_size=64,
            patch=8,
            width=96,
            depth=3,
            heads=3,
            mlp_dim=384,
            latent_dim=64,
            projector_hidden=512,
        ),
        "vit patch 8, width 128, depth 4": EncoderConfig(
            kind="vit",
            image_size=64,
            patch=8,
            width=128,
            depth=4,
            heads=4,
            mlp_dim=512,
            latent_dim=64,
            projector_hidden=512,
        ),
    }
    rows = []
    for name, cfg in cands.items():
        enc = Encoder(cfg)
        sec = median_seconds(lambda enc=enc: enc(px).sum().backward(), repeats=repeats)
        rows.append(
            {
                "encoder": name,
                "parameters": sum(p.numel() for p in enc.parameters()),
                "fwd_bwd_seconds_256_frames": sec,
            }
        )
    return rows


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--out", default="results/train-throughput.json")
    args = parse_args(ap)
    doc = {
        "command": "python benchmarks/train_throughput.py " + shlex.join(sys.argv[1:]),
        "torch_threads": torch.get_num_threads(),
        "cpu_count": os.cpu_count(),
        "presets": [step_time("cpu", "cpu", args.repeats)],
    }
    doc["peak_rss_mib_cpu_preset"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    if torch.cuda.is_available():
        doc["presets"].append(step_time("paper", "cuda", args.repeats))
    doc["encoder_candidates_cpu"] = encoder_candidates(args.repeats)
    write_result(args.out, doc)


if __name__ == "__main__":
    main()

"""Does bf16 autocast training follow the fp32 loss curve, and is it faster?

Trains the cpu preset three times on the same data for the same steps: fp32 with seed 11,
fp32 with seed 22 (the seed noise to compare against), bf16 autocast with seed 11.
Reports wall time per step of each and the mean absolute gap between smoothed loss
curves (bf16 vs fp32 at the same seed, against fp32 seed 22 vs seed 11), and draws the
three curves in one plot.

    python benchmarks/speed/bf16_training.py --data data/tworoom-cpu.h5 [--steps 300]
        [--out results/speed/bf16-training.json] [--bf16]

On a CPU without bf16 matrix units it refuses to start (`--bf16` runs it anyway): there
bf16 is emulated two orders of magnitude slower than fp32, so the run would take hours
and its answer to "is it faster" is known.
"""

from __future__ import annotations

import argparse
import csv
import shlex
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: _timing
from _timing import bf16_refusal, configured, cpu_flags, parse_args, write_result  # noqa: E402

from qantara.train.loop import train  # noqa: E402

TERMS = ("loss", "loss_z", "loss_a", "sigreg")


def run(data: str, steps: int, seed: int, precision: str, out: Path) -> dict:
    cfg = configured("cpu")
    cfg.train.steps, cfg.train.seed, cfg.train.precision = steps, seed, precision
    cfg.train.log_every, cfg.train.ckpt_every = 1, steps
    t0 = time.perf_counter()
    train(data, cfg, out, progress=False)
    seconds = time.perf_counter() - t0
    with open(out / "metrics.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    curves = {k: np.array([float(r[k]) for r in rows]) for k in TERMS}
    return {"seconds": seconds, "ms_per_step": 1e3 * seconds / steps, "curves": curves}


def smooth(x: np.ndarray, k: int = 25) -> np.ndarray:
    return np.convolve(x, np.ones(k) / k, mode="valid")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", required=True)
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--out", default="results/speed/bf16-training.json")
    ap.add_argument("--plot", default="results/speed/bf16-training.png")
    ap.add_argument("--bf16", action="store_true", help="run even without bf16 units")
    args = parse_args(ap)
    refusal = bf16_refusal(cpu_flags(), args.bf16)
    if refusal:
        ap.error(refusal)
    with tempfile.TemporaryDirectory() as tmp:
        runs = {
            name: run(args.data, args.steps, seed, prec, Path(tmp) / name)
            for name, seed, prec in (
                ("fp32_s11", 11, "fp32"),
                ("fp32_s22", 22, "fp32"),
                ("bf16_s11", 11, "bf16"),
            )
        }
    gaps = {}
    for k in TERMS:
        ref = smooth(runs["fp32_s11"]["curves"][k])
        gaps[k] = {
            "bf16_vs_fp32_same_seed": float(
                np.abs(smooth(runs["bf16_s11"]["curves"][k]) - ref).mean()
            ),
            "fp32_seed22_vs_seed11": float(
                np.abs(smooth(runs["fp32_s22"]["curves"][k]) - ref).mean()
            ),
        }
    last = {n: {k: float(r["curves"][k][-50:].mean()) for k in TERMS} for n, r in runs.items()}
    doc = {
        "command": "python benchmarks/speed/bf16_training.py " + shlex.join(sys.argv[1:]),
        "steps": args.steps,
        "ms_per_step": {n: round(r["ms_per_step"], 1) for n, r in runs.items()},
        "speedup_bf16_over_fp32": runs["fp32_s11"]["seconds"] / runs["bf16_s11"]["seconds"],
        "mean_abs_gap_of_smoothed_curves": gaps,
        "within_seed_noise": {
            k: g["bf16_vs_fp32_same_seed"] <= g["fp32_seed22_vs_seed11"] for k, g in gaps.items()
        },
        "last_50_steps_mean": last,
        "plot": args.plot,
        "note": "wall time includes data loading and checkpointing once; machine otherwise idle",
    }
    _plot(runs, args.plot)
    write_result(args.out, doc)


def _plot(runs: dict, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(TERMS), figsize=(16, 3.2))
    for ax, k in zip(axes, TERMS):
        for name, r in runs.items():
            y = smooth(r["curves"][k])
            ax.plot(np.arange(len(y)) + 13, y, label=name, lw=1.2)
        ax.set_title(k)
        ax.set_xlabel("step")
        if k != "loss_a":
            ax.set_yscale("log")
    axes[0].legend()
    fig.suptitle(
        "cpu preset, TwoRoom-v1: fp32 (seeds 11, 22) vs bf16 autocast (seed 11), 25-step mean"
    )
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)


if __name__ == "__main__":
    main()

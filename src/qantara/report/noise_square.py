"""The (tau_a, tau_z) noise square: where each training mode puts its noisy blocks.

Samples come from `train.modes.sample_mode_taus`, the function training draws from,
so the picture cannot drift from what training does (the paper's Figure 1, right).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import torch

from ..model.layout import PAPER_MODES
from ..train.modes import sample_mode_taus

COLOURS = {
    "forward": "tab:blue",
    "policy": "tab:orange",
    "inverse": "tab:green",
    "video": "tab:red",
    "joint": "tab:purple",
    "uniform": "tab:gray",
}
QUERIES = {  # which inference path reads each edge
    "forward": "CEM forward",
    "policy": "BC",
    "inverse": "inverse (video-inv.)",
    "video": "video (video-inv.)",
    "joint": "diagonal (training only)",
    "uniform": "interior (ablation)",
}


def mode_samples(
    modes: tuple[str, ...], clips: int = 400, T: int = 3, seed: int = 0, cumulative: bool = True
) -> dict[str, np.ndarray]:
    """mode -> (n, 2) array of (tau_a, tau_z) of the noisy target blocks of `clips` clips.

    The clean-prefix blocks (tau = 1 on both axes) are left out: every mode sweeps at
    least one axis of a noisy block along a continuous chain, so none of them is (1, 1)."""
    out = {}
    for i, mode in enumerate(modes):
        g = torch.Generator().manual_seed(seed * 1000 + i)
        tau_a, tau_z = sample_mode_taus(mode, clips, T, g, cumulative)
        noisy = (tau_a < 1) | (tau_z < 1)
        out[mode] = torch.stack([tau_a[noisy], tau_z[noisy]], -1).numpy()
    return out


def plot_noise_square(
    out_png: str | os.PathLike,
    modes: tuple[str, ...] = PAPER_MODES,
    clips: int = 400,
    seed: int = 0,
    cumulative: bool = True,
) -> dict[str, np.ndarray]:
    """Scatter of every mode's samples on [0, 1]^2, tau_a across, tau_z up; returns them."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    samples = mode_samples(modes, clips, seed=seed, cumulative=cumulative)
    rng = np.random.default_rng(seed)
    fig, ax = plt.subplots(figsize=(5.2, 5.0))
    for mode, pts in samples.items():
        # points pinned to an edge are drawn a hair apart so that each edge's mass shows
        jitter = rng.normal(0, 0.006, pts.shape) * np.isin(pts, (0.0, 1.0))
        p = np.clip(pts + jitter, -0.02, 1.02)
        ax.scatter(
            p[:, 0],
            p[:, 1],
            s=7,
            alpha=0.5,
            color=COLOURS.get(mode, "black"),
            label=f"{mode}: {QUERIES.get(mode, '')}",
        )
    for x, y, text in [
        (1, 1, "clean (data)"),
        (0, 0, "source\n(noise, z_t)"),
        (1, 0, "a clean,\nz at z_t"),
        (0, 1, "a noise,\nz clean"),
    ]:
        ax.annotate(
            text,
            (x, y),
            xytext=(x + (0.04 if x == 0 else -0.04), y + (0.05 if y == 0 else -0.05)),
            ha="left" if x == 0 else "right",
            va="bottom" if y == 0 else "top",
            fontsize=8,
            color="0.3",
        )
    ax.set_xlim(-0.05, 1.05)
    ax.set_ylim(-0.05, 1.05)
    ax.set_aspect("equal")
    ax.set_xlabel("tau_a (action axis: noise 0 -> clean 1)")
    ax.set_ylabel("tau_z (state axis: z_t 0 -> z_{t+1} 1)")
    ax.set_title("where training samples (tau_a, tau_z), per mode")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=2, fontsize=7, frameon=False)
    ax.grid(alpha=0.25)
    fig.tight_layout()
    Path(out_png).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_png, dpi=120)
    plt.close(fig)
    return samples

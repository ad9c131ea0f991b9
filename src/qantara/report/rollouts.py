"""Decoded rollouts: what a checkpoint imagines under each action source (paper Fig. 5).

From one encoded frame the predictor rolls `steps` blocks forward open-loop. The action
tokens come from the dataset (demo), from BC sampling, or from video-inverse on the
model's own imagined context; every row then makes the same forward call
(`infer.rollout.rollout`, one block at a time, predictions fed back as context), and
the decoder draws the latents. The decoder learnt from detached latents only, so what
it shows is the world model's, not something trained to look right.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import torch

from ..config import Config
from ..data.hdf5 import open_dataset, validate
from ..data.stats import window_starts
from ..errors import ConfigError, DatasetError
from ..infer.rollout import Context, bc_actions, rollout, slide, video_inverse_actions
from ..model.encoder import preprocess, to_pixels
from ..model.world_model import WorldModel
from ..normaliser import Normaliser

SOURCES = ("demo", "bc", "video_inverse")
ROW_LABELS = {
    "truth": "ground truth",
    "encoded": "decoded z (encoder)",
    "demo": "dataset actions",
    "bc": "BC actions",
    "video_inverse": "video-inverse actions",
}


def read_segments(
    data_path: str | os.PathLike,
    norm: Normaliser,
    frameskip: int,
    steps: int,
    episodes: int,
    seed: int = 0,
) -> dict[str, np.ndarray]:
    """`episodes` random segments of `steps` frameskip-spaced transitions, one per episode:
    frames (E, steps+1, H, W, 3) uint8 and normalised action tokens (E, steps, fs*A).
    In datasets that rendered only some rows (Cube), every frame of a segment is a
    rendered one."""
    span = steps * frameskip + 1
    with open_dataset(data_path) as f:
        cols = validate(data_path, f)
        ep_len, ep_off = cols["ep_len"][()], cols["ep_offset"][()]
        rendered = cols["rendered"][()].astype(bool) if "rendered" in cols else None
        starts = window_starts(ep_len, ep_off, span - 1)  # every segment that fits
        if rendered is not None:
            starts = starts[rendered[starts[:, None] + frameskip * np.arange(steps + 1)].all(1)]
        episode_of = np.searchsorted(ep_off, starts, side="right") - 1
        usable = np.unique(episode_of)
        if len(usable) == 0:
            raise DatasetError(
                f"{data_path}: no episode has {span} rows ({steps} steps every {frameskip})"
                + (" with every frame rendered" if rendered is not None else "")
            )
        rng = np.random.default_rng(seed)
        chosen = rng.choice(usable, size=min(episodes, len(usable)), replace=False)
        frames, tokens, picked = [], [], []
        for e in sorted(chosen):
            valid = starts[episode_of == e]
            s = int(valid[rng.integers(len(valid))])
            rows = s + frameskip * np.arange(steps + 1)
            frames.append(cols["pixels"][rows])
            raw = cols["action"][s : s + steps * frameskip].astype(np.float32)
            tok = np.nan_to_num(norm.normalise("action", raw), nan=0.0)
            tokens.append(tok.reshape(steps, -1).astype(np.float32))
            picked.append((int(e), s))
    return {"frames": np.stack(frames), "tokens": np.stack(tokens), "starts": picked}


@torch.no_grad()
def imagine(
    model: WorldModel, cfg: Config, z0: torch.Tensor, source: str, tokens: torch.Tensor, seed: int
) -> torch.Tensor:
    """Latents z_1..z_steps (E, steps, D) imagined from z0 (E, D) with actions from `source`.

    tokens (E, steps, A): the dataset's action tokens (used by `demo`; their count sets
    the number of steps for every source)."""
    if source not in SOURCES:
        raise ConfigError(f"unknown action source {source!r}; choose from {SOURCES}")
    pred, plan, obj = model.predictor, cfg.plan, cfg.objective
    g = torch.Generator().manual_seed(seed)
    E, steps, A = tokens.shape
    D, K = z0.shape[-1], plan.state_steps
    z, a = z0[:, None], z0.new_zeros(E, 0, A)
    out = []
    for i in range(steps):
        ctx = Context(z, a)
        noise, video_noise = torch.randn(E, A, generator=g), torch.randn(E, A, generator=g)
        state_src = None if obj.bridge else torch.randn(E, D, generator=g)
        if source == "demo":
            act = tokens[:, i]
        elif source == "bc":
            act = bc_actions(pred, ctx, plan.action_steps, noise, obj.bridge, state_src)
        else:
            act, _ = video_inverse_actions(
                pred, ctx, plan.action_steps, noise, video_noise, obj.bridge, state_src
            )
        xi = torch.randn(1, max(K - 1, 0), E, D, generator=g) if obj.bridge else None
        src = None if obj.bridge else torch.randn(1, E, D, generator=g)
        z_next = rollout(
            pred,
            z,
            a,
            act[:, None],
            K,
            obj.gamma,
            plan.history,
            xi=xi,
            cached=False,
            bridge=obj.bridge,
            source=src,
        )
        out.append(z_next)
        z, a, _ = slide(
            torch.cat([z, z_next[:, None]], 1), torch.cat([a, act[:, None]], 1), plan.history
        )
    return torch.stack(out, 1)


@torch.no_grad()
def decoded_rollouts(
    model: WorldModel,
    cfg: Config,
    norm: Normaliser,
    data_path: str | os.PathLike,
    episodes: int = 3,
    steps: int = 6,
    seed: int = 0,
) -> dict:
    """Every row of the figure as uint8 images (E, steps+1, S, S, 3), plus the latent
    error of each action source's rollout against the encoded ground truth per step."""
    if cfg.model != "qantara":
        raise ConfigError(
            f"decoded rollouts under BC and video-inverse actions need a Qantara checkpoint, "
            f"this one is {cfg.model}"
        )
    if model.decoder is None:
        raise ConfigError(
            "this checkpoint has no decoder (trained with objective.w_decoder = 0); retrain "
            "with --objective.w_decoder 1 to draw its latents"
        )
    model.eval()
    seg = read_segments(data_path, norm, cfg.frameskip, steps, episodes, seed)
    frames = torch.as_tensor(seg["frames"])
    tokens = torch.as_tensor(seg["tokens"])
    if tokens.shape[-1] != cfg.predictor.action_dim:
        raise DatasetError(
            f"{data_path}: action tokens have {tokens.shape[-1]} numbers, the checkpoint "
            f"expects {cfg.predictor.action_dim} (frameskip x action size): another env's data?"
        )
    z_true = model.encode(frames)  # (E, steps+1, D)
    S = cfg.encoder.image_size

    def draw(z: torch.Tensor) -> np.ndarray:
        return to_pixels(model.decoder(z)).numpy()

    truth = preprocess(frames.reshape(-1, *frames.shape[2:]), S)
    rows = {
        "truth": to_pixels(truth).reshape(*frames.shape[:2], S, S, 3).numpy(),
        "encoded": draw(z_true),
    }
    latent_mse = {}
    for k, source in enumerate(SOURCES):
        z_hat = imagine(model, cfg, z_true[:, 0], source, tokens, seed + k)
        rows[source] = draw(torch.cat([z_true[:, :1], z_hat], 1))
        latent_mse[source] = (z_hat - z_true[:, 1:]).pow(2).mean((0, 2)).tolist()
    return {"rows": rows, "latent_mse_per_step": latent_mse, "starts": seg["starts"]}


def plot_rollouts(result: dict, out_png: str | os.PathLike, title: str = "") -> None:
    """Rows per episode: truth, decoded encoder latents, then one per action source;
    columns t = 0..steps; the dashed line separates the context from the rollout."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = result["rows"]
    names = list(rows)
    E, T = rows["truth"].shape[:2]
    fig, axes = plt.subplots(
        E * len(names), T, figsize=(1.25 * T + 1.6, 1.25 * E * len(names)), squeeze=False
    )
    for e in range(E):
        for r, name in enumerate(names):
            for t in range(T):
                ax = axes[e * len(names) + r, t]
                ax.imshow(rows[name][e, t])
                ax.set_xticks([])
                ax.set_yticks([])
                if t == 0:
                    label = ROW_LABELS[name] + (
                        f"\n(episode {result['starts'][e][0]})" if r == 0 else ""
                    )
                    ax.set_ylabel(label, rotation=0, ha="right", va="center", fontsize=7)
                if e == 0 and r == 0:
                    ax.set_title(f"t={t}", fontsize=8)
    fig.tight_layout(rect=(0, 0, 1, 0.97 if title else 1))
    # the context / rollout boundary, between columns 0 and 1
    x = (axes[0, 0].get_position().x1 + axes[0, 1].get_position().x0) / 2
    fig.add_artist(plt.Line2D([x, x], [0.01, 0.99], ls="--", color="k", lw=1))
    if title:
        fig.suptitle(title, fontsize=10)
    Path(out_png).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_png, dpi=110)
    plt.close(fig)

"""Figures: training curves from metrics.csv, success rates per paradigm."""

from __future__ import annotations

import csv
import os
from pathlib import Path

from ..errors import DatasetError


def plot_losses(
    metrics_csv: str | os.PathLike, out_png: str | os.PathLike, title: str = ""
) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with open(metrics_csv) as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise DatasetError(f"{metrics_csv}: no rows to plot")
    step = [int(r["step"]) for r in rows]
    panels = [
        ("loss", "total"),
        ("loss_z", "state (bridge) L_z"),
        ("loss_a", "action (flow) L_a"),
        ("sigreg", "SIGReg"),
    ]
    if any(r.get("decoder") for r in rows):  # runs with the visualisation decoder
        panels.append(("decoder", "decoder MSE (detached)"))
    fig, axes = plt.subplots(1, len(panels), figsize=(4 * len(panels), 3.2))
    for ax, (key, label) in zip(axes, panels):
        pts = [(s, float(r[key])) for s, r in zip(step, rows) if r.get(key)]
        ax.plot([p[0] for p in pts], [p[1] for p in pts], lw=1)
        ax.set_title(label)
        ax.set_xlabel("step")
        ax.set_yscale("log")
        ax.grid(alpha=0.3)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    Path(out_png).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_png, dpi=110)
    plt.close(fig)


def plot_success(result: dict, out_png: str | os.PathLike, title: str = "") -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(result["paradigms"])
    sr = [result["paradigms"][n]["success_rate"] for n in names]
    sd = [result["paradigms"][n]["success_rate_std"] for n in names]
    fig, ax = plt.subplots(figsize=(4.5, 3.2))
    ax.bar(names, sr, yerr=sd, color=["tab:blue", "tab:orange", "tab:green"][: len(names)])
    for i, v in enumerate(sr):
        ax.text(i, v + 1, f"{v:.1f}", ha="center")
    ax.set_ylim(0, 105)
    ax.set_ylabel("success rate (%)")
    ax.set_title(title or "one checkpoint, three paradigms")
    fig.tight_layout()
    fig.savefig(out_png, dpi=110)
    plt.close(fig)

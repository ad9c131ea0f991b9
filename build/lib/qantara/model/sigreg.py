"""SIGReg: push the distribution of clean latents toward an isotropic Gaussian.

Project the latents on random unit directions and compare each 1-D empirical
characteristic function with the standard normal's, exp(-t^2 / 2), on 17 knots
of [0, 3] (Epps-Pulley statistic). The integral runs over the symmetric range
[-3, 3]; the error is even in t, so it is taken on [0, 3] with the trapezoid
weights doubled: c_k = 2 delta inside and delta at both ends (delta = 3/16),
times exp(-t^2 / 2). The paper's weight 0.09 is calibrated for this form.
"""

from __future__ import annotations

import torch

KNOTS = 17
T_MAX = 3.0


def random_projections(
    dim: int, num: int, generator: torch.Generator | None = None, device=None
) -> torch.Tensor:
    """(dim, num) random unit-norm columns (drawn on CPU so every rank can share a seed)."""
    a = torch.randn(dim, num, generator=generator)
    return (a / a.norm(dim=0, keepdim=True)).to(device)


def knot_weights(device=None) -> torch.Tensor:
    """c_k: the trapezoid rule over [-T_MAX, T_MAX] folded onto the 17 knots of [0, T_MAX]."""
    delta = T_MAX / (KNOTS - 1)
    c = torch.full((KNOTS,), 2 * delta, device=device)
    c[0] = c[-1] = delta
    return c


def sigreg(z: torch.Tensor, projections: torch.Tensor) -> torch.Tensor:
    """z: (F, N, D) latents, F sets (frames) of N samples; projections (D, P). Returns a scalar.

    statistic = N * sum_k c_k exp(-t_k^2/2) err_k, averaged over projections and frames,
    err_k = (mean cos(t_k h) - exp(-t_k^2/2))^2 + (mean sin(t_k h))^2.
    """
    if z.dim() != 3:
        raise ValueError(f"sigreg expects (frames, samples, dim), got {tuple(z.shape)}")
    n = z.shape[1]
    t = torch.linspace(0.0, T_MAX, KNOTS, device=z.device, dtype=torch.float32)
    h = (z.float() @ projections.float())[..., None] * t  # (F, N, P, K)
    target = torch.exp(-0.5 * t**2)
    err = (h.cos().mean(1) - target) ** 2 + h.sin().mean(1) ** 2  # (F, P, K)
    w = knot_weights(z.device) * target
    return (n * (err * w).sum(-1)).mean()

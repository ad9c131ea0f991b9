"""SIGReg: push the distribution of clean latents toward an isotropic Gaussian.

Project the latents on random unit directions and compare each 1-D empirical
characteristic function with the standard normal's, exp(-t^2 / 2), on 17 knots
of [0, 3] (Epps-Pulley statistic, trapezoid weights x exp(-t^2 / 2)).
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


def sigreg(z: torch.Tensor, projections: torch.Tensor) -> torch.Tensor:
    """z: (F, N, D) latents, F sets (frames) of N samples; projections (D, P). Returns a scalar.

    statistic = N * sum_k w_k [(mean cos(t_k h) - exp(-t_k^2/2))^2 + (mean sin(t_k h))^2],
    averaged over projections and frames.
    """
    if z.dim() != 3:
        raise ValueError(f"sigreg expects (frames, samples, dim), got {tuple(z.shape)}")
    n = z.shape[1]
    t = torch.linspace(0.0, T_MAX, KNOTS, device=z.device, dtype=torch.float32)
    h = (z.float() @ projections.float())[..., None] * t  # (F, N, P, K)
    target = torch.exp(-0.5 * t**2)
    err = (h.cos().mean(1) - target) ** 2 + h.sin().mean(1) ** 2  # (F, P, K)
    w = torch.full((KNOTS,), T_MAX / (KNOTS - 1), device=z.device)
    w[0] = w[-1] = w[0] / 2
    w = w * target
    return (n * (err * w).sum(-1)).mean()

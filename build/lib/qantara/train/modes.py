"""(tau_a, tau_z) sampling: random clean prefix, a tau chain, and the mode's edge.

For each of B rows and T target blocks (block t+1 = (a_t, z_{t+1})):
  prefix K ~ U{1..T}: targets t < K-1 are clean context (tau = 1 on both axes);
  the others are noisy, and the mode decides each axis: pinned at CLEAN/SOURCE,
  or swept along the chain (cumulative product of uniforms, so later blocks are
  noisier; `independent` drops the product).
"""

from __future__ import annotations

import torch

from ..model.layout import EDGES, OTHER, SAME, SWEPT


def clean_prefix_mask(B: int, T: int, g: torch.Generator) -> torch.Tensor:
    """(B, T) bool, True on noisy target blocks; at least the last one is noisy."""
    K = torch.randint(1, T + 1, (B, 1), generator=g)
    return torch.arange(T)[None] >= K - 1


def tau_chain(noisy: torch.Tensor, g: torch.Generator, cumulative: bool = True) -> torch.Tensor:
    """u ~ U[0,1] per noisy block (1 on clean ones), cumulative product along blocks."""
    u = torch.rand(noisy.shape, generator=g)
    u = torch.where(noisy, u, torch.ones_like(u))
    return u.cumprod(dim=1) if cumulative else u


def sample_mode_taus(
    mode: str, B: int, T: int, g: torch.Generator, cumulative: bool = True
) -> tuple[torch.Tensor, torch.Tensor]:
    """tau_a, tau_z of shape (B, T) for target blocks 1..T under `mode`."""
    edge = EDGES[mode]
    noisy = clean_prefix_mask(B, T, g)
    chain = tau_chain(noisy, g, cumulative)

    def axis(spec, first):
        if spec == SWEPT:
            return chain
        if spec == SAME:
            return first
        if spec == OTHER:
            return tau_chain(noisy, g, cumulative)
        return torch.where(noisy, torch.full_like(chain, float(spec)), torch.ones_like(chain))

    tau_a = axis(edge.tau_a, None)
    tau_z = axis(edge.tau_z, tau_a)
    return tau_a, tau_z


def sample_taus(
    modes: tuple[str, ...], B: int, T: int, g: torch.Generator, cumulative: bool = True
) -> tuple[torch.Tensor, torch.Tensor]:
    """Stack one replica of the batch per mode: (M*B, T) each, mode-major."""
    pairs = [sample_mode_taus(m, B, T, g, cumulative) for m in modes]
    return torch.cat([p[0] for p in pairs]), torch.cat([p[1] for p in pairs])

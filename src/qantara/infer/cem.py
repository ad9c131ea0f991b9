"""The cross-entropy method over action sequences, batched over episodes."""

from __future__ import annotations

from collections.abc import Callable

import torch


def cem(
    cost: Callable[[torch.Tensor], torch.Tensor],
    episodes: int,
    horizon: int,
    dim: int,
    candidates: int,
    elites: int,
    iterations: int,
    init_std: float | torch.Tensor,
    generator: torch.Generator,
    device=None,
    init_mean: torch.Tensor | None = None,
    sample: Callable | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Minimise cost over (horizon, dim) sequences; returns (mean (E, H, A), best cost (E,)).

    cost: (E, N, H, A) -> (E, N). With iterations = 0 the initial mean is returned (best
    None). init_std: a float, or a fitted spread (E, H, A). Candidate 0 of every iteration
    is the current mean; mean and std (unbiased, n - 1) are refit on the
    elites; the plan is the final mean.
    sample(shape, generator), optional: draws the standard-normal candidate noise.
    """
    mean = (
        torch.zeros(episodes, horizon, dim, device=device)
        if init_mean is None
        else init_mean.clone()
    )
    # a float spreads every dimension alike; a tensor (E, H, A) is a fitted initial spread
    std = (
        init_std.clone().to(mean) if torch.is_tensor(init_std) else torch.full_like(mean, init_std)
    )
    best = None
    for _ in range(iterations):
        shape = (episodes, candidates, horizon, dim)
        draw = sample or (lambda shape, gen: torch.randn(shape, generator=gen))
        noise = draw(shape, generator).to(mean)
        cand = mean[:, None] + std[:, None] * noise
        cand[:, 0] = mean
        c = cost(cand)
        top = c.topk(elites, dim=1, largest=False)
        elite = torch.gather(cand, 1, top.indices[..., None, None].expand(-1, -1, horizon, dim))
        mean, std = elite.mean(1), elite.std(1)  # unbiased (n - 1), as the release
        best = top.values[:, 0]
    return mean, best

"""The token layout and the (tau_a, tau_z) edges: one definition for training and inference.

A window of T+1 frames becomes 2(T+1) tokens, interleaved

    [a_-1 = start, z_0, a_0, z_1, a_1, z_2, ..., a_{T-1}, z_T]

Action slots are even, state slots odd, and token i belongs to block i // 2:
block 0 is (start, z_0), block t+1 is (a_t, z_{t+1}). Attention is causal
across blocks and bidirectional inside one.

Every token carries its own noise time tau in [0, 1]; tau = 1 is clean (the
data endpoint), tau = 0 the source endpoint (Gaussian noise for actions, the
previous latent z_t for states). A mode pins one axis of each noisy block and
sweeps the other: the four edges of the noise square and its diagonal.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

CLEAN = 1.0
SOURCE = 0.0
SWEPT = "swept"  # the axis that follows the tau chain
SAME = "same"  # the state axis reuses the action axis's chain (diagonal)
OTHER = "other"  # an independent second chain (uniform ablation)

ACTION, STATE = 0, 1  # modality ids == slot parity


@dataclass(frozen=True)
class Edge:
    """Where a mode puts the noisy blocks: a pinned value, or a swept chain."""

    name: str
    tau_a: float | str
    tau_z: float | str


EDGES: dict[str, Edge] = {
    # CEM queries forward: clean candidate action, state swept from z_t to z_{t+1}
    "forward": Edge("forward", CLEAN, SWEPT),
    # BC: state slot held at its source z_t, action denoised from noise
    "policy": Edge("policy", SWEPT, SOURCE),
    # inverse dynamics: both transition ends clean, action denoised
    "inverse": Edge("inverse", SWEPT, CLEAN),
    # action-free prediction: action slot pure noise, state swept
    "video": Edge("video", SOURCE, SWEPT),
    # the diagonal: both axes swept together (never queried; co-regularises)
    "joint": Edge("joint", SWEPT, SAME),
    # ablation: the interior of the square, two independent chains
    "uniform": Edge("uniform", SWEPT, OTHER),
}

PAPER_MODES = ("forward", "policy", "inverse", "video", "joint")


def block_index(n_tokens: int, device=None) -> torch.Tensor:
    return torch.arange(n_tokens, device=device) // 2


def modality(n_tokens: int, device=None) -> torch.Tensor:
    """0 for action slots (even), 1 for state slots (odd)."""
    return torch.arange(n_tokens, device=device) % 2


def interleave(a_tok: torch.Tensor, z_tok: torch.Tensor) -> torch.Tensor:
    """Per-block action-slot and state-slot values (B, n, ...) -> token order (B, 2n, ...)."""
    x = torch.stack([a_tok, z_tok], dim=2)
    return x.reshape(x.shape[0], 2 * x.shape[1], *x.shape[3:])


def split(x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Inverse of `interleave`: (B, 2n, W) -> action slots, state slots."""
    return x[:, 0::2], x[:, 1::2]


def block_causal_mask(q_blocks: torch.Tensor, k_blocks: torch.Tensor) -> torch.Tensor:
    """(Nq, Nk) bool, True where a query may attend: key block <= query block."""
    return k_blocks[None, :] <= q_blocks[:, None]

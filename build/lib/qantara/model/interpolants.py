"""The interpolants of the two axes: one definition for training and inference.

tau = 1 is the clean (data) endpoint, tau = 0 the source. Actions use
noise-to-data flow matching (source: Gaussian noise). States use the Brownian
bridge between consecutive clean latents (source: the previous latent z_t);
the `bridge off` ablation makes the state axis plain flow matching too, with a
Gaussian source, in training and at inference alike.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor


def _sqrt(x):
    return torch.sqrt(x.clamp_min(0)) if torch.is_tensor(x) else math.sqrt(max(x, 0.0))


def bridge_interpolate(
    z_prev: Tensor, z_next: Tensor, tau: Tensor | float, gamma: float, eps: Tensor
) -> Tensor:
    """z~ = (1 - tau) z_t + tau z_{t+1} + gamma sqrt(tau (1 - tau)) eps; tau a float or (..., 1)."""
    return (1 - tau) * z_prev + tau * z_next + gamma * _sqrt(tau * (1 - tau)) * eps


def flow_interpolate(x: Tensor, tau: Tensor | float, eps: Tensor) -> Tensor:
    """x~ = tau x + (1 - tau) eps: the straight chord from Gaussian noise to the data."""
    return tau * x + (1 - tau) * eps


def flow_velocity_target(a: Tensor, eps: Tensor) -> Tensor:
    """d x~ / d tau along the chord: the action head's regression target a - eps."""
    return a - eps


def state_interpolate(
    z_prev: Tensor,
    z_next: Tensor,
    tau: Tensor | float,
    gamma: float,
    eps: Tensor,
    bridge: bool = True,
) -> Tensor:
    """The state axis at time tau: the bridge from z_t, or (bridge off) the chord from eps.

    At inference z_next is the current estimate x_hat. With the bridge, eps is fresh
    bridge-marginal noise at every call; without it, eps is the slot's Gaussian source,
    so re-projecting keeps the iterate on the chord it started from.
    """
    if bridge:
        return bridge_interpolate(z_prev, z_next, tau, gamma, eps)
    return flow_interpolate(z_next, tau, eps)


def state_source(z_t: Tensor, eps: Tensor | None, bridge: bool = True) -> Tensor:
    """The tau_z = 0 state slot: z_t itself (bridge) or the Gaussian source eps (bridge off)."""
    return z_t if bridge else eps

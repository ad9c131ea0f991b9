"""Querying the predictor on one target block after a clean context window.

A context window is (z_hist (R, h, D), a_hist (R, h-1, A)): h clean latents and
the executed action tokens between them; block 0 carries the start token. The
target block h takes an action-slot and a state-slot input with their taus.

Two interchangeable paths: `full` recomputes the whole window on every call
(the reference); `cached` computes the keys/values of the clean window once
(`Context`) and runs only the two target tokens per call. They are exact
equivalents because attention is block-causal.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch

from ..model.interpolants import state_interpolate, state_source
from ..model.layout import EDGES, SOURCE
from ..model.predictor import KVCache, Predictor


@dataclass
class Context:
    """A clean window, optionally with its cache (rows may index a smaller cache)."""

    z: torch.Tensor  # (R, h, D)
    a: torch.Tensor  # (R, h-1, A)
    cache: KVCache | None = None

    @property
    def length(self) -> int:
        return self.z.shape[1]


def build_cache(predictor: Predictor, z: torch.Tensor, a: torch.Tensor) -> KVCache:
    """Keys/values of the clean window (all tau = 1)."""
    R, h, _ = z.shape
    a_slots = torch.cat([torch.zeros_like(z[:, :1, :1]).expand(R, 1, a.shape[-1]), a], 1)
    ones = torch.ones(1, h, device=z.device, dtype=z.dtype)  # one tau row for all R rows
    return predictor.context_cache(a_slots, z, ones)


def query_target(
    predictor: Predictor,
    ctx: Context,
    a_in: torch.Tensor,
    z_in: torch.Tensor,
    tau_a: float,
    tau_z: float,
    only: str | None = None,
) -> tuple[torch.Tensor | None, torch.Tensor | None]:
    """One predictor call on target block h. a_in (R, A), z_in (R, D) -> v_a (R, A), z_hat (R, D).

    z_hat is anchored on z_t = the last clean latent of the window. only="action" or
    "state" computes just that output (the other is None): the last layer then runs one
    query instead of every token's (`Predictor.forward`), exact.
    """
    # taus stay float32 whatever the weights' precision: the time embedding scales them
    # by 1000, and a bf16 tau such as 1/3 would be off by a sizeable phase
    dev, dt = z_in.device, torch.float32
    z_t = ctx.z[:, -1]
    if ctx.cache is not None:
        ta = torch.full((1, 1), tau_a, device=dev, dtype=dt)  # broadcast over the R rows
        tz = torch.full((1, 1), tau_z, device=dev, dtype=dt)
        v, zh = predictor.extend(
            a_in[:, None],
            z_in[:, None],
            ta,
            tz,
            cache=ctx.cache,
            first_block=ctx.length,
            z_prev=z_t[:, None],
            only=only,
        )
        return _last(v), _last(zh)
    h = ctx.length
    a_slots = torch.cat([torch.zeros_like(a_in[:, None]), ctx.a, a_in[:, None]], 1)
    z_slots = torch.cat([ctx.z, z_in[:, None]], 1)
    ta = torch.ones(1, h + 1, device=dev, dtype=dt)
    tz = torch.ones(1, h + 1, device=dev, dtype=dt)
    ta[:, -1], tz[:, -1] = tau_a, tau_z
    z_prev = torch.cat([ctx.z[:, :1], ctx.z], 1)
    v, zh = predictor.full(a_slots, z_slots, ta, tz, z_prev=z_prev, kernel="explicit", only=only)
    return _last(v), _last(zh)


def _last(x: torch.Tensor | None) -> torch.Tensor | None:
    """The target block's output (R, ...) of a (R, n, ...) one, if computed."""
    return None if x is None else x[:, -1]


def euler_actions(
    predictor: Predictor,
    ctx: Context,
    z_in: torch.Tensor,
    tau_z: float,
    steps: int,
    noise: torch.Tensor,
) -> torch.Tensor:
    """K Euler steps of the action flow from noise (tau_a: 0 -> 1) with the state slot fixed."""
    a = noise
    for k in range(steps):
        v, _ = query_target(predictor, ctx, a, z_in, k / steps, tau_z, only="action")
        a = a + v / steps
    return a


def _source(ctx: Context, bridge: bool, source: torch.Tensor | None) -> torch.Tensor:
    """The tau_z = 0 state slot of the target block (z_t, or the Gaussian source)."""
    if not bridge and source is None:
        raise ValueError("bridge off: the tau_z = 0 state slot needs its Gaussian source noise")
    return state_source(ctx.z[:, -1], source, bridge)


def bc_actions(
    predictor: Predictor,
    ctx: Context,
    steps: int,
    noise: torch.Tensor,
    bridge: bool = True,
    source: torch.Tensor | None = None,
) -> torch.Tensor:
    """Behaviour cloning along the policy edge: the state slot held at its source
    (z_t with the bridge; Gaussian noise `source` (R, D) without)."""
    z_in = _source(ctx, bridge, source)
    return euler_actions(predictor, ctx, z_in, EDGES["policy"].tau_z, steps, noise)


def video_inverse_actions(
    predictor: Predictor,
    ctx: Context,
    steps: int,
    noise: torch.Tensor,
    video_noise: torch.Tensor,
    bridge: bool = True,
    source: torch.Tensor | None = None,
) -> torch.Tensor:
    """Video edge (action slot = noise, tau_a = 0; state slot at its tau_z = 0 source)
    predicts z_hat; the inverse edge (state slot = z_hat at tau_z = 1) then recovers the
    action. Returns (actions, z_hat)."""
    z_in = _source(ctx, bridge, source)
    video = EDGES["video"]
    _, z_hat = query_target(predictor, ctx, video_noise, z_in, video.tau_a, SOURCE, "state")
    a = euler_actions(predictor, ctx, z_hat, EDGES["inverse"].tau_z, steps, noise)
    return a, z_hat


def forward_step(
    predictor: Predictor,
    ctx: Context,
    action: torch.Tensor,
    steps: int,
    gamma: float,
    xi: torch.Tensor | None,
    bridge: bool = True,
    source: torch.Tensor | None = None,
) -> torch.Tensor:
    """Forward edge: clean action (tau_a = 1), state swept from its source over a K-step
    tau grid, re-projected onto the training interpolant at every intermediate t'.

    With the bridge the source is z_t and xi (K-1, R, D) is the bridge-marginal noise of
    the re-projections; without it the source is Gaussian noise `source` (R, D) and the
    re-projection stays on the straight chord from it.
    """
    z_t = ctx.z[:, -1]
    z_in = _source(ctx, bridge, source)
    tau_a = EDGES["forward"].tau_a
    for k in range(steps):
        _, x_hat = query_target(predictor, ctx, action, z_in, tau_a, k / steps, only="state")
        if k < steps - 1:
            t = (k + 1) / steps
            eps = xi[k] if bridge else source
            z_in = state_interpolate(z_t, x_hat, t, gamma, eps, bridge)
    return x_hat


def slide(
    z: torch.Tensor, a: torch.Tensor, history: int
) -> tuple[torch.Tensor, torch.Tensor, bool]:
    """Keep the last `history` latents; block 0 is then re-anchored on the start token."""
    if z.shape[1] <= history:
        return z, a, False
    return z[:, -history:], a[:, -(history - 1) :] if history > 1 else a[:, :0], True


def rollout(
    predictor: Predictor,
    z_hist: torch.Tensor,
    a_hist: torch.Tensor,
    actions: torch.Tensor,
    steps: int,
    gamma: float,
    history: int,
    xi: torch.Tensor | None = None,
    cached: bool = True,
    cache: KVCache | None = None,
    bridge: bool = True,
    source: torch.Tensor | None = None,
) -> torch.Tensor:
    """Roll candidate action tokens (R, H, A) forward from a clean window; returns z_H (R, D).

    `cache` (optional) is the window's cache, computed once and shared by every
    CEM iteration. Predictions are fed back as clean context with their actions.
    xi (H, K-1, R, D): bridge noise; source (H, R, D): the Gaussian state sources when
    the bridge is off. Either is drawn here when not given.
    """
    z_H, _ = roll(
        predictor,
        z_hist,
        a_hist,
        lambda i, ctx: actions[:, i],
        actions.shape[1],
        steps,
        gamma,
        history,
        xi,
        cached,
        cache,
        bridge,
        source,
    )
    return z_H


def roll(
    predictor: Predictor,
    z_hist: torch.Tensor,
    a_hist: torch.Tensor,
    act: Callable[[int, Context], torch.Tensor],
    horizon: int,
    steps: int,
    gamma: float,
    history: int,
    xi: torch.Tensor | None = None,
    cached: bool = True,
    cache: KVCache | None = None,
    bridge: bool = True,
    source: torch.Tensor | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """The forward rollout of `rollout`, its action at step i given by `act(i, context)`
    (the candidates' own tokens, or a policy's sample from the window reached so far);
    returns z_H (R, D) and the H actions taken (R, H, A)."""
    if horizon < 1:
        raise ValueError(f"horizon must be >= 1, got {horizon}")
    R, D, dev = z_hist.shape[0], z_hist.shape[-1], z_hist.device
    dt = z_hist.dtype
    if xi is None and steps > 1 and bridge:
        xi = torch.randn(horizon, steps - 1, R, D, device=dev, dtype=dt)
    if source is None and not bridge:
        source = torch.randn(horizon, R, D, device=dev, dtype=dt)
    z, a = z_hist, a_hist
    if cached and cache is None:
        cache = build_cache(predictor, z, a)
    taken = []
    for i in range(horizon):
        ctx = Context(z, a, cache if cached else None)
        action = act(i, ctx)
        taken.append(action)
        z_next = forward_step(
            predictor,
            ctx,
            action,
            steps,
            gamma,
            xi[i] if xi is not None else None,
            bridge,
            source[i] if source is not None else None,
        )
        if i == horizon - 1:
            break
        z = torch.cat([z, z_next[:, None]], 1)
        a = torch.cat([a, action[:, None]], 1)
        z, a, slid = slide(z, a, history)
        if cached:
            if slid:
                cache = build_cache(predictor, z, a)  # positions and block 0 changed
            else:
                ones = torch.ones(1, 1, device=z.device, dtype=z.dtype)
                _, _, cache = predictor.extend(
                    action[:, None],
                    z_next[:, None],
                    ones,
                    ones,
                    cache=cache,
                    first_block=z.shape[1] - 1,
                    return_cache=True,
                    heads=False,
                )
    return z_next, torch.stack(taken, 1)

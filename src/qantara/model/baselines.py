"""The paper's baselines on Qantara's encoder: LeWM's predictor and goal-conditioned BC.

LeWM as its release ships it (SPEC section 2; the release's `module.py`): one token per
frame plus learned absolute positions (`randn`), frame-causal attention, each block a
LayerNorm without affine + AdaLN-zero modulation from the frame's action embedding, an
attention that starts with its own affine LayerNorm (qkv without bias, output Linear +
Dropout) and a feed-forward that starts with a LayerNorm (two Dropouts), a final
LayerNorm, then the projector MLP with BatchNorm. The action embedder is a 1x1 Conv1d
over the action token's stacked actions, then Linear to 4 x width, SiLU, Linear. The
output at frame t predicts z_{t+1}, trained teacher-forced with MSE; it plans with CEM
through its own rollout, one call per horizon step.

GCBC: the context of Qantara's BC (the current latent, up to two before it and the
executed action tokens between them) and the latent of a goal frame later in the same
episode (hindsight relabelling, GCSL-style: the offset and the context length are drawn
per training step); a small transformer conditioned on the goal reads them and regresses
the next action token.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from .layers import mlp_bn_head, rms_norm
from .predictor import PredictorConfig


class ReleaseAttention(nn.Module):
    """LeWM's attention: affine LayerNorm first, qkv without bias, output Linear + Dropout."""

    def __init__(self, cfg: PredictorConfig):
        super().__init__()
        inner = cfg.heads * cfg.head_dim
        self.h, self.dropout = cfg.heads, cfg.dropout
        self.norm = nn.LayerNorm(cfg.width)
        self.to_qkv = nn.Linear(cfg.width, 3 * inner, bias=False)
        self.to_out = nn.Sequential(nn.Linear(inner, cfg.width), nn.Dropout(cfg.dropout))

    def forward(self, x: torch.Tensor, causal: bool) -> torch.Tensor:
        B, N, _ = x.shape
        q, k, v = (
            t.view(B, N, self.h, -1).transpose(1, 2) for t in self.to_qkv(self.norm(x)).chunk(3, -1)
        )
        p = self.dropout if self.training else 0.0
        o = F.scaled_dot_product_attention(q, k, v, dropout_p=p, is_causal=causal)
        return self.to_out(o.transpose(1, 2).reshape(B, N, -1))


class ReleaseBlock(nn.Module):
    """LeWM's block: LayerNorm (no affine) + AdaLN-zero modulation around the attention and
    the feed-forward (which starts with its own LayerNorm and has two Dropouts)."""

    def __init__(self, cfg: PredictorConfig):
        super().__init__()
        W = cfg.width
        self.attn = ReleaseAttention(cfg)
        self.mlp = nn.Sequential(
            nn.LayerNorm(W),
            nn.Linear(W, cfg.mlp_dim),
            nn.GELU(),
            nn.Dropout(cfg.dropout),
            nn.Linear(cfg.mlp_dim, W),
            nn.Dropout(cfg.dropout),
        )
        self.norm1 = nn.LayerNorm(W, elementwise_affine=False, eps=1e-6)
        self.norm2 = nn.LayerNorm(W, elementwise_affine=False, eps=1e-6)
        self.ada = nn.Sequential(nn.SiLU(), nn.Linear(W, 6 * W))
        nn.init.zeros_(self.ada[1].weight)
        nn.init.zeros_(self.ada[1].bias)

    def forward(self, x: torch.Tensor, cond: torch.Tensor, causal: bool = True) -> torch.Tensor:
        sh1, sc1, g1, sh2, sc2, g2 = self.ada(cond).chunk(6, dim=-1)
        x = x + g1 * self.attn(self.norm1(x) * (1 + sc1) + sh1, causal)
        return x + g2 * self.mlp(self.norm2(x) * (1 + sc2) + sh2)


class ActionEmbedder(nn.Module):
    """LeWM's `Embedder`: a 1x1 Conv1d over an action token's stacked actions, then an MLP
    to 4 x width and back to width."""

    def __init__(self, action_dim: int, width: int, mlp_scale: int = 4):
        super().__init__()
        self.patch_embed = nn.Conv1d(action_dim, action_dim, kernel_size=1)
        self.embed = nn.Sequential(
            nn.Linear(action_dim, mlp_scale * width), nn.SiLU(), nn.Linear(mlp_scale * width, width)
        )

    def forward(self, a: torch.Tensor) -> torch.Tensor:
        """(B, T, A) -> (B, T, width)."""
        return self.embed(self.patch_embed(a.transpose(1, 2)).transpose(1, 2))


class LeWMPredictor(nn.Module):
    """(z_0..z_{n-1}, a_0..a_{n-1}) -> predictions of z_1..z_n, frame-causal."""

    def __init__(self, cfg: PredictorConfig, max_frames: int):
        super().__init__()
        self.cfg, W = cfg, cfg.width
        # the release's predictor works at the latent's width; a narrower or wider predictor
        # (the cpu preset's) reads and writes latents through a projection
        self.z_in = nn.Identity() if cfg.latent_dim == W else nn.Linear(cfg.latent_dim, W)
        self.pos = nn.Parameter(torch.randn(1, max_frames, W))
        self.action_emb = ActionEmbedder(cfg.action_dim, W)
        self.blocks = nn.ModuleList(ReleaseBlock(cfg) for _ in range(cfg.depth))
        self.norm = nn.LayerNorm(W)
        self.head = mlp_bn_head(W, cfg.head_hidden, cfg.latent_dim, zero_last=False)

    def forward(self, z: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """z (B, n, D) clean latents, actions (B, n, A) (a_t follows z_t) -> (B, n, D)."""
        n = z.shape[1]
        if n > self.pos.shape[1]:
            raise ValueError(f"LeWM predictor takes at most {self.pos.shape[1]} frames, got {n}")
        dt = self.pos.dtype  # inputs follow the weights (a bf16 copy for inference)
        z, actions = z.to(dt), actions.to(dt)
        x = self.z_in(z) + self.pos[:, :n]
        cond = self.action_emb(actions)
        for blk in self.blocks:
            x = blk(x, cond, causal=True)
        return self.head(self.norm(x))


def lewm_rollout(
    predictor: LeWMPredictor,
    z_hist: torch.Tensor,
    a_hist: torch.Tensor,
    actions: torch.Tensor,
    history: int,
) -> torch.Tensor:
    """LeWM's CEM rollout: one predictor call per action token, predictions fed back.

    z_hist (R, h, D) clean latents, a_hist (R, h-1, A) the actions between them, actions
    (R, H, A) the candidates. At most `history` latents are kept. Returns z_H (R, D).
    """
    z, a = z_hist, a_hist
    for i in range(actions.shape[1]):
        a_win = torch.cat([a, actions[:, i : i + 1]], 1)
        z_next = predictor(z, a_win)[:, -1]
        z = torch.cat([z, z_next[:, None]], 1)[:, -history:]
        a = a_win[:, -(history - 1) :] if history > 1 else a_win[:, :0]
    return z[:, -1]


class ConditionedBlock(nn.Module):
    """Pre-norm transformer block with AdaLN-zero modulation from a per-token condition."""

    def __init__(self, cfg: PredictorConfig):
        super().__init__()
        self.h, self.dh = cfg.heads, cfg.head_dim
        self.qkv = nn.Linear(cfg.width, 3 * cfg.heads * cfg.head_dim)
        self.out = nn.Linear(cfg.heads * cfg.head_dim, cfg.width)
        self.mlp = nn.Sequential(
            nn.Linear(cfg.width, cfg.mlp_dim), nn.GELU(), nn.Linear(cfg.mlp_dim, cfg.width)
        )
        self.ada = nn.Sequential(nn.SiLU(), nn.Linear(cfg.width, 6 * cfg.width))
        nn.init.zeros_(self.ada[1].weight)
        nn.init.zeros_(self.ada[1].bias)

    def attend(self, x: torch.Tensor) -> torch.Tensor:
        B, N, _ = x.shape
        q, k, v = self.qkv(x).view(B, N, 3, self.h, self.dh).permute(2, 0, 3, 1, 4).unbind(0)
        o = F.scaled_dot_product_attention(q, k, v)
        return self.out(o.transpose(1, 2).reshape(B, N, -1))

    def forward(self, x: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        sh1, sc1, g1, sh2, sc2, g2 = self.ada(cond).chunk(6, dim=-1)
        x = x + g1 * self.attend(rms_norm(x) * (1 + sc1) + sh1)
        return x + g2 * self.mlp(rms_norm(x) * (1 + sc2) + sh2)


class GCBCPolicy(nn.Module):
    """Context latents, the actions between them and a goal latent -> the next action token.

    Tokens: each context latent (position counted back from the current frame), each
    executed action token between them, the goal and a query token whose output is read;
    attention is over all of them (everything is observed). Every block is modulated by the
    goal's embedding (AdaLN-zero), so each of its parameters learns from the goal."""

    def __init__(self, cfg: PredictorConfig, max_context: int):
        super().__init__()
        self.cfg, W = cfg, cfg.width
        self.z_in = nn.Linear(cfg.latent_dim, W)
        self.a_in = nn.Linear(cfg.action_dim, W)
        self.goal_in = nn.Linear(cfg.latent_dim, W)
        self.z_pos = nn.Parameter(torch.randn(max_context, W) * 0.02)
        self.a_pos = nn.Parameter(torch.randn(max(max_context - 1, 1), W) * 0.02)
        self.query = nn.Parameter(torch.randn(W) * 0.02)
        self.blocks = nn.ModuleList(ConditionedBlock(cfg) for _ in range(cfg.depth))
        self.head = nn.Sequential(
            nn.Linear(W, cfg.head_hidden), nn.GELU(), nn.Linear(cfg.head_hidden, cfg.action_dim)
        )

    def forward(self, z: torch.Tensor, a: torch.Tensor, z_goal: torch.Tensor) -> torch.Tensor:
        """z (B, h, D) context latents (the last is the current frame), a (B, h-1, A) the
        actions between them, z_goal (B, D) -> the next action token (B, A)."""
        B, h, _ = z.shape
        if h > self.z_pos.shape[0]:
            raise ValueError(f"GCBC takes at most {self.z_pos.shape[0]} context latents, got {h}")
        back = torch.arange(h - 1, -1, -1, device=z.device)  # 0 = the current frame
        parts = [self.z_in(z) + self.z_pos[back]]
        if h > 1:
            parts.append(self.a_in(a) + self.a_pos[back[1:]])
        goal = self.goal_in(z_goal)[:, None]
        parts += [goal, self.query.expand(B, 1, -1)]
        x = torch.cat(parts, 1)
        cond = goal.expand_as(x)
        for blk in self.blocks:
            x = blk(x, cond)
        return self.head(rms_norm(x[:, -1]))

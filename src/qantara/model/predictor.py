"""The block-causal bridge-flow predictor f_theta over interleaved (a, z) tokens.

Each token gets its own time embedding, which drives AdaLN-zero modulation in
every block; RoPE encodes the block index; attention is block-causal and, by
default, modality-split (SPEC section 1). The keys and values of clean context
blocks can be returned and passed back (`KVCache`), which is exact because a
block-causal model never lets an earlier block see a later one.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from .layers import RotaryEmbedding, TimeEmbedding, mlp_bn_head, rms_norm
from .layout import ACTION, STATE, block_causal_mask, block_index, interleave, modality, split


@dataclass
class PredictorConfig:
    latent_dim: int = 192
    action_dim: int = 10  # one action token = frameskip x raw action dim
    width: int = 192
    depth: int = 6
    heads: int = 16
    head_dim: int = 64
    mlp_dim: int = 2048
    head_hidden: int = 2048  # state-head MLP hidden size
    dropout: float = 0.0
    split_attention: bool = True  # two key-modality passes, four output projections
    residual_head: bool = True  # x_hat = z_t + head(h), zero-initialised (identity at init)


@dataclass
class KVCache:
    """Per-layer keys/values of already-processed tokens, with their block ids and modality."""

    kv: list[tuple[torch.Tensor, torch.Tensor]]
    blocks: torch.Tensor  # (Nk,)
    mods: torch.Tensor  # (Nk,)


class Attention(nn.Module):
    def __init__(self, cfg: PredictorConfig):
        super().__init__()
        self.h, self.dh = cfg.heads, cfg.head_dim
        inner = cfg.heads * cfg.head_dim
        self.qkv = nn.Linear(cfg.width, 3 * inner, bias=False)
        self.q_norm = nn.RMSNorm(cfg.head_dim, eps=1e-6)
        self.k_norm = nn.RMSNorm(cfg.head_dim, eps=1e-6)
        self.rope = RotaryEmbedding(cfg.head_dim)
        self.split = cfg.split_attention
        self.dropout = cfg.dropout
        if self.split:
            # to_out[query modality][key modality]
            self.out_zz = nn.Linear(inner, cfg.width)
            self.out_za = nn.Linear(inner, cfg.width)  # action keys into state queries
            self.out_az = nn.Linear(inner, cfg.width)
            self.out_aa = nn.Linear(inner, cfg.width)
            nn.init.zeros_(self.out_za.weight)
            nn.init.zeros_(self.out_za.bias)
            with torch.no_grad():
                self.out_aa.weight.mul_(2**-0.5)
                self.out_az.weight.mul_(2**-0.5)
        else:
            self.out = nn.Linear(inner, cfg.width)

    def forward(self, x, q_blocks, prefix: tuple | None, masks: dict):
        """x (B, N, W) whole blocks of [a, z] tokens; masks from `attention_masks`."""
        B, N, _ = x.shape
        q, k, v = self.qkv(x).view(B, N, 3, self.h, self.dh).permute(2, 0, 3, 1, 4)
        q = self.rope(self.q_norm(q), q_blocks)
        k = self.rope(self.k_norm(k), q_blocks)
        new_kv = (k, v)
        if prefix is not None:
            pk, pv = prefix
            if pk.shape[0] != B:
                pk, pv = pk.expand(B, -1, -1, -1), pv.expand(B, -1, -1, -1)
            k, v = torch.cat([pk, k], 2), torch.cat([pv, v], 2)
        p = self.dropout if self.training else 0.0

        def attend(mask):
            o = F.scaled_dot_product_attention(q, k, v, attn_mask=mask, dropout_p=p)
            return o.transpose(1, 2).reshape(B, N, -1)

        if not self.split:
            return self.out(attend(masks["causal"])), new_kv
        o_z, o_a = attend(masks["state_keys"]), attend(masks["action_keys"])
        # each output projection runs only on the queries of its modality
        (oz_a, oz_z), (oa_a, oa_z) = split(o_z), split(o_a)
        out = interleave(
            self.out_az(oz_a) + self.out_aa(oa_a), self.out_zz(oz_z) + self.out_za(oa_z)
        )
        return out, new_kv


def attention_masks(q_blocks: torch.Tensor, k_blocks: torch.Tensor, k_mods: torch.Tensor) -> dict:
    """Block-causal mask, and its restrictions to state keys and to action keys."""
    causal = block_causal_mask(q_blocks, k_blocks)
    return {
        "causal": causal,
        "state_keys": causal & (k_mods == STATE),
        "action_keys": causal & (k_mods == ACTION),
    }


class Block(nn.Module):
    def __init__(self, cfg: PredictorConfig):
        super().__init__()
        self.attn = Attention(cfg)
        self.mlp = nn.Sequential(
            nn.Linear(cfg.width, cfg.mlp_dim),
            nn.GELU(),
            nn.Dropout(cfg.dropout),
            nn.Linear(cfg.mlp_dim, cfg.width),
        )
        self.ada = nn.Sequential(nn.SiLU(), nn.Linear(cfg.width, 6 * cfg.width))
        nn.init.zeros_(self.ada[1].weight)  # AdaLN-zero: every block starts as the identity
        nn.init.zeros_(self.ada[1].bias)

    def forward(self, x, temb, q_blocks, prefix, masks):
        if isinstance(temb, tuple):  # (table of distinct embeddings, index): few distinct taus
            table, inverse = temb
            mod = self.ada(table)[inverse]
        else:
            mod = self.ada(temb)
        sh1, sc1, g1, sh2, sc2, g2 = mod.chunk(6, dim=-1)
        a, kv = self.attn(rms_norm(x) * (1 + sc1) + sh1, q_blocks, prefix, masks)
        x = x + g1 * a
        x = x + g2 * self.mlp(rms_norm(x) * (1 + sc2) + sh2)
        return x, kv


class Predictor(nn.Module):
    """f_theta: noisy (a, z) tokens + per-token tau -> action velocity and next-latent estimate."""

    def __init__(self, cfg: PredictorConfig):
        super().__init__()
        self.cfg = cfg
        W = cfg.width
        self.z_in = nn.Linear(cfg.latent_dim, W)
        self.a_in = nn.Linear(cfg.action_dim, W)
        self.start_token = nn.Parameter(torch.randn(W))
        self.modality_emb = nn.Parameter(torch.randn(2, W) * 0.02)
        self.time_emb = TimeEmbedding(W)
        self.blocks = nn.ModuleList(Block(cfg) for _ in range(cfg.depth))
        self.state_head = mlp_bn_head(
            W, cfg.head_hidden, cfg.latent_dim, zero_last=cfg.residual_head
        )
        self.action_head = nn.Linear(W, cfg.action_dim)
        nn.init.zeros_(self.action_head.weight)
        nn.init.zeros_(self.action_head.bias)

    def forward(
        self,
        a_slots: torch.Tensor,
        z_slots: torch.Tensor,
        tau_a: torch.Tensor,
        tau_z: torch.Tensor,
        z_prev: torch.Tensor | None = None,
        first_block: int = 0,
        cache: KVCache | None = None,
        return_cache: bool = False,
        heads: bool = True,
    ):
        """Run blocks first_block .. first_block+n-1 (earlier ones may come from `cache`).

        a_slots (B, n, A): action-slot inputs (ignored on block 0: the start token);
        z_slots (B, n, D): state-slot inputs; tau_a, tau_z (B, n);
        z_prev (B, n, D): the clean previous latent z_t anchoring each block's residual.
        Returns v_a (B, n, A), z_hat (B, n, D) and, if asked, the cache including these tokens.
        With heads=False (building a cache of clean context) v_a and z_hat are None.
        """
        B, n, _ = z_slots.shape
        dev = z_slots.device
        a_tok = self.a_in(a_slots)
        if first_block == 0:
            a_tok = torch.cat([self.start_token.expand(B, 1, -1).to(a_tok.dtype), a_tok[:, 1:]], 1)
        z_tok = self.z_in(z_slots)
        x = interleave(a_tok + self.modality_emb[ACTION], z_tok + self.modality_emb[STATE])
        tau = interleave(tau_a, tau_z)
        if tau.numel() >= 64:
            # inference uses a handful of tau values: embed and modulate each once
            uniq, inverse = torch.unique(tau, return_inverse=True)
            temb = (
                (self.time_emb(uniq).to(x.dtype), inverse)
                if len(uniq) * 4 <= tau.numel()
                else self.time_emb(tau).to(x.dtype)
            )
        else:
            temb = self.time_emb(tau).to(x.dtype)
        q_blocks = block_index(2 * n, dev) + first_block
        q_mods = modality(2 * n, dev)
        if cache is not None:
            k_blocks, k_mods = torch.cat([cache.blocks, q_blocks]), torch.cat([cache.mods, q_mods])
        else:
            k_blocks, k_mods = q_blocks, q_mods
        masks = attention_masks(q_blocks, k_blocks, k_mods)  # shared by every layer
        new = []
        for i, blk in enumerate(self.blocks):
            prefix = cache.kv[i] if cache is not None else None
            x, kv = blk(x, temb, q_blocks, prefix, masks)
            new.append(kv)
        if not heads:
            v_a = z_hat = None
        else:
            v_a, z_hat = self._heads(x, z_prev)
        if not return_cache:
            return v_a, z_hat
        if cache is not None:
            kv = [
                (
                    torch.cat([pk.expand(B, -1, -1, -1) if pk.shape[0] != B else pk, k], 2),
                    torch.cat([pv.expand(B, -1, -1, -1) if pv.shape[0] != B else pv, v], 2),
                )
                for (pk, pv), (k, v) in zip(cache.kv, new)
            ]
        else:
            kv = new
        return v_a, z_hat, KVCache(kv, k_blocks, k_mods)

    def _heads(self, x, z_prev):
        x = rms_norm(x)
        h_a, h_z = split(x)
        v_a = self.action_head(h_a)
        delta = self.state_head(h_z)
        if self.cfg.residual_head:
            if z_prev is None:
                raise ValueError("residual state head needs z_prev (the clean previous latent)")
            z_hat = z_prev + delta
        else:
            z_hat = delta
        return v_a, z_hat


def index_cache(cache: KVCache, rows: torch.Tensor) -> KVCache:
    """Rows of a cache, e.g. the episode of each CEM candidate."""
    return KVCache([(k[rows], v[rows]) for k, v in cache.kv], cache.blocks, cache.mods)

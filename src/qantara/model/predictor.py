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

from .fused import QKVHeads
from .layers import RotaryEmbedding, TimeEmbedding, mlp_bn_head, rms_norm
from .layout import ACTION, STATE, block_causal_mask, block_index, interleave, modality, split


@dataclass
class PredictorConfig:
    latent_dim: int = 192  # D, equal to encoder.latent_dim
    action_dim: int = 10  # one action token = frameskip x raw action dim (set from the data)
    width: int = 192  # transformer width
    depth: int = 6  # transformer blocks
    heads: int = 16  # attention heads
    head_dim: int = 64  # size of each attention head
    mlp_dim: int = 2048  # MLP hidden size
    head_hidden: int = 2048  # state-head MLP hidden size
    dropout: float = 0.0  # after the attention's output projection and both MLP Linears, [0, 1)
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
        self.split = cfg.split_attention
        if self.split:
            # out_<query modality><key modality>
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

    def keys_values(self, x, rope):
        """Queries, keys, values (B, h, N, dh) with QK-norm and RoPE (`fused.QKVHeads`).

        Attention itself runs in fp32 whatever the weights' precision: its matrices are
        tiny, and tiny bf16 matmuls and conversions cost more than they save on a CPU.
        """
        return QKVHeads.apply(
            self.qkv(x), self.q_norm.weight, self.k_norm.weight, rope, self.h, 1e-6
        )

    def forward(
        self,
        x,
        rope,
        prefix: tuple | None,
        masks: dict,
        kernel: str | None = None,
        query: int | None = None,
    ):
        """x (B, N, W) whole blocks of [a, z] tokens; masks from `attention_masks`.
        query: only token `query`'s output (B, 1, W) is computed; keys and values are
        every token's.

        kernel: "explicit" (scores by hand, autograd's backward; the only one that takes a
        cached `prefix`) or "fused" (the library's kernel and its backward); None or "auto"
        picks "fused" on CUDA when gradients are on and there is no prefix, else
        "explicit". Training takes `train.attention_kernel`.
        """
        B, N, _ = x.shape
        q, k, v = self.keys_values(x, rope)
        bias = masks["split"] if self.split else masks["causal"]  # (S, N, Nk): 0 or -inf
        if query is not None:
            q, bias = q[:, :, query : query + 1], bias[:, query : query + 1]
        if kernel in (None, "auto"):
            fused = x.is_cuda and torch.is_grad_enabled() and prefix is None
            kernel = "fused" if fused else "explicit"
        if kernel == "fused":
            if prefix is not None:
                raise ValueError("the fused attention kernel takes no cached prefix")
            o = self._fused_attention(q, k, v, bias)
        elif kernel == "explicit":
            o = self._small_attention(q, k, v, prefix, bias)
        else:
            raise ValueError(
                f"attention kernel must be 'auto', 'fused' or 'explicit', got {kernel!r}"
            )
        S = bias.shape[0]
        if not self.split:
            o = o.transpose(1, 2).reshape(B, q.shape[2], -1).to(x.dtype)
            return self.out(o), (k, v)
        weight, bias_out = self.fused_out()
        if query is not None:  # one row per sample, [state-key | action-key] as below
            m = query % 2  # the query's modality
            o = o.view(B, self.h, S, self.dh).transpose(1, 2).reshape(B, -1).to(x.dtype)
            return torch.addmm(bias_out[m], o, weight[m])[:, None], (k, v)
        # rows grouped by query modality, each [state-key output | action-key output]:
        # (2, B*n, S*inner), then one batched matmul with both modalities' fused projections
        n = N // 2
        o = o.view(B, self.h, S, n, 2, self.dh).permute(4, 0, 3, 2, 1, 5)
        o = o.reshape(2, B * n, -1).to(x.dtype)
        out = torch.baddbmm(bias_out, o, weight)  # (2, B*n, W)
        return out.view(2, B, n, -1).permute(1, 2, 0, 3).reshape(B, N, -1), (k, v)

    def _fused_attention(self, q, k, v, bias):
        """The library kernel and its backward, one pass per key modality."""
        outs = [F.scaled_dot_product_attention(q, k, v, attn_mask=m) for m in bias]
        return torch.stack(outs, 2).flatten(2, 3)  # (B, h, S*N, dh)

    def _small_attention(self, q, k, v, prefix, bias):
        """Explicit scores, a few keys per query: they beat the fused kernel's per-row
        overhead on a CPU, and the split passes share one score matrix. A cached prefix
        is joined to this call's keys and values first: one product each way instead of
        two, and no scores to join (`results/speed/planning-joined-prefix.json`)."""
        if prefix is not None:
            B = k.shape[0]
            k = torch.cat([prefix[0].expand(B, -1, -1, -1), k], 2)
            v = torch.cat([prefix[1].expand(B, -1, -1, -1), v], 2)
        s = torch.add(bias, (q @ k.transpose(-1, -2))[:, :, None], alpha=self.dh**-0.5)
        # softmax by hand: the library kernel is several times slower on rows this short
        e = (s - s.amax(-1, keepdim=True)).exp()
        p = e / e.sum(-1, keepdim=True)
        return p.flatten(2, 3) @ v  # (B, h, S*N, Nk) @ (B, h, Nk, dh)

    def fused_out(self):
        """(2, S*inner, W) weights and (2, 1, W) biases, action queries first.

        Rebuilt on every training step; kept while the weights are unchanged at inference."""
        ps = (self.out_az, self.out_aa, self.out_zz, self.out_za)
        key = tuple((m.weight._version, m.weight.data_ptr(), m.bias._version) for m in ps)
        if torch.is_grad_enabled() or getattr(self, "_fused_key", None) != key:
            weight = torch.stack(
                [
                    torch.cat([self.out_az.weight, self.out_aa.weight], 1).t(),
                    torch.cat([self.out_zz.weight, self.out_za.weight], 1).t(),
                ]
            )
            bias = torch.stack(
                [self.out_az.bias + self.out_aa.bias, self.out_zz.bias + self.out_za.bias]
            )
            if torch.is_grad_enabled():
                return weight, bias[:, None]
            self._fused, self._fused_key = (weight.contiguous(), bias[:, None]), key
        return self._fused


def attention_masks(q_blocks: torch.Tensor, k_blocks: torch.Tensor, k_mods: torch.Tensor) -> dict:
    """Additive masks (0 where a query may attend, -inf elsewhere), shape (S, Nq, Nk):
    block-causal (S = 1), and split into its state-key and action-key parts (S = 2)."""
    causal = block_causal_mask(q_blocks, k_blocks)
    allowed = {
        "causal": causal[None],
        "split": torch.stack([causal & (k_mods == STATE), causal & (k_mods == ACTION)]),
    }
    return {
        k: torch.zeros(m.shape, device=m.device).masked_fill(~m, float("-inf"))
        for k, m in allowed.items()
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
            nn.Dropout(cfg.dropout),
        )
        self.dropout = cfg.dropout  # the release's placement: see PredictorConfig.dropout
        self.ada = nn.Sequential(nn.SiLU(), nn.Linear(cfg.width, 6 * cfg.width))
        nn.init.zeros_(self.ada[1].weight)  # AdaLN-zero: every block starts as the identity
        nn.init.zeros_(self.ada[1].bias)

    def forward(self, x, mod, rope, prefix, masks, kernel: str | None = None, query=None):
        """mod: this block's six AdaLN-zero tensors from `Predictor.modulations`; query:
        only that token's output (B, 1, W) is computed (`Attention.forward`)."""
        sh1, sc1, g1, sh2, sc2, g2 = mod
        a, kv = self.attn(torch.addcmul(sh1, rms_norm(x), sc1), rope, prefix, masks, kernel, query)
        a = F.dropout(a, self.dropout, self.training)
        if query is not None:
            one = slice(query, query + 1)
            x, g1, sh2, sc2, g2 = (t[:, one] for t in (x, g1, sh2, sc2, g2))
        x = torch.addcmul(x, g1, a)
        x = torch.addcmul(x, g2, self.mlp(torch.addcmul(sh2, rms_norm(x), sc2)))
        return x, kv

    def keys_values(self, x, mod, rope):
        """Only this block's keys and values (what a cache needs from the last block)."""
        sh1, sc1 = mod[:2]
        _, k, v = self.attn.keys_values(torch.addcmul(sh1, rms_norm(x), sc1), rope)
        return k, v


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
        self.rope = RotaryEmbedding(cfg.head_dim)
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
        kernel: str | None = None,
        only: str | None = None,
    ):
        """Run blocks first_block .. first_block+n-1 (earlier ones may come from `cache`).

        The two paths have names: `full` (every block from the start token, no cache) and
        `extend` (blocks after a cached context); `kernel` as in `Attention.forward`.

        a_slots (B, n, A): action-slot inputs (ignored on block 0: the start token);
        z_slots (B, n, D): state-slot inputs; tau_a, tau_z (B, n), or (1, n) when every
        row shares them (inference): the modulation is then computed once and broadcast;
        z_prev (B, n, D): the clean previous latent z_t anchoring each block's residual.
        Returns v_a (B, n, A), z_hat (B, n, D) and, if asked, the cache including these tokens.
        With heads=False (building a cache of clean context) v_a and z_hat are None.
        only="action" or "state": just the last block's v_a (B, 1, A) or z_hat (B, 1, D),
        the other None; the last layer then runs that one query (exact: no other output
        reads it), what every inference query needs.
        """
        if only not in (None, "action", "state"):
            raise ValueError(f"only must be None, 'action' or 'state', got {only!r}")
        if only is not None and (return_cache or not heads):
            raise ValueError("only= returns one head's output: no cache, heads on")
        B, n, _ = z_slots.shape
        dev, dt = z_slots.device, self.z_in.weight.dtype
        # inputs follow the weights' precision (a bf16 copy for fast inference)
        # but not the residual anchor: z_hat = z_prev + delta keeps z_prev's precision, so a
        # bf16 copy does not round every candidate's latent to 8 mantissa bits before CEM
        # ranks their distances to the goal
        a_slots, z_slots = a_slots.to(dt), z_slots.to(dt)
        a_tok = self.a_in(a_slots)
        if first_block == 0:
            a_tok = torch.cat([self.start_token.expand(B, 1, -1).to(a_tok.dtype), a_tok[:, 1:]], 1)
        z_tok = self.z_in(z_slots)
        x = interleave(a_tok + self.modality_emb[ACTION], z_tok + self.modality_emb[STATE])
        mods = self.modulations(interleave(tau_a, tau_z), x.dtype)
        q_blocks = block_index(2 * n, dev) + first_block
        q_mods = modality(2 * n, dev)
        if cache is not None:
            k_blocks, k_mods = torch.cat([cache.blocks, q_blocks]), torch.cat([cache.mods, q_mods])
        else:
            k_blocks, k_mods = q_blocks, q_mods
        masks = attention_masks(q_blocks, k_blocks, k_mods)  # shared by every layer
        rope = self.rope(q_blocks)
        last = len(self.blocks) - 1
        query = None if only is None else 2 * n - (2 if only == "action" else 1)
        new = []
        for i, blk in enumerate(self.blocks):
            if not heads and i == last:
                new.append(blk.keys_values(x, mods[i], rope))  # its outputs would go unused
                break
            prefix = cache.kv[i] if cache is not None else None
            x, kv = blk(x, mods[i], rope, prefix, masks, kernel, query if i == last else None)
            new.append(kv)
        if not heads:
            v_a = z_hat = None
        elif only == "action":
            v_a, z_hat = self.action_head(rms_norm(x)), None
        elif only == "state":
            v_a, z_hat = None, self._state(rms_norm(x), None if z_prev is None else z_prev[:, -1:])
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

    def modulations(self, taus: torch.Tensor, dtype: torch.dtype) -> list[tuple[torch.Tensor, ...]]:
        """Every block's AdaLN-zero (shift, 1 + scale, gate) x 2 for per-token taus (B, N).

        Most tokens share a tau (clean context and pinned axes sit at exactly 0 or 1, and
        inference passes one row for all), so the time embedding and one matmul for all
        blocks' modulations run on the distinct values only, then are gathered per token.
        """
        uniq, inverse = torch.unique(taus, return_inverse=True)
        h = F.silu(self.time_emb(uniq).to(dtype))
        weight = torch.cat([b.ada[1].weight for b in self.blocks])
        bias = torch.cat([b.ada[1].bias for b in self.blocks])
        W = self.cfg.width
        one = torch.zeros(6 * W, dtype=bias.dtype, device=bias.device)
        one[W : 2 * W] = 1
        one[4 * W : 5 * W] = 1
        mod = F.linear(h, weight, bias + one.repeat(len(self.blocks)))
        # gathered per piece, never as one (tokens, 6 W depth) tensor: a chunk's backward is
        # a cat of its pieces' gradients, which at that size cost more than the gathers
        idx = inverse.flatten()
        pieces = [m.index_select(0, idx).view(*taus.shape, W) for m in mod.split(W, dim=-1)]
        return [tuple(pieces[6 * i : 6 * i + 6]) for i in range(len(self.blocks))]

    def full(
        self,
        a_slots: torch.Tensor,
        z_slots: torch.Tensor,
        tau_a: torch.Tensor,
        tau_z: torch.Tensor,
        z_prev: torch.Tensor | None = None,
        kernel: str = "auto",
        only: str | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Every block from the start token, no cache -> (v_a, z_hat).

        Training passes `train.attention_kernel`; the reference inference path (no cache)
        uses "explicit", which is faster on a CPU for short rows.
        """
        return self(a_slots, z_slots, tau_a, tau_z, z_prev, kernel=kernel, only=only)

    def extend(
        self,
        a_slots: torch.Tensor,
        z_slots: torch.Tensor,
        tau_a: torch.Tensor,
        tau_z: torch.Tensor,
        cache: KVCache,
        first_block: int,
        z_prev: torch.Tensor | None = None,
        return_cache: bool = False,
        heads: bool = True,
        only: str | None = None,
    ):
        """Blocks first_block.. after a cached context (inference): the explicit kernel,
        the only one that attends to a cache. Returns (v_a, z_hat[, cache])."""
        return self(
            a_slots,
            z_slots,
            tau_a,
            tau_z,
            z_prev,
            first_block=first_block,
            cache=cache,
            return_cache=return_cache,
            heads=heads,
            kernel="explicit",
            only=only,
        )

    def context_cache(self, a_slots: torch.Tensor, z: torch.Tensor, taus: torch.Tensor) -> KVCache:
        """Keys and values of a clean context window from block 0 (no heads are run)."""
        return self(
            a_slots, z, taus, taus, first_block=0, return_cache=True, heads=False, kernel="explicit"
        )[2]

    def _heads(self, x, z_prev):
        h_a, h_z = split(rms_norm(x))
        return self.action_head(h_a), self._state(h_z, z_prev)

    def _state(self, h_z, z_prev):
        """The state head on normalised state-slot features: z_hat = z_prev + head(h)."""
        delta = self.state_head(h_z)
        if not self.cfg.residual_head:
            return delta
        if z_prev is None:
            raise ValueError("residual state head needs z_prev (the clean previous latent)")
        return z_prev + delta.to(z_prev.dtype)


def index_cache(cache: KVCache, rows: torch.Tensor) -> KVCache:
    """Rows of a cache, e.g. the episode of each CEM candidate."""
    return KVCache([(k[rows], v[rows]) for k, v in cache.kv], cache.blocks, cache.mods)

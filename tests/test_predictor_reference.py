"""The predictor against a plain, obviously correct implementation of the same model.

The reference follows SPEC section 1 token by token: per-token AdaLN-zero, QK-norm,
RoPE on block indices as explicit pair rotations, block-causal attention as one masked
softmax per key modality with its own output projection, and the residual state head.
It shares only the parameters with `Predictor`, none of its tricks (distinct-tau
modulation, fused output projections, complex RoPE, the fused kernel).
"""

import math

import pytest
import torch

from qantara.model.layout import ACTION, STATE
from qantara.model.world_model import WorldModel

from .conftest import randomise_zero_init, tiny_config


def _rms(x, weight=None):
    y = x / torch.sqrt(x.pow(2).mean(-1, keepdim=True) + 1e-6)
    return y if weight is None else y * weight


def _rotate(x, blocks, inv_freq):
    """x (B, N, H, dh): pair (x[2i], x[2i+1]) of token j rotated by blocks[j] * inv_freq[i]."""
    ang = blocks[:, None].float() * inv_freq  # (N, dh/2)
    cos, sin = ang.cos()[None, :, None], ang.sin()[None, :, None]
    x0, x1 = x[..., 0::2], x[..., 1::2]
    out = torch.empty_like(x)
    out[..., 0::2] = x0 * cos - x1 * sin
    out[..., 1::2] = x0 * sin + x1 * cos
    return out


def reference(pred, a_slots, z_slots, tau_a, tau_z, z_prev):
    B, n, _ = z_slots.shape
    N = 2 * n
    a_tok = pred.a_in(a_slots)
    a_tok = torch.cat([pred.start_token.expand(B, 1, -1), a_tok[:, 1:]], 1)
    z_tok = pred.z_in(z_slots)
    x = torch.empty(B, N, pred.cfg.width)
    x[:, 0::2] = a_tok + pred.modality_emb[ACTION]
    x[:, 1::2] = z_tok + pred.modality_emb[STATE]
    tau = torch.empty(B, N)
    tau[:, 0::2], tau[:, 1::2] = tau_a, tau_z
    temb = pred.time_emb(tau)  # every token its own embedding
    blocks = torch.arange(N) // 2
    mods = torch.arange(N) % 2
    H, dh = pred.cfg.heads, pred.cfg.head_dim
    for blk in pred.blocks:
        sh1, sc1, g1, sh2, sc2, g2 = blk.ada(temb).chunk(6, -1)
        h = _rms(x) * (1 + sc1) + sh1
        att = blk.attn
        q, k, v = att.qkv(h).view(B, N, 3, H, dh).unbind(2)
        q = _rotate(_rms(q, att.q_norm.weight), blocks, pred.rope.inv_freq)
        k = _rotate(_rms(k, att.k_norm.weight), blocks, pred.rope.inv_freq)
        q, k, v = (t.transpose(1, 2) for t in (q, k, v))  # (B, H, N, dh)
        out = torch.zeros_like(x)
        proj = {
            (STATE, STATE): att.out_zz,
            (STATE, ACTION): att.out_za,
            (ACTION, STATE): att.out_az,
            (ACTION, ACTION): att.out_aa,
        }
        for key_mod in (STATE, ACTION):
            allowed = (blocks[None, :] <= blocks[:, None]) & (mods[None, :] == key_mod)
            s = (q @ k.transpose(-1, -2)) / math.sqrt(dh)
            p = s.masked_fill(~allowed, float("-inf")).softmax(-1)
            o = (p @ v).transpose(1, 2).reshape(B, N, H * dh)
            for query_mod in (STATE, ACTION):
                rows = mods == query_mod
                out[:, rows] = out[:, rows] + proj[(query_mod, key_mod)](o[:, rows])
        x = x + g1 * out
        x = x + g2 * blk.mlp(_rms(x) * (1 + sc2) + sh2)
    x = _rms(x)
    v_a = pred.action_head(x[:, 0::2])
    z_hat = z_prev + pred.state_head(x[:, 1::2])
    return v_a, z_hat


@pytest.mark.parametrize("kernel", ["fused", "explicit"])
def test_predictor_outputs_and_gradients_match_the_plain_reference(kernel):
    torch.manual_seed(0)
    cfg = tiny_config()
    pred = randomise_zero_init(WorldModel(cfg).predictor).train()
    B, n, D, A = 6, 4, cfg.predictor.latent_dim, cfg.predictor.action_dim
    a, z, zp = torch.randn(B, n, A), torch.randn(B, n, D), torch.randn(B, n, D)
    # taus as training draws them: many exactly 0 or 1 (shared), the rest distinct
    ta = torch.rand(B, n).where(torch.rand(B, n) < 0.5, torch.ones(B, n))
    tz = torch.rand(B, n).where(torch.rand(B, n) < 0.5, torch.zeros(B, n))
    target_v, target_z = torch.randn(B, n, A), torch.randn(B, n, D)

    def grads(fn):
        pred.zero_grad()
        v_a, z_hat = fn()
        ((v_a - target_v).pow(2).mean() + (z_hat - target_z).pow(2).mean()).backward()
        return v_a.detach(), z_hat.detach(), {k: p.grad.clone() for k, p in pred.named_parameters()}

    v_r, z_r, g_r = grads(lambda: reference(pred, a, z, ta, tz, zp))
    v_p, z_p, g_p = grads(lambda: pred.full(a, z, ta, tz, z_prev=zp, kernel=kernel))
    torch.testing.assert_close(v_p, v_r, atol=1e-5, rtol=1e-4)
    torch.testing.assert_close(z_p, z_r, atol=1e-5, rtol=1e-4)
    assert set(g_p) == set(g_r)
    for name in g_r:
        assert g_r[name].abs().sum() > 0, name  # every parameter reaches the loss
        torch.testing.assert_close(g_p[name], g_r[name], atol=1e-5, rtol=1e-4, msg=name)


def test_distinct_tau_modulation_equals_the_per_token_one():
    cfg = tiny_config()
    pred = randomise_zero_init(WorldModel(cfg).predictor)
    taus = torch.tensor([[1.0, 0.3, 1.0, 0.0], [0.3, 0.0, 1.0, 0.7]])
    mods = pred.modulations(taus, torch.float32)
    temb = pred.time_emb(taus)
    for blk, got in zip(pred.blocks, mods):
        want = list(blk.ada(temb).chunk(6, -1))
        want[1], want[4] = want[1] + 1, want[4] + 1
        for g, w in zip(got, want):
            torch.testing.assert_close(g, w, atol=1e-6, rtol=1e-5)


@pytest.mark.parametrize("used", ["qkv", "qv"])
def test_fused_qkv_heads_match_the_plain_ops(used):
    """`fused.QKVHeads` (hand-written backward) against QK-norm and RoPE written plainly,
    also when one output gets no gradient (its backward then sees None)."""
    from qantara.model.fused import QKVHeads

    torch.manual_seed(0)
    B, N, H, dh = 3, 6, 2, 8
    qkv = torch.randn(B, N, 3 * H * dh, requires_grad=True)
    wq = (1 + 0.3 * torch.randn(dh)).requires_grad_()
    wk = (1 + 0.3 * torch.randn(dh)).requires_grad_()
    blocks = torch.arange(N) // 2
    inv_freq = 1e4 ** (-torch.arange(0, dh, 2).float() / dh)
    ang = blocks[:, None].float() * inv_freq
    rotation = torch.polar(torch.ones_like(ang), ang)

    def plain():
        q, k, v = qkv.view(B, N, 3, H, dh).unbind(2)
        q = _rotate(_rms(q, wq), blocks, inv_freq).transpose(1, 2)
        k = _rotate(_rms(k, wk), blocks, inv_freq).transpose(1, 2)
        return q, k, v.transpose(1, 2)

    def grads(fn):
        for t in (qkv, wq, wk):
            t.grad = None
        outs = fn()
        weights = [
            torch.randn(o.shape, generator=torch.Generator().manual_seed(i))
            for i, o in enumerate(outs)
        ]
        loss = sum((o * w).sum() for o, w, name in zip(outs, weights, "qkv") if name in used)
        loss.backward()
        grads = [torch.zeros_like(t) if t.grad is None else t.grad for t in (qkv, wq, wk)]
        return [o.detach() for o in outs], grads

    out_p, grad_p = grads(plain)
    out_f, grad_f = grads(lambda: QKVHeads.apply(qkv, wq, wk, rotation, H, 1e-6))
    for a, b in zip(out_f + grad_f, out_p + grad_p):
        torch.testing.assert_close(a, b, atol=1e-5, rtol=1e-4)
    assert all(o.is_contiguous() for o in out_f)


@pytest.mark.parametrize("split", [True, False])
@pytest.mark.parametrize("kernel", ["explicit", "fused"])
def test_one_output_queries_equal_the_last_block_of_every_output(split, kernel):
    """only="action" / "state" runs the last layer on one query: the same numbers as the
    last block's outputs of the whole call, uncached and after a cache."""
    torch.manual_seed(1)
    cfg = tiny_config()
    cfg.predictor.split_attention = split
    pred = randomise_zero_init(WorldModel(cfg).predictor).eval()
    B, n, D, A = 5, 4, cfg.predictor.latent_dim, cfg.predictor.action_dim
    a, z, zp = torch.randn(B, n, A), torch.randn(B, n, D), torch.randn(B, n, D)
    ta, tz = torch.rand(B, n), torch.rand(B, n)
    with torch.no_grad():
        v_all, z_all = pred.full(a, z, ta, tz, z_prev=zp, kernel=kernel)
        v_one, none_z = pred.full(a, z, ta, tz, z_prev=zp, kernel=kernel, only="action")
        none_v, z_one = pred.full(a, z, ta, tz, z_prev=zp, kernel=kernel, only="state")
        assert none_z is None and none_v is None
        torch.testing.assert_close(v_one, v_all[:, -1:], atol=1e-6, rtol=1e-5)
        torch.testing.assert_close(z_one, z_all[:, -1:], atol=1e-6, rtol=1e-5)
        # after a cache of the first n - 1 blocks: the target block alone
        ones = torch.ones(B, n - 1)
        cache = pred.context_cache(a[:, :-1], z[:, :-1], ones)
        ta2, tz2 = torch.cat([ones, ta[:, -1:]], 1), torch.cat([ones, tz[:, -1:]], 1)
        v_all, z_all = pred.full(a, z, ta2, tz2, z_prev=zp, kernel="explicit")
        last = (a[:, -1:], z[:, -1:], ta[:, -1:], tz[:, -1:])
        kw = {"cache": cache, "first_block": n - 1, "z_prev": zp[:, -1:]}
        v_c, _ = pred.extend(*last, **kw, only="action")
        _, z_c = pred.extend(*last, **kw, only="state")
        torch.testing.assert_close(v_c, v_all[:, -1:], atol=1e-5, rtol=1e-5)
        torch.testing.assert_close(z_c, z_all[:, -1:], atol=1e-5, rtol=1e-5)
    with pytest.raises(ValueError, match="only"):
        pred.full(a, z, ta, tz, z_prev=zp, only="both")

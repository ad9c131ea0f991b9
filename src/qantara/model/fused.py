"""Attention heads from the qkv projection in one op with a hand-written backward.

QK-norm and RoPE on a (B, N, 3, h, dh) projection are a dozen elementwise ops, each
its own autograd node, plus the split, stack and transposes around them; on a CPU each
is a pass over a 21 MB tensor at the paper preset for 64 features of work, and a
profile of the paper predictor's training step put them at a third of it. Here the
forward is five passes and the backward about ten, with each gradient written once
into one (B, N, 3, h, dh) buffer. `tests/test_predictor_reference.py` checks values
and gradients against plain ops and the whole predictor against the plain model.
"""

from __future__ import annotations

import torch


class QKVHeads(torch.autograd.Function):
    """qkv (B, N, 3*h*dh) -> q, k, v (B, h, N, dh) contiguous, float32: q and k
    RMS-normalised over dh with their weights, then rotated by `rotation` (N, dh/2)
    complex; v as it is (what SPEC section 1's QK-norm and RoPE do to the heads)."""

    @staticmethod
    def forward(ctx, qkv, q_weight, k_weight, rotation, heads: int, eps: float):
        B, N, _ = qkv.shape
        x = qkv.float().view(B, N, 3, heads, -1)
        dh = x.shape[-1]
        qk = x[:, :, :2]  # (B, N, 2, h, dh), a view
        weight = torch.stack([q_weight, k_weight]).float()[:, None]  # (2, 1, dh)
        r = torch.linalg.vector_norm(qk, dim=-1, keepdim=True).div_(dh**0.5).square_()
        r = r.add_(eps).rsqrt_()  # (B, N, 2, h, 1)
        y = (qk * r).mul_(weight)
        rot = rotation[:, None, None]  # (N, 1, 1, dh/2)
        ctx.save_for_backward(qkv, r, weight, rotation)
        ctx.heads = heads
        ctx.set_materialize_grads(False)  # an unused output's gradient comes as None
        if torch.compiler.is_compiling():
            # the same rotation, written out functionally: inductor cannot write into a
            # complex view of a buffer (it returns garbage), and fuses the copies anyway
            qk_out = torch.view_as_real(_complex(y) * rot).flatten(-2)
            q, k = qk_out.permute(2, 0, 3, 1, 4).contiguous()
            return q, k, x[:, :, 2].transpose(1, 2).contiguous()
        out = torch.empty(3, B, heads, N, dh, dtype=torch.float32, device=qkv.device)
        target = _complex(out[:2].permute(1, 3, 0, 2, 4))  # q, k in (B, N, 2, h, dh) order
        torch.mul(_complex(y), rot, out=target)
        out[2].copy_(x[:, :, 2].transpose(1, 2))
        return out[0], out[1], out[2]

    @staticmethod
    @torch.autograd.function.once_differentiable
    def backward(ctx, gq, gk, gv):
        qkv, r, weight, rotation = ctx.saved_tensors
        B, N, _ = qkv.shape
        x = qkv.float().view(B, N, 3, ctx.heads, -1)
        grad = torch.empty_like(x)  # (B, N, 3, h, dh), the one buffer every piece lands in
        if gv is None:
            grad[:, :, 2] = 0
        else:
            grad[:, :, 2] = gv.transpose(1, 2)
        # g (B, N, 2, h, dh): q's and k's gradients with the rotation undone (its inverse
        # is its conjugate), each written once into its half
        g = torch.empty_like(x[:, :, :2])
        unrotate = rotation[:, None].conj()  # (N, 1, dh/2)
        for i, gi in enumerate((gq, gk)):
            if gi is None:
                g[:, :, i] = 0
                continue
            gi = gi if gi.stride(-1) == 1 else gi.contiguous()
            torch.mul(_complex(gi.transpose(1, 2)), unrotate, out=_complex(g[:, :, i]))
        xhat = x[:, :, :2] * r
        prod = torch.empty_like(xhat)
        torch.mul(g, xhat, out=prod)  # contiguous, so the sum over rows below is fast
        grad_weight = prod.view(B * N, 2, -1, prod.shape[-1]).sum(0).sum(1)  # (2, dh)
        g = g.mul_(weight)  # the gradient with respect to xhat
        dot = torch.mul(g, xhat, out=prod).mean(-1, keepdim=True)
        # d x = r (g - xhat <g, xhat> / dh), written straight into its part of the buffer
        torch.addcmul(g.mul_(r), xhat, r * dot, value=-1, out=grad[:, :, :2])
        grad_weight = grad_weight.to(qkv.dtype)
        grad_qkv = grad.view(B, N, -1).to(qkv.dtype)
        return grad_qkv, grad_weight[0], grad_weight[1], None, None, None


def _complex(x: torch.Tensor) -> torch.Tensor:
    """Adjacent pairs of the last dimension as complex numbers (a view)."""
    return torch.view_as_complex(x.unflatten(-1, (-1, 2)))

"""torch.distributed helpers shared by the model (synchronised BatchNorm statistics) and
training (SIGReg over the global batch, every rank stopping together).

Every collective inside forward / backward runs on a process group of our own, so it
never interleaves with DDP's asynchronous gradient all-reduces on the default group.
"""

from __future__ import annotations

import torch
import torch.distributed as dist


def rank_and_world() -> tuple[int, int]:
    if dist.is_available() and dist.is_initialized():
        return dist.get_rank(), dist.get_world_size()
    return 0, 1


def world_size() -> int:
    return rank_and_world()[1]


_AUX_GROUP = None


def aux_group():
    """A process group of our own for collectives inside forward/backward.

    DDP all-reduces gradient buckets asynchronously on the default group while
    backward still runs; collectives of ours on that same group could interleave
    with them in a different order on each rank. A separate group keeps them apart.
    """
    global _AUX_GROUP
    if _AUX_GROUP is None:
        _AUX_GROUP = dist.new_group()
    return _AUX_GROUP


class SumWithGrad(torch.autograd.Function):
    """all_reduce(SUM) with the matching backward (the gradient is summed too)."""

    @staticmethod
    def forward(ctx, x):
        x = x.contiguous().clone()
        dist.all_reduce(x, group=aux_group())
        return x

    @staticmethod
    def backward(ctx, grad):
        grad = grad.contiguous().clone()
        dist.all_reduce(grad, group=aux_group())
        return grad


class GatherWithGrad(torch.autograd.Function):
    """all_gather whose backward sums every rank's gradient for this rank's slice.

    (torch.distributed.nn's all_gather routes its backward through all_to_all,
    which gave wrong gradients under gloo in our DDP equivalence test.)
    """

    @staticmethod
    def forward(ctx, x):
        world = dist.get_world_size()
        parts = [torch.empty_like(x) for _ in range(world)]
        dist.all_gather(parts, x.contiguous(), group=aux_group())
        ctx.rank, ctx.n = dist.get_rank(), x.shape[0]
        return torch.cat(parts, 0)

    @staticmethod
    def backward(ctx, grad):
        grad = grad.contiguous().clone()
        dist.all_reduce(grad, group=aux_group())
        return grad[ctx.rank * ctx.n : (ctx.rank + 1) * ctx.n]


def all_gather_with_grad(x: torch.Tensor) -> list[torch.Tensor]:
    return [GatherWithGrad.apply(x)]


def all_ranks_agree(ok: bool, world: int) -> bool:
    """True only if every rank says ok, so that all ranks stop together."""
    if world == 1:
        return ok
    flag = torch.tensor([0.0 if ok else 1.0])
    dist.all_reduce(flag, op=dist.ReduceOp.MAX)
    return flag.item() == 0.0

"""Building blocks: RMSNorm, RoPE on block indices, sinusoidal time embedding, fp32 GroupNorm."""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from ..distributed import SumWithGrad, world_size


def rms_norm(x: torch.Tensor, eps: float = 1e-6) -> torch.Tensor:
    """RMSNorm without affine parameters (the AdaLN modulation supplies scale/shift)."""
    return F.rms_norm(x, (x.shape[-1],), eps=eps)


class Float32Tables(nn.Module):
    """A module whose frequency tables stay float32 under `.to(dtype)`.

    A bf16 copy of the predictor would otherwise round its sinusoid and RoPE
    frequencies to 8 bits of mantissa: phase errors of radians at tau x 1000.
    """

    def _apply(self, fn, recurse=True):
        super()._apply(fn, recurse)
        for name, table in self.float32_tables().items():
            setattr(self, name, table.to(getattr(self, name).device))
        return self

    def float32_tables(self) -> dict[str, torch.Tensor]:
        raise NotImplementedError


class RotaryEmbedding(Float32Tables):
    """RoPE over the head dimension, indexed by integer block positions (base 1e4)."""

    def __init__(self, head_dim: int, base: float = 1e4):
        super().__init__()
        self.head_dim, self.base = head_dim, base
        self.register_buffer("inv_freq", self.float32_tables()["inv_freq"], persistent=False)

    def float32_tables(self) -> dict[str, torch.Tensor]:
        d = self.head_dim
        return {"inv_freq": self.base ** (-torch.arange(0, d, 2, dtype=torch.float32) / d)}

    def angles(self, pos: torch.Tensor) -> torch.Tensor:
        """pos (N,) block indices -> rotation angles (N, Dh/2), float32."""
        return pos.to(torch.float32)[:, None] * self.inv_freq

    def forward(self, pos: torch.Tensor) -> torch.Tensor:
        """pos (N,) block indices -> unit complex rotations (N, Dh/2), once per forward."""
        ang = self.angles(pos)
        return torch.polar(torch.ones_like(ang), ang)


class TimeEmbedding(Float32Tables):
    """tau * 1000 -> [cos, sin] of 128 frequencies -> Linear -> SiLU -> Linear."""

    def __init__(self, width: int, freq_dim: int = 256, max_period: float = 1e4):
        super().__init__()
        self.half, self.max_period = freq_dim // 2, max_period
        self.register_buffer("freqs", self.float32_tables()["freqs"], persistent=False)
        self.mlp = nn.Sequential(nn.Linear(freq_dim, width), nn.SiLU(), nn.Linear(width, width))

    def float32_tables(self) -> dict[str, torch.Tensor]:
        i = torch.arange(self.half, dtype=torch.float32)
        return {"freqs": torch.exp(-math.log(self.max_period) * i / self.half)}

    def sinusoid(self, tau: torch.Tensor) -> torch.Tensor:
        """tau (...) -> [cos, sin] features (..., freq_dim), computed in float32."""
        ang = (tau.float() * 1000.0)[..., None] * self.freqs
        return torch.cat([ang.cos(), ang.sin()], dim=-1)

    def forward(self, tau: torch.Tensor) -> torch.Tensor:
        # bf16 weights: the float32 features are rounded once, after the phase is exact
        return self.mlp(self.sinusoid(tau).to(self.mlp[0].weight.dtype))


def mlp_bn_head(width: int, hidden: int, out: int, zero_last: bool) -> nn.Sequential:
    """MLP with BatchNorm1d over all tokens: the projector and the state head."""
    last = nn.Linear(hidden, out)
    if zero_last:
        nn.init.zeros_(last.weight)
        nn.init.zeros_(last.bias)
    return nn.Sequential(nn.Linear(width, hidden), TokenBatchNorm(hidden), nn.GELU(), last)


class TokenBatchNorm(nn.BatchNorm1d):
    """BatchNorm1d over every leading dimension: (..., C) -> (..., C).

    Under torch.distributed the batch statistics are those of the global batch
    (summed across ranks with gradient), so data-parallel training computes the
    same function as one process on the whole batch.
    """

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        shape = x.shape
        x2 = x.reshape(-1, shape[-1])
        if not (self.training and world_size() > 1):
            return super().forward(x2).reshape(shape)
        xf = x2.float()
        n = torch.tensor([float(len(xf))], device=x.device)
        stats = SumWithGrad.apply(torch.cat([xf.sum(0), (xf * xf).sum(0), n]))
        C = shape[-1]
        N = stats[-1]
        mean = stats[:C] / N
        var = (stats[C : 2 * C] / N - mean * mean).clamp_min(0)
        with torch.no_grad():
            m = self.momentum
            self.running_mean.mul_(1 - m).add_(m * mean)
            self.running_var.mul_(1 - m).add_(m * var * N / (N - 1).clamp_min(1))
            self.num_batches_tracked += 1
        y = (xf - mean) / torch.sqrt(var + self.eps) * self.weight + self.bias
        return y.to(x.dtype).reshape(shape)


class Float32GroupNorm(nn.GroupNorm):
    """GroupNorm computed in fp32 and returned in its input's dtype.

    CPU autocast leaves group_norm in the dtype it is given, so after a bf16 conv it ran in
    bf16, which on an AVX512-BF16 CPU made the cpu encoder's bf16 step 1.2x slower than this
    (results/speed/groupnorm-autocast.json). In fp32 it is nn.GroupNorm.
    """

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if x.dtype == torch.float32:
            return super().forward(x)
        w = None if self.weight is None else self.weight.float()
        b = None if self.bias is None else self.bias.float()
        return F.group_norm(x.float(), self.num_groups, w, b, self.eps).to(x.dtype)

"""Frame encoders E_phi: pixels -> one latent per frame (CLS / pooled feature + projector)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import torch
import torch.nn.functional as F
from torch import nn

from ..errors import ConfigError
from .layers import Float32GroupNorm, mlp_bn_head

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


@dataclass
class EncoderConfig:
    kind: Literal["vit", "cnn"] = "vit"  # vit (the paper's ViT-tiny) or cnn (strided, for CPUs)
    image_size: int = 224  # frames are resized to this many pixels a side
    patch: int = 14  # ViT patch side in pixels (vit only)
    width: int = 192  # ViT token width (vit only)
    depth: int = 12  # ViT blocks (vit only)
    heads: int = 3  # ViT attention heads (vit only)
    mlp_dim: int = 768  # ViT MLP hidden size (vit only)
    cnn_channels: tuple[int, ...] = (32, 64, 128, 256)  # channels of each stride-2 stage (cnn)
    # first stage's downsampling (cnn): 2, a 4x4 stride-2 conv like every later stage, or 4,
    # a 4x4 stride-4 patchify conv, which skips the full-resolution feature maps whose
    # elementwise work (norm, activation and their backward) dominated the step
    cnn_stem: Literal[2, 4] = 2
    latent_dim: int = 192  # D: size of a frame's latent z
    projector_hidden: int = 2048  # hidden size of the BatchNorm MLP projector onto z


def preprocess(pixels: torch.Tensor, size: int) -> torch.Tensor:
    """uint8 (N, H, W, 3) -> ImageNet-normalised float (N, 3, size, size)."""
    if pixels.dtype != torch.uint8:
        raise TypeError(f"pixels must be uint8, got {pixels.dtype}")
    x = pixels.permute(0, 3, 1, 2).float().div_(255.0)
    if x.shape[-1] != size or x.shape[-2] != size:
        x = F.interpolate(
            x, size=(size, size), mode="bilinear", align_corners=False, antialias=True
        )
    mean = torch.tensor(IMAGENET_MEAN, device=x.device).view(1, 3, 1, 1)
    std = torch.tensor(IMAGENET_STD, device=x.device).view(1, 3, 1, 1)
    return (x - mean) / std


class ViTBackbone(nn.Module):
    """Plain pre-norm ViT; returns the CLS token."""

    def __init__(self, cfg: EncoderConfig):
        super().__init__()
        if cfg.image_size % cfg.patch:
            raise ConfigError(f"image_size {cfg.image_size} is not a multiple of patch {cfg.patch}")
        n = (cfg.image_size // cfg.patch) ** 2
        self.patch_embed = nn.Conv2d(3, cfg.width, cfg.patch, cfg.patch)
        self.cls = nn.Parameter(torch.zeros(1, 1, cfg.width))
        self.pos = nn.Parameter(torch.randn(1, n + 1, cfg.width) * 0.02)
        layer = nn.TransformerEncoderLayer(
            cfg.width,
            cfg.heads,
            cfg.mlp_dim,
            dropout=0.0,
            activation="gelu",
            batch_first=True,
            norm_first=True,
        )
        self.blocks = nn.TransformerEncoder(layer, cfg.depth, enable_nested_tensor=False)
        self.norm = nn.LayerNorm(cfg.width)
        self.out_dim = cfg.width

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = self.patch_embed(x).flatten(2).transpose(1, 2)
        x = torch.cat([self.cls.expand(len(x), -1, -1), x], 1) + self.pos
        return self.norm(self.blocks(x))[:, 0]


class CNNBackbone(nn.Module):
    """Strided conv stack + global average pool: a fraction of a ViT's cost at 64 px.

    Each stage halves the resolution (the first by `cnn_stem`) and adds a 3x3 conv,
    each conv followed by GroupNorm and GELU."""

    def __init__(self, cfg: EncoderConfig):
        super().__init__()
        if cfg.cnn_stem not in (2, 4):
            raise ConfigError(f"encoder.cnn_stem must be 2 or 4, got {cfg.cnn_stem!r}")
        layers, c_in = [], 3
        for i, c in enumerate(cfg.cnn_channels):
            down = nn.Conv2d(c_in, c, 4, 4, 0) if i == 0 and cfg.cnn_stem == 4 else None
            layers += [
                down or nn.Conv2d(c_in, c, 4, 2, 1),
                Float32GroupNorm(8, c),
                nn.GELU(),
                nn.Conv2d(c, c, 3, 1, 1),
                Float32GroupNorm(8, c),
                nn.GELU(),
            ]
            c_in = c
        self.net = nn.Sequential(*layers)
        self.out_dim = c_in

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x).mean(dim=(2, 3))


class Encoder(nn.Module):
    """E_phi: backbone then projector MLP (hidden, BatchNorm1d, GELU) to the latent."""

    def __init__(self, cfg: EncoderConfig):
        super().__init__()
        self.cfg = cfg
        if cfg.kind == "vit":
            self.backbone = ViTBackbone(cfg)
        elif cfg.kind == "cnn":
            self.backbone = CNNBackbone(cfg)
        else:
            raise ConfigError(f"encoder kind must be 'vit' or 'cnn', got {cfg.kind!r}")
        self.projector = mlp_bn_head(
            self.backbone.out_dim, cfg.projector_hidden, cfg.latent_dim, zero_last=False
        )

    def forward(self, pixels: torch.Tensor) -> torch.Tensor:
        """pixels uint8 (..., H, W, 3) -> latents (..., D)."""
        lead = pixels.shape[:-3]
        x = preprocess(pixels.reshape(-1, *pixels.shape[-3:]), self.cfg.image_size)
        return self.projector(self.backbone(x)).reshape(*lead, -1)


@dataclass
class DecoderConfig:
    """The visualisation decoder (trained only when objective.w_decoder > 0)."""

    # upsample: SPEC's (bilinear x2, conv3x3, GroupNorm, GELU per stage, ~1.3M at 224 px);
    # transpose: the encoder's mirror (stride-2 transposed convs, a stride-4 transposed conv
    # out), several times cheaper at 64 px, for CPUs
    kind: Literal["upsample", "transpose"] = "upsample"
    channels: tuple[int, ...] = (128, 64, 32, 16, 16, 16)  # feature maps from coarse to fine
    frames: int = 0  # predicted latents decoded per step (0: all of the forward mode's)


class Decoder(nn.Module):
    """Latent -> image, for visualising latents and predictions only.

    It learns from detached predicted latents, so the world model never sees its loss."""

    def __init__(self, latent_dim: int, image_size: int, cfg: DecoderConfig | None = None):
        super().__init__()
        cfg = cfg or DecoderConfig()
        channels = cfg.channels
        ups = len(channels) - 1
        scale = 2**ups * (4 if cfg.kind == "transpose" else 1)
        if cfg.kind not in ("upsample", "transpose"):
            raise ConfigError(f"decoder.kind must be 'upsample' or 'transpose', got {cfg.kind!r}")
        if image_size % scale:
            raise ConfigError(
                f"encoder.image_size {image_size} must be divisible by {scale} for a "
                f"{cfg.kind} decoder with {len(channels)} channel stages"
            )
        self.s0, self.c0 = image_size // scale, channels[0]
        self.fc = nn.Linear(latent_dim, channels[0] * self.s0 * self.s0)
        layers: list[nn.Module] = [nn.GELU()]
        for c_in, c_out in zip(channels[:-1], channels[1:]):
            if cfg.kind == "upsample":
                up = [
                    nn.Upsample(scale_factor=2, mode="bilinear", align_corners=False),
                    nn.Conv2d(c_in, c_out, 3, 1, 1),
                ]
            else:
                up = [nn.ConvTranspose2d(c_in, c_out, 4, 2, 1)]
            layers += [*up, Float32GroupNorm(8, c_out), nn.GELU()]
        if cfg.kind == "upsample":
            layers.append(nn.Conv2d(channels[-1], 3, 3, 1, 1))
        else:
            layers.append(nn.ConvTranspose2d(channels[-1], 3, 4, 4, 0))
        self.net = nn.Sequential(*layers)

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        """(..., D) -> ImageNet-normalised (..., 3, S, S)."""
        lead = z.shape[:-1]
        x = self.fc(z.reshape(-1, z.shape[-1])).view(-1, self.c0, self.s0, self.s0)
        x = self.net(x)
        return x.reshape(*lead, *x.shape[1:])


def to_pixels(images: torch.Tensor) -> torch.Tensor:
    """ImageNet-normalised (..., 3, S, S) -> uint8 (..., S, S, 3), for showing decoded frames."""
    mean = torch.tensor(IMAGENET_MEAN, device=images.device).view(3, 1, 1)
    std = torch.tensor(IMAGENET_STD, device=images.device).view(3, 1, 1)
    x = (images.float() * std + mean).clamp(0, 1).mul(255).round().to(torch.uint8)
    return x.movedim(-3, -1)

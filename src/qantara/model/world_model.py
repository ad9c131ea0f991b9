"""The Qantara world model: encoder E_phi, predictor f_theta, optional decoder.

It knows tokens and latents, nothing about environments.
"""

from __future__ import annotations

import torch
from torch import nn

from ..config import Config
from .encoder import Decoder, Encoder
from .predictor import Predictor


class WorldModel(nn.Module):
    def __init__(self, cfg: Config):
        super().__init__()
        self.cfg = cfg
        self.encoder = Encoder(cfg.encoder)
        self.predictor = Predictor(cfg.predictor)
        self.decoder = (
            Decoder(cfg.encoder.latent_dim, cfg.encoder.image_size, cfg.decoder)
            if cfg.objective.w_decoder > 0
            else None
        )

    def encode(self, pixels: torch.Tensor) -> torch.Tensor:
        """uint8 (..., H, W, 3) -> (..., D)."""
        return self.encoder(pixels)

    def num_parameters(self) -> dict[str, int]:
        n = lambda m: sum(p.numel() for p in m.parameters()) if m is not None else 0  # noqa: E731
        return {
            "encoder": n(self.encoder),
            "predictor": n(self.predictor),
            "decoder": n(self.decoder),
            "total": n(self.encoder) + n(self.predictor),
        }

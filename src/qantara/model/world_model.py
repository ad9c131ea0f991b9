"""The Qantara world model: encoder E_phi, predictor f_theta, optional decoder.

`cfg.model` picks what sits on the encoder: Qantara's bridge-flow predictor, or one of
the paper's baselines (LeWM's predictor, goal-conditioned BC), so that every model is
trained, checkpointed and evaluated by the same code. It knows tokens and latents,
nothing about environments.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch
from torch import nn

from ..errors import ConfigError
from .baselines import GCBCPolicy, LeWMPredictor
from .encoder import Decoder, Encoder
from .predictor import Predictor

if TYPE_CHECKING:  # the model is built from a config, and never imports the config layer
    from ..config import Config

# the inference paradigms each model serves (infer/policy.py)
MODEL_PARADIGMS = {
    "qantara": ("cem", "bc", "video_inverse"),
    "lewm": ("cem",),
    "gcbc": ("gcbc",),
}
# what a model also serves by name (never in `--paradigm all`): goal-aware control from
# BC's proposals, ranked or refined by the forward edge
EXTENSIONS = {"qantara": ("bc_rank", "bc_cem")}


class WorldModel(nn.Module):
    def __init__(self, cfg: Config):
        super().__init__()
        self.cfg = cfg
        self.encoder = Encoder(cfg.encoder)
        if cfg.model == "qantara":
            self.predictor = Predictor(cfg.predictor)
        elif cfg.model == "lewm":
            self.predictor = LeWMPredictor(cfg.predictor, cfg.num_frames - 1)
        elif cfg.model == "gcbc":
            self.predictor = GCBCPolicy(cfg.predictor, cfg.plan.history)
        else:
            raise ConfigError(f"model must be one of {sorted(MODEL_PARADIGMS)}, got {cfg.model!r}")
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

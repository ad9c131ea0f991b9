"""One policy interface over a checkpoint, three paradigms chosen at run time.

`Policy.act(pixels, goal_pixels)` takes a batch of observations (one per
parallel episode) and returns one raw env action each; it hides the action
queue (a CEM plan covers horizon x frameskip steps, a BC / video-inverse call
one frameskip chunk) and the context of past latents. Actions leave the
policy de-normalised with the dataset statistics and clipped to the bounds
the caller gives. The model never sees an environment; this is where the two meet.
"""

from __future__ import annotations

import numpy as np
import torch

from ..config import Config, PlanConfig
from ..data.clips import Normaliser
from ..model.predictor import index_cache
from ..model.world_model import WorldModel
from .cem import cem
from .rollout import Context, bc_actions, build_cache, rollout, video_inverse_actions


class Paradigm:
    """Produces normalised action tokens (E, n, A) from a context window."""

    name = ""
    needs_goal = False
    context_frames = 1

    def __init__(self, model: WorldModel, plan: PlanConfig, cached: bool):
        self.model, self.plan, self.cached = model, plan, cached

    def tokens(self, z: torch.Tensor, a: torch.Tensor, z_goal, g: torch.Generator):
        raise NotImplementedError

    def context(self, z: torch.Tensor, a: torch.Tensor) -> Context:
        pred = self.model.predictor
        return Context(z, a, build_cache(pred, z, a) if self.cached else None)


class CEMPlanning(Paradigm):
    name = "cem"
    needs_goal = True
    context_frames = 1

    def tokens(self, z, a, z_goal, g):
        p, pred = self.plan, self.model.predictor
        E, A = z.shape[0], pred.cfg.action_dim
        cache = build_cache(pred, z, a) if self.cached else None
        N = p.candidates
        per_call = max(1, p.max_rows // N)  # episodes per predictor call

        def cost(cand):  # (E, N, H, A) -> (E, N)
            out = []
            for e0 in range(0, E, per_call):
                e1 = min(E, e0 + per_call)
                rows = torch.arange(e0, e1, device=z.device).repeat_interleave(N)
                c = cand[e0:e1].reshape(-1, p.horizon, A)
                zc = cache and index_cache(cache, rows)
                z_h = rollout(
                    pred,
                    z[rows],
                    a[rows],
                    c,
                    p.state_steps,
                    self.model.cfg.objective.gamma,
                    p.history,
                    cached=self.cached,
                    cache=zc,
                    xi=torch.randn(
                        p.horizon, max(p.state_steps - 1, 0), len(rows), z.shape[-1], generator=g
                    ).to(z),
                )
                out.append((z_h - z_goal[rows]).pow(2).sum(-1).view(e1 - e0, N))
            return torch.cat(out)

        mean, _ = cem(
            cost, E, p.horizon, A, N, p.elites, p.iterations, p.init_std, g, device=z.device
        )
        return mean


class BehaviourCloning(Paradigm):
    name = "bc"
    context_frames = 2

    def tokens(self, z, a, z_goal, g):
        pred = self.model.predictor
        noise = torch.randn(z.shape[0], pred.cfg.action_dim, generator=g).to(z)
        return bc_actions(pred, self.context(z, a), self.plan.action_steps, noise)[:, None]


class VideoInverse(Paradigm):
    name = "video_inverse"
    context_frames = 2

    def tokens(self, z, a, z_goal, g):
        shape = (z.shape[0], self.model.predictor.cfg.action_dim)
        noise = torch.randn(shape, generator=g).to(z)
        video_noise = torch.randn(shape, generator=g).to(z)
        acts, _ = video_inverse_actions(
            self.model.predictor, self.context(z, a), self.plan.action_steps, noise, video_noise
        )
        return acts[:, None]


PARADIGMS: dict[str, type[Paradigm]] = {
    p.name: p for p in (CEMPlanning, BehaviourCloning, VideoInverse)
}


class Policy:
    """Batched goal-conditioned (cem) or goal-blind (bc, video_inverse) control."""

    def __init__(
        self,
        model: WorldModel,
        cfg: Config,
        normaliser: Normaliser,
        paradigm: str,
        action_low=None,
        action_high=None,
        device: str = "cpu",
        cached: bool = True,
        plan: PlanConfig | None = None,
    ):
        if paradigm not in PARADIGMS:
            raise ValueError(f"unknown paradigm {paradigm!r}; choose from {sorted(PARADIGMS)}")
        self.model = model.to(device).eval()
        self.cfg, self.norm, self.device = cfg, normaliser, device
        self.paradigm = PARADIGMS[paradigm](self.model, plan or cfg.plan, cached)
        self.low = None if action_low is None else np.asarray(action_low, np.float32)
        self.high = None if action_high is None else np.asarray(action_high, np.float32)
        self.reset(0)

    @property
    def needs_goal(self) -> bool:
        return self.paradigm.needs_goal

    def reset(self, episodes: int, seed: int = 0) -> None:
        self.queue: list[np.ndarray] = []
        self.z_hist: torch.Tensor | None = None
        self.a_hist: torch.Tensor | None = None
        self.last_tokens: torch.Tensor | None = None
        self.g = torch.Generator().manual_seed(seed)
        self.episodes = episodes

    @torch.inference_mode()
    def encode(self, pixels: np.ndarray) -> torch.Tensor:
        px = torch.as_tensor(np.ascontiguousarray(pixels), device=self.device)
        return self.model.encode(px)

    def _update_context(self, z: torch.Tensor) -> None:
        keep = self.paradigm.context_frames
        if self.z_hist is None or keep == 1:
            self.z_hist = z[:, None]
            self.a_hist = z.new_zeros(z.shape[0], 0, self.cfg.predictor.action_dim)
            return
        # the previous call's frame was one action token ago: append (a_executed, z)
        self.z_hist = torch.cat([self.z_hist, z[:, None]], 1)[:, -keep:]
        self.a_hist = torch.cat([self.a_hist, self.last_tokens[:, -1:]], 1)[:, -(keep - 1) :]

    @torch.inference_mode()
    def act(self, pixels: np.ndarray, goal_pixels: np.ndarray | None = None) -> np.ndarray:
        """pixels (E, H, W, 3) uint8 -> raw actions (E, raw_A) float32."""
        if not self.queue:
            if self.needs_goal and goal_pixels is None:
                raise ValueError(f"paradigm {self.paradigm.name!r} needs goal_pixels")
            # bf16 on CUDA (the paper's inference precision); full precision on CPU
            on_cuda = str(self.device).startswith("cuda")
            with torch.autocast("cuda", dtype=torch.bfloat16, enabled=on_cuda):
                z = self.encode(pixels)
                self._update_context(z)
                z_goal = self.encode(goal_pixels) if self.needs_goal else None
                tokens = self.paradigm.tokens(self.z_hist, self.a_hist, z_goal, self.g)
            self.last_tokens = tokens
            self.queue = list(self.to_raw(tokens).transpose(1, 0, 2))
        return self.queue.pop(0)

    def to_raw(self, tokens: torch.Tensor) -> np.ndarray:
        """Normalised tokens (E, n, fs*A) -> raw actions (E, n*fs, A), de-normalised and clipped."""
        E, n, _ = tokens.shape
        raw = tokens.reshape(E, n * self.cfg.frameskip, self.cfg.raw_action_dim).float().cpu()
        raw = self.norm.denormalise("action", raw.numpy())
        if self.low is not None:
            raw = np.clip(raw, self.low, self.high)
        return raw.astype(np.float32)

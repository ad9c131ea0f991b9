"""One policy interface over a checkpoint, three paradigms chosen at run time.

`Policy.act(obs, goal)` takes a batch of observations (one per parallel
episode; or one observation, or an env's observation dict) and returns one raw
env action each; it hides the action
queue (a CEM plan covers horizon x frameskip steps, a BC / video-inverse call
one frameskip chunk) and the context of past latents. Actions leave the
policy de-normalised with the dataset statistics and clipped to the bounds
the caller gives. The model never sees an environment; this is where the two meet.
"""

from __future__ import annotations

import copy
import os

import numpy as np
import torch

from ..config import Config, PlanConfig
from ..errors import ConfigError
from ..model.baselines import lewm_rollout
from ..model.predictor import index_cache
from ..model.world_model import EXTENSIONS, MODEL_PARADIGMS, WorldModel
from ..normaliser import Normaliser
from .cem import cem
from .compiled import compiled
from .rollout import Context, bc_actions, build_cache, roll, rollout, video_inverse_actions

CPU_ROWS_PER_CALL = 3000


class Paradigm:
    """Produces normalised action tokens (E, n, A) from a context window.

    `active` (E,) bool, optional: only those episodes are computed (the others get
    zeros). Every random draw is made for all E episodes and then indexed, so an
    episode's tokens do not depend on which others are active or on `plan.max_rows`.
    """

    name = ""
    needs_goal = False
    # whether the context cache saves work: CEM reuses it across K steps, the horizon
    # and every candidate; BC re-reads its 3-latent context twice and video-inverse three
    # times, too few for the cache's extra call to pay: measured slower or equal
    cache_pays = True
    # CEM's calls carry hundreds of rows, where bf16 matmuls win on AMX CPUs; BC and
    # video-inverse calls carry one row per episode, measured slower in bf16 on a CPU
    large_calls = True

    def __init__(self, model: WorldModel, plan: PlanConfig, cached: bool, predictor=None):
        self.model, self.plan, self.cached = model, plan.resolved(None), cached
        self.predictor = model.predictor if predictor is None else predictor  # maybe a bf16 copy
        self.bridge = model.cfg.objective.bridge  # off: tau_z = 0 state slots are noise
        self.gamma = model.cfg.objective.gamma

    @property
    def context_frames(self) -> int:
        """Clean latents in the window: the current one and the executed past."""
        return 1

    def tokens(self, z, a, z_goal, g: torch.Generator, active=None) -> torch.Tensor:
        E = z.shape[0]
        rows = torch.arange(E) if active is None else torch.as_tensor(active).nonzero()[:, 0]
        rows = rows.to(z.device)
        if len(rows) == 0:  # nobody left to plan for
            return z.new_zeros(E, self.tokens_per_call, self.predictor.cfg.action_dim)
        out = self._tokens(z, a, z_goal, g, rows)
        if len(rows) == E:
            return out
        full = out.new_zeros((E,) + out.shape[1:])
        full[rows] = out
        return full

    @property
    def tokens_per_call(self) -> int:
        return 1

    def _tokens(self, z, a, z_goal, g, rows) -> torch.Tensor:
        raise NotImplementedError

    def context(self, z: torch.Tensor, a: torch.Tensor) -> Context:
        return Context(z, a, build_cache(self.predictor, z, a) if self.cached else None)

    def noise(self, g, E: int, rows, *shape) -> torch.Tensor:
        """N(0, I) of shape (E, *shape) drawn for every episode, the given rows kept."""
        return torch.randn(E, *shape, generator=g)[rows.cpu()].to(rows.device)

    def state_source_noise(self, g, E: int, rows, *shape, like) -> torch.Tensor | None:
        """The Gaussian tau_z = 0 state sources when the bridge is off (None with it), in
        the dtype and on the device of `like`."""
        return None if self.bridge else self.noise(g, E, rows, *shape).to(like)


class CEMPlanning(Paradigm):
    """Plans from the current frame alone (SPEC section 3): a window of one latent."""

    name = "cem"
    needs_goal = True

    @property
    def tokens_per_call(self) -> int:
        return self.plan.horizon

    def _tokens(self, z, a, z_goal, g, rows):
        return self.plan_cem(z, a, z_goal, g, rows)

    def plan_cem(self, z, a, z_goal, g, rows, init=None, iterations=None):
        """CEM's plan (E, H, A) for the episodes `rows`; `init` (mean, std), each (E, H, A),
        replaces the zero-mean Gaussian it starts from; `iterations` the plan's count."""
        p, pred = self.plan, self.predictor
        E_all, N, H, A, D = z.shape[0], p.candidates, p.horizon, pred.cfg.action_dim, z.shape[-1]
        K = p.state_steps
        z, a, z_goal = z[rows], a[rows], z_goal[rows]
        E = len(rows)
        cache = build_cache(pred, z, a) if self.cached else None
        # on a CPU, calls of ~3000 rows keep the working set in cache: one CEM iteration
        # over 50 episodes x 300 candidates measured 1.28x faster than in one 15,000-row
        # call (results/archive/former-envs/rows-per-call.json)
        per_call = self.episodes_per_call(z.device, N)
        xi_all = None  # this iteration's rollout noise, drawn with its candidates
        # bridge off: one Gaussian state-source draw per episode, shared by its candidates
        # and iterations (common random numbers, as the release): a draw per candidate
        # lets source noise, not the actions, decide the ranking
        shared = self.state_source_noise(g, E_all, rows, 1, H, D, like=z)
        src_all = None if shared is None else shared.expand(-1, N, -1, -1)

        def sample(_shape, generator):  # per iteration: xi, then the candidates
            nonlocal xi_all
            xi_all = self.noise(generator, E_all, rows, N, H, max(K - 1, 0), D).to(z)
            return self.noise(generator, E_all, rows, N, H, A)

        def cost(cand):  # (E, N, H, A) -> (E, N)
            out = []
            for e0 in range(0, E, per_call):
                e1 = min(E, e0 + per_call)
                idx = torch.arange(e0, e1, device=z.device).repeat_interleave(N)
                xi = xi_all[e0:e1].reshape((e1 - e0) * N, H, K - 1, D).permute(1, 2, 0, 3)
                src = None
                if src_all is not None:
                    src = src_all[e0:e1].reshape(-1, H, D).transpose(0, 1)
                rows_cache = cache and index_cache(cache, idx)
                cands = cand[e0:e1].reshape(-1, H, A)
                z_h = self.terminal(z[idx], a[idx], cands, rows_cache, xi, src)
                out.append((z_h - z_goal[idx]).pow(2).sum(-1).view(e1 - e0, N))
            return torch.cat(out)

        mean, std = (None, p.init_std) if init is None else init
        iterations = p.iterations if iterations is None else iterations
        mean, _ = cem(
            cost, E, H, A, N, p.elites, iterations, std, g, z.device, init_mean=mean, sample=sample
        )
        return mean

    def episodes_per_call(self, device, rows_per_episode: int) -> int:
        """Episodes a predictor call carries: plan.max_rows, capped on a CPU."""
        cap = self.plan.max_rows
        rows = min(cap, CPU_ROWS_PER_CALL) if torch.device(device).type == "cpu" else cap
        return max(1, rows // rows_per_episode)

    def terminal(self, z, a, actions, cache, xi, source) -> torch.Tensor:
        """z_H (R, D) of candidate action tokens (R, H, A) from the windows (z, a)."""
        p = self.plan
        return rollout(
            self.predictor,
            z,
            a,
            actions,
            p.state_steps,
            self.gamma,
            p.history,
            cached=self.cached,
            cache=cache,
            xi=xi,
            bridge=self.bridge,
            source=source,
        )


class LeWMPlanning(CEMPlanning):
    """CEM through LeWM's own rollout: one predictor call per horizon step, no K steps,
    no noise, no cache (its predictor reads the whole window each call)."""

    cache_pays = False

    def terminal(self, z, a, actions, cache, xi, source) -> torch.Tensor:
        return lewm_rollout(self.predictor, z, a, actions, self.plan.history)


class GoalBlind(Paradigm):
    """BC and video-inverse: one action chunk per call from the training window's context,
    the current latent and the `plan.history - 1` before it with the executed actions
    between them (3 clean latents + the target = T = 4 blocks at the defaults)."""

    cache_pays = False
    large_calls = False

    @property
    def context_frames(self) -> int:
        return self.plan.history


class BehaviourCloning(GoalBlind):
    name = "bc"

    def _tokens(self, z, a, z_goal, g, rows):
        E, A, D = z.shape[0], self.predictor.cfg.action_dim, z.shape[-1]
        noise = self.noise(g, E, rows, A).to(z)
        source = self.state_source_noise(g, E, rows, D, like=z)
        ctx = self.context(z[rows], a[rows])
        acts = bc_actions(self.predictor, ctx, self.plan.action_steps, noise, self.bridge, source)
        return acts[:, None]


class VideoInverse(GoalBlind):
    name = "video_inverse"

    def _tokens(self, z, a, z_goal, g, rows):
        E, A, D = z.shape[0], self.predictor.cfg.action_dim, z.shape[-1]
        noise = self.noise(g, E, rows, A).to(z)
        video_noise = self.noise(g, E, rows, A).to(z)
        source = self.state_source_noise(g, E, rows, D, like=z)
        acts, _ = video_inverse_actions(
            self.predictor,
            self.context(z[rows], a[rows]),
            self.plan.action_steps,
            noise,
            video_noise,
            self.bridge,
            source,
        )
        return acts[:, None]


class GoalConditionedBC(GoalBlind):
    """The GCBC baseline: BC's context plus the goal latent, one regressed action token."""

    name = "gcbc"
    needs_goal = True

    def _tokens(self, z, a, z_goal, g, rows):
        dt = next(self.predictor.parameters()).dtype
        act = self.predictor(z[rows].to(dt), a[rows].to(dt), z_goal[rows].to(dt))
        return act.float()[:, None]


class GoalAwareBC(CEMPlanning):
    """BC's proposals judged by the world model (bc_rank, bc_cem): `plan.proposals` action
    chunks per episode, each token sampled from the policy edge (K Euler steps, batched)
    on the window the chunk's own forward rollout has reached, so that every chunk ends in
    a terminal latent CEM's cost compares with the goal's. The rollout, its noise and its
    caches are CEM's (`infer/rollout.py`)."""

    @property
    def context_frames(self) -> int:
        return self.plan.history  # the policy edge reads BC's window

    def proposals(self, z, a, g, rows) -> tuple[torch.Tensor, torch.Tensor]:
        """Chunks (E, N, H, A) for the episodes `rows` and their terminal latents (E, N, D)."""
        p, pred = self.plan, self.predictor
        E_all, N, H = z.shape[0], p.proposals, p.horizon
        A, D, K = pred.cfg.action_dim, z.shape[-1], p.state_steps
        z, a = z[rows], a[rows]
        E = len(rows)
        noise = self.noise(g, E_all, rows, N, H, A).to(z)  # each token's Euler start
        xi = self.noise(g, E_all, rows, N, H, max(K - 1, 0), D).to(z)
        source = self.state_source_noise(g, E_all, rows, N, H, D, like=z)
        per_call = self.episodes_per_call(z.device, N)
        chunks, ends = [], []
        for e0 in range(0, E, per_call):
            e1 = min(E, e0 + per_call)
            R = (e1 - e0) * N
            idx = torch.arange(e0, e1, device=z.device).repeat_interleave(N)
            eps = noise[e0:e1].reshape(R, H, A)
            xi_r = xi[e0:e1].reshape(R, H, max(K - 1, 0), D).permute(1, 2, 0, 3)
            src = None if source is None else source[e0:e1].reshape(R, H, D).transpose(0, 1)

            def act(i, ctx, eps=eps, src=src):
                s_i = None if src is None else src[i]
                return bc_actions(pred, ctx, p.action_steps, eps[:, i], self.bridge, s_i)

            z_H, taken = roll(
                pred, z[idx], a[idx], act, H, K, self.gamma, p.history, xi=xi_r,
                cached=self.cached, bridge=self.bridge, source=src,
            )  # fmt: skip
            chunks.append(taken.reshape(e1 - e0, N, H, A))
            ends.append(z_H.reshape(e1 - e0, N, D))
        return torch.cat(chunks), torch.cat(ends)


class BCRank(GoalAwareBC):
    """The proposal whose terminal latent lies nearest the goal's, executed as CEM's plan
    is (receding horizon): goal-aware control at the cost of one batched BC rollout."""

    name = "bc_rank"

    def _tokens(self, z, a, z_goal, g, rows):
        chunks, ends = self.proposals(z, a, g, rows)
        cost = (ends - z_goal[rows][:, None]).pow(2).sum(-1)  # CEM's cost, (E, N)
        return chunks[torch.arange(len(rows), device=chunks.device), cost.argmin(1)]


class BCCEM(GoalAwareBC):
    """CEM started from the proposals' mean and std instead of N(0, init_std), then
    `plan.refine_iterations` iterations (0: the proposals' mean), from the current latent
    alone as CEM plans."""

    name = "bc_cem"

    def _tokens(self, z, a, z_goal, g, rows):
        chunks, _ = self.proposals(z, a, g, rows)
        mean = chunks.mean(1)
        if self.plan.refine_iterations == 0:
            return mean
        # one proposal has no spread: CEM's own then
        one = chunks.shape[1] == 1
        std = torch.full_like(mean, self.plan.init_std) if one else chunks.std(1)
        init, its = (mean, std), self.plan.refine_iterations
        return self.plan_cem(z[:, -1:], a[:, :0], z_goal, g, rows, init=init, iterations=its)


def inference_dtype(precision: str, device="cpu", large_calls: bool = True) -> torch.dtype:
    """The predictor's inference precision. 'auto' = bf16 where matmuls run natively
    in bf16: CUDA, and CPUs with AMX tiles for paradigms with `large_calls` (one-row
    calls are slower in bf16 on a CPU); fp32 elsewhere (bf16 emulation is slower).

    On a CPU with AVX512-BF16 but no AMX (an AMD EPYC), `bf16` is a named option: a Push-T
    cell's evaluation took 0.59x fp32's wall time, CEM's success 8.7 against 11.3 on the
    same 150 episodes (both before the fp32 residual anchor; with it, 10 against 8 on 50
    validation starts: not resolved), so `auto` stays fp32 there
    (results/speed/eval-wall-pusht.json, docs/speed.md)."""
    if precision == "fp32":
        return torch.float32
    if precision == "bf16":
        return torch.bfloat16
    if precision != "auto":
        raise ConfigError(f"precision must be 'auto', 'fp32' or 'bf16', got {precision!r}")
    if str(device).startswith("cuda"):
        return torch.bfloat16
    amx = getattr(torch.cpu, "_is_amx_tile_supported", lambda: False)()
    return torch.bfloat16 if str(device) == "cpu" and amx and large_calls else torch.float32


def predictor_in(model: WorldModel, dtype: torch.dtype):
    """The model's predictor, or a copy of it in `dtype` (the model itself is left alone)."""
    if dtype == torch.float32:
        return model.predictor
    return copy.deepcopy(model.predictor).to(dtype)


PARADIGMS: dict[str, type[Paradigm]] = {
    p.name: p
    for p in (CEMPlanning, BehaviourCloning, VideoInverse, GoalConditionedBC, BCRank, BCCEM)
}
# a baseline's own implementation of a paradigm
MODEL_OVERRIDES: dict[tuple[str, str], type[Paradigm]] = {("lewm", "cem"): LeWMPlanning}


def paradigm_class(model: str, paradigm: str) -> type[Paradigm]:
    """The paradigm `paradigm` for a checkpoint of `model`, or a ConfigError saying which
    paradigms that checkpoint serves (e.g. `bc` on a LeWM checkpoint)."""
    served = (*MODEL_PARADIGMS.get(model, ()), *EXTENSIONS.get(model, ()))
    if paradigm not in served:
        known = "" if paradigm in PARADIGMS else f"unknown paradigm {paradigm!r}; "
        raise ConfigError(
            f"{known}a {model} checkpoint serves {', '.join(served)}, not {paradigm!r}"
        )
    return MODEL_OVERRIDES.get((model, paradigm), PARADIGMS[paradigm])


class Policy:
    """Batched goal-conditioned (cem, gcbc) or goal-blind (bc, video_inverse) control."""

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
        kind = paradigm_class(cfg.model, paradigm)
        self.model = model.to(device).eval()
        self.cfg, self.norm, self.device = cfg, normaliser, device
        plan = (plan or cfg.plan).resolved(None)  # a loaded checkpoint's plan is resolved already
        self.dtype = inference_dtype(plan.precision, device, kind.large_calls)
        predictor = predictor_in(self.model, self.dtype)
        if plan.compile and cfg.model == "qantara":
            predictor = compiled(predictor)
        self.paradigm = kind(self.model, plan, cached and kind.cache_pays, predictor)
        self.low = None if action_low is None else np.asarray(action_low, np.float32)
        self.high = None if action_high is None else np.asarray(action_high, np.float32)
        self.reset(0)

    @classmethod
    def from_checkpoint(
        cls,
        path: str | os.PathLike,
        paradigm: str = "cem",
        device: str = "cpu",
        action_low: np.ndarray | None = None,
        action_high: np.ndarray | None = None,
        cached: bool = True,
        **plan,
    ) -> Policy:
        """A policy from a checkpoint folder (or run directory), in two lines:

            policy = Policy.from_checkpoint("checkpoints/tworoom-cpu-s11", paradigm="bc")
            action = policy.act(obs["pixels"])          # cem also needs goal=goal_pixels

        `plan` keys (candidates=100, precision="fp32", ...) override the checkpoint's plan;
        `action_low` / `action_high` clip actions to the env's bounds.
        """
        from ..checkpoint import load
        from ..config import apply_plan

        model, cfg, norm, _ = load(path, map_location=device)
        cfg = apply_plan(cfg, plan)
        return cls(model, cfg, norm, paradigm, action_low, action_high, device, cached)

    @classmethod
    def from_pretrained(
        cls,
        path_or_repo_id: str | os.PathLike,
        paradigm: str = "cem",
        revision: str | None = None,
        **kwargs,
    ) -> Policy:
        """`from_checkpoint` from a local folder or a Hub repo id (`qantara[hub]`):

        policy = Policy.from_pretrained("checkpoints/tworoom-cpu-s11", paradigm="bc")
        """
        from ..hub import resolve

        return cls.from_checkpoint(resolve(path_or_repo_id, revision), paradigm, **kwargs)

    @property
    def needs_goal(self) -> bool:
        return self.paradigm.needs_goal

    @property
    def reads_next_obs(self) -> bool:
        """Whether the next `act` encodes its observation (a plan or chunk is due); while
        queued actions remain it is not read, so a caller may skip rendering it."""
        return not self.queue

    def reset(self, episodes: int, seed: int = 0) -> None:
        self.queue: list[np.ndarray] = []
        self.z_hist: torch.Tensor | None = None
        self.a_hist: torch.Tensor | None = None
        self.executed: torch.Tensor | None = None  # normalised tokens of the last chunk
        self.g = torch.Generator().manual_seed(seed)
        self.episodes = episodes

    @torch.inference_mode()
    def encode(self, pixels: np.ndarray) -> torch.Tensor:
        # a copy only where needed: frames from some renderers are read-only views
        px = torch.as_tensor(np.require(pixels, requirements=["C", "W"]), device=self.device)
        return self.model.encode(px)

    def _update_context(self, z: torch.Tensor) -> None:
        keep = self.paradigm.context_frames
        if self.z_hist is None or keep == 1:
            self.z_hist = z[:, None]
            self.a_hist = z.new_zeros(z.shape[0], 0, self.cfg.predictor.action_dim)
            return
        # the previous call's frame was one action token ago: append (a_executed, z)
        self.z_hist = torch.cat([self.z_hist, z[:, None]], 1)[:, -keep:]
        self.a_hist = torch.cat([self.a_hist, self.executed[:, -1:]], 1)[:, -(keep - 1) :]

    @torch.inference_mode()
    def act(
        self,
        obs: np.ndarray | dict,
        goal: np.ndarray | dict | None = None,
        active: np.ndarray | None = None,
    ) -> np.ndarray:
        """obs: pixels (E, H, W, 3) uint8 -> raw actions (E, raw_A) float32.

        One observation (H, W, 3), or an env's observation dict with "pixels", gives one
        action (raw_A,). `goal`: the goal frame(s), same shapes, for goal-conditioned
        paradigms (cem). `active` (E,) bool, optional: episodes that still need actions
        (e.g. not yet solved); a new plan is computed only for them, the others get zeros.
        """
        pixels, goal_pixels = _pixels(obs), None if goal is None else _pixels(goal)
        if pixels.ndim == 3:  # one observation
            goal_pixels = None if goal_pixels is None else goal_pixels[None]
            return self.act(pixels[None], goal_pixels, active)[0]
        if not self.queue:
            if self.needs_goal and goal_pixels is None:
                raise ValueError(f"paradigm {self.paradigm.name!r} needs goal_pixels")
            # the encoder runs in fp32, the predictor in `self.dtype` (plan.precision)
            z = self.encode(pixels)
            self._update_context(z)
            z_goal = self.encode(goal_pixels) if self.needs_goal else None
            tokens = self.paradigm.tokens(self.z_hist, self.a_hist, z_goal, self.g, active)
            raw = self.to_raw(tokens.float())
            # the context holds what the env was given (clipped to its bounds), not the draw
            self.executed = self.to_tokens(raw)
            self.queue = list(raw.transpose(1, 0, 2))
        return self.queue.pop(0)

    def to_raw(self, tokens: torch.Tensor) -> np.ndarray:
        """Normalised tokens (E, n, fs*A) -> raw actions (E, n*fs, A), de-normalised and clipped."""
        E, n, _ = tokens.shape
        raw = tokens.reshape(E, n * self.cfg.frameskip, self.cfg.raw_action_dim).float().cpu()
        raw = self.norm.denormalise("action", raw.numpy())
        if self.low is not None:
            raw = np.clip(raw, self.low, self.high)
        return raw.astype(np.float32)

    def to_tokens(self, raw: np.ndarray) -> torch.Tensor:
        """Raw actions (E, n*fs, A) -> normalised tokens (E, n, fs*A), the inverse of `to_raw`."""
        E = raw.shape[0]
        tok = self.norm.normalise("action", raw).astype(np.float32)
        return torch.as_tensor(
            tok.reshape(E, -1, self.cfg.predictor.action_dim), device=self.device
        )


def _pixels(obs) -> np.ndarray:
    """Pixels from an array or from an env's observation dict."""
    if isinstance(obs, dict):
        if "pixels" not in obs:
            raise ValueError(f"an observation dict needs 'pixels', got keys {sorted(obs)}")
        obs = obs["pixels"]
    px = np.asarray(obs)
    if px.dtype != np.uint8 or px.ndim not in (3, 4) or px.shape[-1] != 3:
        raise ValueError(
            f"pixels must be (H, W, 3) or (E, H, W, 3) uint8, got {px.shape} {px.dtype}"
        )
    return px

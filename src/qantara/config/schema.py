"""The config schema: model, objective, training and planning sections, each validated by
name, so that a bad value fails here and not as a shape error deep inside torch. Every
ablation of the paper is a value here, not an `if` in the model."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import asdict, dataclass, field
from typing import Literal

from ..errors import ConfigError
from ..model.encoder import DecoderConfig, EncoderConfig
from ..model.layout import EDGES, PAPER_MODES
from ..model.predictor import PredictorConfig
from .io import build

# The evaluation protocol's goal (SPEC section 4, LeWM's suite): the frame this many env
# steps after the start. Goal-conditioned BC relabels its training clips with it too.
GOAL_OFFSET = 25

Mode = Literal["forward", "policy", "inverse", "video", "joint", "uniform"]  # layout.EDGES


@dataclass
class ObjectiveConfig:
    modes: tuple[Mode, ...] = PAPER_MODES  # training modes, sampled uniformly per clip
    gamma: float = 1.0  # Brownian-bridge noise scale
    bridge: bool = True  # False: Gaussian source on the state axis (ablation)
    chain: Literal["cumprod", "independent"] = "cumprod"  # per-block tau: monotone or i.i.d.
    w_state: float = 3.0  # weight of the state-axis (bridge) loss
    w_action: float = 1.0  # weight of the action-axis (flow) loss
    w_sigreg: float = 0.09  # weight of SIGReg against collapse
    sigreg_projections: int = 1024  # random directions of the SIGReg statistic
    w_decoder: float = 0.0  # >0 trains the visualisation decoder on detached predictions
    # replicas of each clip in the predictor batch; 0: one per mode. The paper's ablations
    # hold compute per step fixed at 5: replica r then trains modes[r % len(modes)], so
    # {forward, policy} runs as forward, policy, forward, policy, forward
    replicas: int = 0

    def replica_modes(self) -> tuple[str, ...]:
        """The mode of each replica of the batch, in order (see `replicas`)."""
        n = self.replicas or len(self.modes)
        return tuple(self.modes[r % len(self.modes)] for r in range(n))


WEIGHTS = ("w_state", "w_action", "w_sigreg", "w_decoder")


@dataclass
class TrainConfig:
    batch_size: int = 128  # clips per step (global, over all ranks)
    lr: float = 3e-4  # AdamW peak learning rate
    weight_decay: float = 1e-3  # AdamW weight decay
    warmup_frac: float = 0.01  # linear warm-up share of the run, then cosine to 0
    grad_clip: float = 1.0  # max gradient norm
    steps: int = 0  # training steps; 0: derive from epochs
    epochs: float = 10.0  # passes over the clips, used when steps is 0
    log_every: int = 10  # steps between rows of metrics.csv
    ckpt_every: int = 500  # steps between checkpoints
    keep_every: int = 0  # checkpoints at multiples of this are never pruned (0: keep the last 2)
    seed: int = 11  # seeds weights, batches and every noise draw
    # autocast of the forward (weights and optimiser stay fp32): auto = bf16 on CUDA, fp32
    # on CPUs, where bf16 follows the fp32 curve but was not shown faster
    # (results/speed/bf16-training.json)
    precision: Literal["auto", "fp32", "bf16"] = "auto"
    # the predictor's attention in training: the library's fused kernel (flash attention on
    # CUDA) or explicit scores with autograd's backward; auto = fused on CUDA, explicit on a
    # CPU, the faster there (results/speed/attention-kernels.json)
    attention_kernel: Literal["auto", "explicit", "fused"] = "auto"


# Inference defaults that differ per environment (SPEC section 3: CEM runs 30 iterations on
# Push-T, 10 elsewhere). A PlanConfig value left at None takes the entry of the environment
# whose data the checkpoint was trained on; a value set explicitly always wins.
ENV_PLAN_DEFAULTS: dict[str, dict] = {
    "pusht": {"iterations": 30},
    "pusht-fixed": {"iterations": 30},
}
PLAN_FALLBACK = {"iterations": 10}  # any other environment, or none known


@dataclass
class PlanConfig:
    """Inference defaults (SPEC section 3)."""

    horizon: int = 5  # action tokens per plan
    candidates: int = 300  # CEM samples per iteration
    elites: int = 30  # CEM samples kept to refit mean and std
    iterations: int | None = None  # None: the env's default (ENV_PLAN_DEFAULTS), else 10
    init_std: float = 1.0  # CEM initial std (normalised action units)
    state_steps: int = 4  # K of the forward rollout
    action_steps: int = 2  # K Euler steps of BC / video-inverse
    history: int = 3  # clean latents kept in the rollout window
    # goal-aware BC (bc_rank, bc_cem): policy-edge action chunks sampled per plan, and the
    # CEM iterations bc_cem runs from their mean and std (0: the BC samples' mean itself)
    proposals: int = 64
    refine_iterations: int = 3
    max_rows: int = 32768  # cap on predictor rows per call (memory)
    precision: Literal["auto", "fp32", "bf16"] = "auto"  # predictor at inference (auto: bf16
    # on CUDA and on CPUs with bf16 matrix units, else fp32)
    # Qantara's predictor's blocks through inductor (infer/compiled.py; the baselines run
    # eager), its code cached on disk: opt-in, as it pays on some CPUs only
    # (results/speed/compile-cpu.json)
    compile: bool = False

    def resolved(self, env: str | None) -> PlanConfig:
        """Every None filled from the env's defaults (or the fallback); self if none is."""
        table = {**PLAN_FALLBACK, **ENV_PLAN_DEFAULTS.get(env or "", {})}
        fill = {k: v for k, v in table.items() if getattr(self, k) is None}
        return dataclasses.replace(self, **fill) if fill else self

    def validate(self, num_frames: int) -> None:
        """Every value in range, by name; `history` must fit the training window."""
        counts = ("horizon", "candidates", "elites", "iterations", "state_steps", "action_steps")
        counts += ("proposals",)
        for name in (*counts, "history", "max_rows"):
            v = getattr(self, name)
            if v is None and name == "iterations":  # the env's default, resolved at load
                continue
            if not isinstance(v, int) or isinstance(v, bool) or v < 1:
                raise ConfigError(f"plan.{name} must be an integer >= 1, got {v!r}")
        r = self.refine_iterations
        if not isinstance(r, int) or isinstance(r, bool) or r < 0:
            raise ConfigError(f"plan.refine_iterations must be an integer >= 0, got {r!r}")
        if not isinstance(self.init_std, int | float) or not self.init_std > 0:
            raise ConfigError(f"plan.init_std must be a number > 0, got {self.init_std!r}")
        if self.elites > self.candidates:
            raise ConfigError(
                f"plan.elites ({self.elites}) must not exceed plan.candidates ({self.candidates})"
            )
        if self.elites < 2:
            raise ConfigError(f"plan.elites must be >= 2 to refit a std, got {self.elites}")
        if self.history > num_frames - 1:
            raise ConfigError(
                f"plan.history ({self.history}) must be within the training window: at most "
                f"num_frames - 1 = {num_frames - 1} clean latents before the target block"
            )
        if self.precision not in ("auto", "fp32", "bf16"):
            raise ConfigError(
                f"plan.precision must be 'auto', 'fp32' or 'bf16', got {self.precision!r}"
            )
        if not isinstance(self.compile, bool):
            raise ConfigError(f"plan.compile must be True or False, got {self.compile!r}")


@dataclass
class Config:
    encoder: EncoderConfig = field(default_factory=EncoderConfig)  # pixels -> latent
    predictor: PredictorConfig = field(default_factory=PredictorConfig)  # the bridge-flow model
    objective: ObjectiveConfig = field(default_factory=ObjectiveConfig)  # what training minimises
    train: TrainConfig = field(default_factory=TrainConfig)  # optimiser and schedule
    plan: PlanConfig = field(default_factory=PlanConfig)  # inference defaults
    decoder: DecoderConfig = field(default_factory=DecoderConfig)  # latents -> pixels, to look at
    num_frames: int = 4  # frames per training clip: history 3 + the target
    frameskip: int = 5  # env steps between frames; one action token holds this many actions
    raw_action_dim: int = 2  # the env's action size (set from the data)
    preset: str = "paper"  # the preset these values started from
    # what is trained on the encoder: Qantara, or a baseline of the paper (lewm: LeWM's
    # frame-causal predictor, planning with CEM; gcbc: goal-conditioned behaviour cloning)
    model: Literal["qantara", "lewm", "gcbc"] = "qantara"

    def validate(self) -> Config:
        if self.model not in ("qantara", "lewm", "gcbc"):
            raise ConfigError(f"model must be 'qantara', 'lewm' or 'gcbc', got {self.model!r}")
        bad = [m for m in self.objective.modes if m not in EDGES]
        if bad or not self.objective.modes:
            raise ConfigError(
                f"objective.modes must be a non-empty subset of {sorted(EDGES)}, "
                f"got {self.objective.modes}"
            )
        if self.objective.replicas < 0:
            raise ConfigError(
                f"objective.replicas must be >= 0 (0: one per mode), got {self.objective.replicas}"
            )
        if self.objective.chain not in ("cumprod", "independent"):
            raise ConfigError(
                f"objective.chain must be 'cumprod' or 'independent', got {self.objective.chain!r}"
            )
        if self.predictor.latent_dim != self.encoder.latent_dim:
            raise ConfigError("predictor.latent_dim must equal encoder.latent_dim")
        if self.predictor.action_dim != self.frameskip * self.raw_action_dim:
            raise ConfigError(
                f"predictor.action_dim ({self.predictor.action_dim}) must be "
                f"frameskip x raw_action_dim = {self.frameskip * self.raw_action_dim}"
            )
        self._check_ranges()
        if self.num_frames < 2:
            raise ConfigError(
                f"num_frames must be >= 2 (a context and a target), got {self.num_frames}"
            )
        self.plan.validate(self.num_frames)
        if not 0 <= self.predictor.dropout < 1 or self.objective.gamma < 0:
            raise ConfigError("predictor.dropout must be in [0, 1) and objective.gamma >= 0")
        if not self.objective.bridge and self.predictor.residual_head:
            raise ConfigError(
                "objective.bridge=false needs predictor.residual_head=false: without the bridge "
                "the state source is noise, so there is no z_t for the head's residual to anchor "
                "on (the paper's bridge-off ablation has both off)"
            )
        return self

    def _check_ranges(self) -> None:
        """Sizes >= 1, rates and weights in range, by name (a bad value fails here, not as a
        shape error deep inside torch)."""
        at_least_one = [
            *(
                (f"{sec}.{f.name}", getattr(getattr(self, sec), f.name))
                for sec in ("encoder", "predictor")
                for f in dataclasses.fields(getattr(self, sec))
                if isinstance(getattr(getattr(self, sec), f.name), int)
                and not isinstance(getattr(getattr(self, sec), f.name), bool)
            ),
            *((f"encoder.cnn_channels[{i}]", c) for i, c in enumerate(self.encoder.cnn_channels)),
            ("num_frames", self.num_frames),
            ("frameskip", self.frameskip),
            ("raw_action_dim", self.raw_action_dim),
            ("train.batch_size", self.train.batch_size),
            ("train.log_every", self.train.log_every),
            ("train.ckpt_every", self.train.ckpt_every),
            ("objective.sigreg_projections", self.objective.sigreg_projections),
        ]
        for name, v in at_least_one:
            if v < 1:
                raise ConfigError(f"{name} must be >= 1, got {v}")
        if not self.encoder.cnn_channels:
            raise ConfigError("encoder.cnn_channels must list at least one layer's channels")
        for name, chans in (
            ("encoder.cnn_channels", self.encoder.cnn_channels),
            ("decoder.channels", self.decoder.channels),
        ):
            if not chans or any(c < 8 or c % 8 for c in chans):
                raise ConfigError(
                    f"{name} must be multiples of 8 (GroupNorm has 8 groups), got {list(chans)}"
                )
        if self.decoder.frames < 0:
            raise ConfigError(f"decoder.frames must be >= 0, got {self.decoder.frames}")
        if self.encoder.cnn_stem not in (2, 4):
            raise ConfigError(f"encoder.cnn_stem must be 2 or 4, got {self.encoder.cnn_stem!r}")
        if self.encoder.kind not in ("vit", "cnn"):
            raise ConfigError(f"encoder.kind must be 'vit' or 'cnn', got {self.encoder.kind!r}")
        if self.encoder.kind == "vit" and self.encoder.image_size % self.encoder.patch:
            raise ConfigError(
                f"encoder.image_size {self.encoder.image_size} is not a multiple of "
                f"encoder.patch {self.encoder.patch}"
            )
        if self.encoder.kind == "vit" and self.encoder.width % self.encoder.heads:
            raise ConfigError(
                f"encoder.width {self.encoder.width} is not divisible by encoder.heads "
                f"{self.encoder.heads}"
            )
        for sec in ("encoder", "predictor", "objective", "train", "plan", "decoder"):
            for f in dataclasses.fields(getattr(self, sec)):
                v = getattr(getattr(self, sec), f.name)
                if isinstance(v, float) and not math.isfinite(v):
                    raise ConfigError(f"{sec}.{f.name} must be a finite number, got {v!r}")
        t, o = self.train, self.objective
        for name, v, ok, want in [
            ("train.steps", t.steps, t.steps >= 0, ">= 0"),
            ("train.keep_every", t.keep_every, t.keep_every >= 0, ">= 0"),
            ("train.seed", t.seed, t.seed >= 0, ">= 0"),
            ("train.epochs", t.epochs, t.epochs > 0, "> 0"),
            ("train.lr", t.lr, t.lr > 0, "> 0"),
            ("train.weight_decay", t.weight_decay, t.weight_decay >= 0, ">= 0"),
            ("train.warmup_frac", t.warmup_frac, 0 <= t.warmup_frac <= 1, "in [0, 1]"),
            ("train.grad_clip", t.grad_clip, t.grad_clip > 0, "> 0"),
            *((f"objective.{w}", getattr(o, w), getattr(o, w) >= 0, ">= 0") for w in WEIGHTS),
        ]:
            if not ok:
                raise ConfigError(f"{name} must be {want}, got {v!r}")

    def with_action_dim(self, raw_action_dim: int) -> Config:
        self.raw_action_dim = raw_action_dim
        self.predictor.action_dim = self.frameskip * raw_action_dim
        return self

    def to_json(self) -> dict:
        return asdict(self)

    @classmethod
    def from_json(cls, d: dict) -> Config:
        return build(cls, d).validate()

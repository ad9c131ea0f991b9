"""The presets: `paper` (GPU, the published recipe: ViT-tiny at 224 px) and `cpu`, sized by
measurement so that training and 50-episode evaluations fit a 2-core machine; the
baselines on the same encoder; the per-environment departures measured on validation
starts."""

from __future__ import annotations

import dataclasses

from ..errors import ConfigError
from ..model.encoder import DecoderConfig, EncoderConfig
from ..model.predictor import PredictorConfig
from .schema import Config, ObjectiveConfig, PlanConfig, TrainConfig

# One `cpu` preset serves all four environments (64 px, frameskip 5, batch 64, 5000 steps,
# the per-env CEM iterations of ENV_PLAN_DEFAULTS); what differs per environment is data,
# set in benchmarks/suite/suite_run.sh, and the few keys of ENV_CPU_OVERRIDES. Measured reasons
# (on the former environments: results/archive/former-envs/suite/, 3 eval seeds x 50):
# - tworoom: CEM 100 / BC 58 / video-inverse 63 against targets 90 / 50 / 50.
# - pusht: 75 / 64 / 69 against 70 / 50 / 50, CEM at SPEC's 30 iterations.
# - reacher: CEM 17 on expert episodes with model error 84% on the same starts
#   (results/archive/former-envs/model-vs-planner-reacher-expert.json); the same preset
#   on expert + random episodes reached 73 (82 on collector-seed-778 starts) with seed
#   11: the expert data's action coverage was the limit. Seeds 22 and 33 reached only 27
#   and 28 on that data
#   (model error 66% for seed 22, flat from step 3000:
#   results/archive/former-envs/curve-reacher-s22-steps.json, run as reacher-wstate3),
#   hence Reacher's override below.
# - cube: 74 / 53 / 53 against 70 / 50 / 50, from 1000 episodes rendered one row in five
#   (the rows clips read at frameskip 5); 60 of 150 starts were already solved, and on
#   the others BC and video-inverse reach ~21%: the next thing to measure there.
#
# ENV_CPU_OVERRIDES: where one environment's `cpu` recipe departs from the shared preset,
# {env: {section: {key: value}}}, applied to Qantara's preset when the training data names
# its env (`qantara train` reads the dataset's `env` attribute; a flag given still wins).
# Each entry is chosen on starts of a third collector seed (778), never on the evaluation
# starts (777):
# - reacher: objective.w_state 1 (LeWM's weight on the latent loss, against SPEC's 3), the
#   only change tried that moved seeds 22 and 33 (a lower lr did not: 28 against 22). CEM
#   on 50 of the 778 starts, w_state 3 -> 1: seed 22 22 -> 76, seed 33 32 -> 72 (which
#   decided it), seed 11 82 -> 64 (trained after; results/archive/former-envs/validation/
#   reacher-{wstate3,wstate1}-cpu-s*-val778.json). Their SIGReg term over steps 4500-5000
#   is 1.65, near LeWM's 1.49-1.52 on the same data and far from 3.20-3.24 at w_state 3
#   (results/archive/former-envs/validation/loss-windows.json and loss-windows.json beside
#   it). The suite's three Reacher cells: CEM 64.0 +- 5.8 against 42.7 +- 21.2 at w_state 3
#   (target 60). Chosen at w_sigreg 0.09 on the former data and kept at the preset's 0.18
#   on the noisy expert's data: seed 11, CEM 54 at w_state 1 against 50 at w_state 3
#   (results/experiments/validation/sigreg-reacher-{wstate1-sigreg0.18,sigreg0.18}-cpu-s11-
#   val778.json; docs/results.md, SIGReg section).
ENV_CPU_OVERRIDES: dict[str, dict[str, dict[str, object]]] = {
    "reacher": {"objective": {"w_state": 1.0}},
}


def preset(name: str, model: str = "qantara", env: str | None = None) -> Config:
    """`paper` (GPU, the published recipe) or `cpu` (measured to fit 2 cores), for Qantara
    or one of its baselines (`lewm`, `gcbc`) on the same encoder and data. `env` (the
    training data's) adds that environment's measured departures from `cpu`
    (ENV_CPU_OVERRIDES); the baselines keep their own objectives."""
    if model != "qantara":
        return _baseline(preset(name), model)
    if name == "cpu" and env in ENV_CPU_OVERRIDES:
        cfg = preset(name)
        for section, values in ENV_CPU_OVERRIDES[env].items():
            setattr(cfg, section, dataclasses.replace(getattr(cfg, section), **values))
        return cfg.validate()
    if name == "paper":
        return Config(preset="paper", objective=ObjectiveConfig(w_decoder=1.0)).validate()
    if name == "cpu":
        D = 64
        cfg = Config(
            preset="cpu",
            # a stride-4 stem then 32-64-128: 2x faster than the stride-2 16-32-64-128
            # stack it replaced, whose 32 px feature maps cost most of the step
            # (results/speed/train-throughput.json, encoder_candidates_cpu)
            encoder=EncoderConfig(
                kind="cnn",
                image_size=64,
                cnn_channels=(32, 64, 128),
                cnn_stem=4,
                latent_dim=D,
                projector_hidden=512,
            ),
            # the encoder's mirror, 32 decoded frames a step: ~5% of a step, a fifth of SPEC's
            # decoder (results/speed/train-throughput.json, decoder_candidates_cpu)
            decoder=DecoderConfig(kind="transpose", channels=(128, 64, 32), frames=32),
            predictor=PredictorConfig(
                latent_dim=D, width=128, depth=4, heads=4, head_dim=32, mlp_dim=512, head_hidden=512
            ),
            # SIGReg's statistic is N x a weighted sum, so its pull grows with the batch:
            # the paper's 0.09 is set at batch 128, twice the cpu batch. 0.18 restores it;
            # on validation starts it was level with 0.09 on Push-T and took Reacher's
            # CEM from 24 to 50 (docs/results.md; results/experiments/validation/sigreg-*)
            objective=ObjectiveConfig(sigreg_projections=256, w_sigreg=0.18, w_decoder=1.0),
            train=TrainConfig(batch_size=64, lr=1e-3, ckpt_every=250, log_every=10),
            plan=PlanConfig(state_steps=2),
        )
        return cfg.validate()
    raise ConfigError(f"unknown preset {name!r}; choose 'cpu' or 'paper'")


def _baseline(cfg: Config, model: str) -> Config:
    """A baseline on the preset's encoder. LeWM as its release configures it (predictor
    depth 6, 16 heads x 64, MLP 2048, projector 2048, dropout 0.1, lr 5e-5 at batch 128),
    scaled for `cpu` as Qantara's predictor is (depth 4, 4 x 32 heads, MLP 512). GCBC's
    transformer is sized near Qantara's parameter count (paper ~15.3M, cpu ~1.6M)."""
    paper = cfg.preset == "paper"
    D, A = cfg.predictor.latent_dim, cfg.predictor.action_dim
    if paper:
        size = {"width": 192, "depth": 8, "heads": 16, "head_dim": 64, "mlp_dim": 2048}
        size["head_hidden"] = 2048
    else:
        size = {"width": 128, "depth": 5, "heads": 4, "head_dim": 32, "mlp_dim": 512}
        size["head_hidden"] = 512
    cfg.model = model
    if model == "lewm":
        lewm = {**size, "depth": 6 if paper else 4}  # the release's depth, scaled as Qantara's
        cfg.predictor = PredictorConfig(latent_dim=D, action_dim=A, dropout=0.1, **lewm)
        cfg.objective = dataclasses.replace(cfg.objective, w_state=1.0, w_action=0.0)
        # the cpu lr is scaled from the paper's as Qantara's is (1e-3 / 3e-4); the sweep on
        # Two-Room's validation starts kept it (CEM 96 / 96 / 94 at 5e-5 / 1.67e-4 / 5e-4,
        # docs/results.md)
        cfg.train.lr = 5e-5 if paper else 5e-5 * (1e-3 / 3e-4)
    elif model == "gcbc":
        cfg.predictor = PredictorConfig(latent_dim=D, action_dim=A, **size)
        # lr: the preset's; the Two-Room sweep kept 1e-3 (GCBC 98 at 3e-4, 1e-3 and 3e-3)
        # no predicted latents to decode; SIGReg kept so the encoder is regularised alike
        cfg.objective = dataclasses.replace(cfg.objective, w_state=0.0, w_decoder=0.0)
    else:
        raise ConfigError(f"unknown model {model!r}; choose 'qantara', 'lewm' or 'gcbc'")
    return cfg.validate()


def apply_plan(cfg: Config, plan: dict) -> Config:
    """Inference-time plan values (`eval --plan`) over a loaded config, validated by name."""
    cfg.plan = dataclasses.replace(cfg.plan, **plan)
    return cfg.validate()

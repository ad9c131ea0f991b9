"""The joint bridge-flow loss: L = w_z L_bridge + w_a L_flow + w_sig SIGReg.

`compute_losses` assembles the terms for one batch (training calls only it); the
interpolants live in model/interpolants.py, shared with inference.
State axis (Brownian bridge between consecutive clean latents):
  z~_{t+1} = (1 - tau) z_t + tau z_{t+1} + gamma sqrt(tau (1 - tau)) eps_z,
  loss || z_hat_{t+1} - z_{t+1} ||^2 on blocks with tau_z < 1.
Action axis (noise-to-data flow matching):
  a~_t = tau a_t + (1 - tau) eps_a, loss || v_a - (a_t - eps_a) ||^2 on blocks with tau_a < 1.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from ..config import Config, ObjectiveConfig
from ..distributed import all_gather_with_grad
from ..model.encoder import preprocess
from ..model.interpolants import flow_interpolate, flow_velocity_target, state_interpolate
from ..model.predictor import Predictor
from ..model.sigreg import random_projections, sigreg
from .modes import sample_taus


def training_precision(precision: str, device: str) -> str:
    """What `train.precision` resolves to on this device: auto = bf16 on CUDA, else fp32."""
    cuda = str(device).startswith("cuda")
    return "bf16" if precision == "bf16" or (precision == "auto" and cuda) else "fp32"


def training_autocast(precision: str, device: str) -> torch.autocast:
    """bf16 autocast of the forward pass, or none; weights and optimiser stay fp32."""
    kind = "cuda" if str(device).startswith("cuda") else "cpu"
    bf16 = training_precision(precision, device) == "bf16"
    return torch.autocast(kind, dtype=torch.bfloat16, enabled=bf16)


def predictor_loss(
    predictor: Predictor,
    z: torch.Tensor,
    actions: torch.Tensor,
    cfg: ObjectiveConfig,
    g: torch.Generator,
    global_batch: int | None = None,
    row_offset: int = 0,
    world: int = 1,
    kernel: str = "explicit",
) -> dict[str, torch.Tensor]:
    """z: (B, T+1, D) clean latents; actions: (B, T, A). Replicates the batch once per
    replica (`ObjectiveConfig.replicas`: one per mode by default).

    Taus and noises are drawn for the whole global batch (rows row_offset ..
    row_offset+B are this process's), and the masked means divide by global
    counts, so data-parallel ranks reproduce the single-process loss exactly.
    Returns the state/action losses and the forward-mode predictions (decoder).
    """
    B, T1, D = z.shape
    T = T1 - 1
    modes = cfg.replica_modes()  # one per replica of the batch (matched compute: replicas)
    M = len(modes)
    GB = global_batch or B
    dev = z.device
    tau_a, tau_z = sample_taus(modes, GB, T, g, cfg.chain == "cumprod")
    eps_z = torch.randn(M * GB, T, D, generator=g)
    eps_a = torch.randn(M * GB, T, actions.shape[-1], generator=g)
    count_z = (tau_z < 1).sum().clamp_min(1) / world
    count_a = (tau_a < 1).sum().clamp_min(1) / world
    rows = (torch.arange(M)[:, None] * GB + row_offset + torch.arange(B)[None]).reshape(-1)
    tau_a, tau_z = tau_a[rows].to(dev), tau_z[rows].to(dev)
    eps_z, eps_a = eps_z[rows].to(dev, z.dtype), eps_a[rows].to(dev, z.dtype)
    zr = z.repeat(M, 1, 1)
    ar = actions.repeat(M, 1, 1)
    z_prev, z_next = zr[:, :-1], zr[:, 1:]
    tz = tau_z[..., None]
    z_noisy = state_interpolate(z_prev, z_next, tz, cfg.gamma, eps_z, cfg.bridge)
    a_noisy = flow_interpolate(ar, tau_a[..., None], eps_a)
    # block 0: start token + clean z_0
    ones = torch.ones(M * B, 1, device=dev)
    a_slots = torch.cat([torch.zeros_like(ar[:, :1]), a_noisy], 1)
    z_slots = torch.cat([zr[:, :1], z_noisy], 1)
    z_anchor = torch.cat([zr[:, :1], z_prev], 1)
    ta_all, tz_all = torch.cat([ones, tau_a], 1), torch.cat([ones, tau_z], 1)
    v_a, z_hat = predictor.full(a_slots, z_slots, ta_all, tz_all, z_anchor, kernel)
    v_a, z_hat = v_a[:, 1:], z_hat[:, 1:]
    err_z = (z_hat.float() - z_next.float()).pow(2).mean(-1)
    err_a = (v_a.float() - flow_velocity_target(ar, eps_a).float()).pow(2).mean(-1)
    loss_z = (err_z * (tau_z < 1)).sum() / count_z.to(dev)
    loss_a = (err_a * (tau_a < 1)).sum() / count_a.to(dev)
    # the decoder learns from the forward replica's predictions; a mode set without
    # `forward` gives it the first mode's, as the release does, so that no parameter is
    # left without a gradient (DDP requires one for every parameter)
    m = modes.index("forward") if "forward" in modes else 0
    fwd = z_hat[m * B : (m + 1) * B]
    return {"loss_z": loss_z, "loss_a": loss_a, "forward_z_hat": fwd}


def sigreg_loss(z: torch.Tensor, cfg: ObjectiveConfig, g: torch.Generator) -> torch.Tensor:
    """SIGReg on clean latents (B, T+1, D) -> frames x batch x D, fresh projections per step."""
    proj = random_projections(z.shape[-1], cfg.sigreg_projections, g, z.device)
    return sigreg(z.transpose(0, 1), proj)


def decoder_loss(
    decoder, z_hat_forward: torch.Tensor, target_pixels: torch.Tensor, frames: int = 0
) -> torch.Tensor:
    """MSE of decoded (detached) predicted latents to ImageNet-normalised frames 1..T.

    frames > 0 decodes only the first `frames` predictions of the batch: the decoder is
    for looking at latents, and a subsample per step trains it at a fraction of the cost.
    """
    z = z_hat_forward.detach().reshape(-1, z_hat_forward.shape[-1])
    px = target_pixels.reshape(-1, *target_pixels.shape[-3:])
    if frames:
        z, px = z[:frames], px[:frames]
    img = decoder(z)
    return F.mse_loss(img, preprocess(px, img.shape[-1]))


def compute_losses(
    model: torch.nn.Module,
    batch: dict[str, torch.Tensor],
    cfg: Config,
    g: torch.Generator,
    global_batch: int,
    row_offset: int,
    world: int,
) -> dict[str, torch.Tensor]:
    """All loss terms for a local slice of the global batch; the sum `loss` is what to minimise.

    Under data parallelism the terms are scaled so that the mean of the ranks' gradients
    equals the gradient of the global-batch loss.
    """
    module = model
    while hasattr(module, "module"):  # DDP(_EncodeWrapper(WorldModel))
        module = module.module
    ocfg = cfg.objective
    pixels = batch["pixels"]
    if cfg.model == "gcbc":  # the goal frame is encoded in the same (single, DDP) call
        pixels = torch.cat([pixels, batch["goal_pixels"][:, None]], 1)
    z = model(pixels) if model is not module else module.encode(pixels)
    if cfg.model != "qantara":
        return baseline_losses(module, z, batch, cfg, g, world)
    out = predictor_loss(
        module.predictor,
        z,
        batch["action"],
        ocfg,
        g,
        global_batch=global_batch,
        row_offset=row_offset,
        world=world,
        kernel=cfg.train.attention_kernel,
    )
    z_all = z
    if world > 1:
        z_all = torch.cat(all_gather_with_grad(z.contiguous()), 0)
    sig = sigreg_loss(z_all, ocfg, g)
    loss = ocfg.w_state * out["loss_z"] + ocfg.w_action * out["loss_a"] + ocfg.w_sigreg * sig
    terms = {"loss_z": out["loss_z"], "loss_a": out["loss_a"], "sigreg": sig}
    if module.decoder is not None:
        fwd = out["forward_z_hat"]
        if fwd is not None:
            dec = decoder_loss(module.decoder, fwd, batch["pixels"][:, 1:], cfg.decoder.frames)
            loss = loss + ocfg.w_decoder * dec
            terms["decoder"] = dec
    terms["loss"] = loss
    return terms


def baseline_losses(module, z, batch, cfg: Config, g, world: int) -> dict:
    """The baselines' terms on the same encoder, with the same SIGReg.

    lewm: teacher-forced MSE of the prediction of z_{t+1} from z_<=t and a_<=t (loss_z);
    gcbc: MSE of the action token after the context's last frame, from the last 1..h
    context latents and a hindsight goal latent (loss_a). Both are means over examples, so
    data parallelism averages them like the global batch (equal local batches).
    """
    ocfg, pred = cfg.objective, module.predictor
    if cfg.model == "gcbc":
        z, z_goal = z[:, :-1], z[:, -1]
    z_all = z
    if world > 1:
        z_all = torch.cat(all_gather_with_grad(z.contiguous()), 0)
    sig = sigreg_loss(z_all, ocfg, g)
    terms = {"sigreg": sig}
    if cfg.model == "lewm":
        z_hat = pred(z[:, :-1], batch["action"])
        terms["loss_z"] = (z_hat.float() - z[:, 1:].float()).pow(2).mean()
        loss = ocfg.w_state * terms["loss_z"]
        if module.decoder is not None:
            dec = decoder_loss(module.decoder, z_hat, batch["pixels"][:, 1:], cfg.decoder.frames)
            loss = loss + ocfg.w_decoder * dec
            terms["decoder"] = dec
    elif cfg.model == "gcbc":
        h = z.shape[1] - 1  # context: every frame but the last; target: the action after it
        # the context's length drawn per step in 1..h, as evaluation starts every episode
        # with one latent, then two, then h (the same draw on every rank: g is the step's)
        c = int(torch.randint(1, h + 1, (1,), generator=g))
        a_hat = pred(z[:, h - c : h], batch["action"][:, h - c : h - 1], z_goal)
        terms["loss_a"] = (a_hat.float() - batch["action"][:, h - 1].float()).pow(2).mean()
        loss = ocfg.w_action * terms["loss_a"]
    else:
        raise ValueError(f"unknown model {cfg.model!r}")
    terms["loss"] = loss + ocfg.w_sigreg * sig
    return terms

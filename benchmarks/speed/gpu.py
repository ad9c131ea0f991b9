"""The one prepared GPU check: training step, memory and planning latency on a CUDA card.

Made to finish in a few minutes on one H100 with nothing but the card's own PyTorch:
it imports only qantara's config, model and inference (no simulators, no tyro, no HDF5),
on random weights and random data, so `PYTHONPATH=src python3 benchmarks/speed/gpu.py` runs
from a bare checkout (see benchmarks/speed/gpu.sh). On a CPU, `--toy` runs the same code at
toy size (the tests do).

1. Training: the paper preset (224 px ViT-tiny, predictor depth 6), batch 128 clips x 5
   modes, bf16 autocast with fp32 weights and AdamW, `--train-steps` steps: median step
   time after warm-up, peak memory, first and last loss (finite).
2. Planning: one cached CEM iteration (300 candidates, horizon 5) and one BC call, each
   at batch 1 (one episode), eager and, with `--compile`, with the predictor under
   torch.compile(mode="reduce-overhead"), which captures CUDA graphs on a GPU, then the
   library's own `plan.compile` (its blocks under inductor, `infer/compiled.py`): what
   decides whether that should be the default on CUDA.

The JSON is rewritten after every measurement (`complete` false until the end), so a
run cut short by its time limit still returns what it measured; past `--budget-s`
seconds the remaining planning variants are skipped and named.

    python benchmarks/speed/gpu.py [--toy] [--train-steps 200] [--compile] [--budget-s 400] \
        [--out results/speed/gpu.json]
"""

from __future__ import annotations

import argparse
import copy
import math
import shlex
import statistics
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: _timing
from _timing import write_result  # noqa: E402

from qantara.config import preset  # noqa: E402
from qantara.infer.compiled import compiled as compiled_blocks  # noqa: E402
from qantara.infer.policy import PARADIGMS, inference_dtype, predictor_in  # noqa: E402
from qantara.model.world_model import WorldModel  # noqa: E402
from qantara.train.objective import compute_losses, training_autocast  # noqa: E402
from qantara.train.optim import make_optimizer  # noqa: E402


def toy(cfg):
    """The tests' tiny model (milliseconds per step on a CPU)."""
    cfg.encoder.kind, cfg.encoder.image_size = "cnn", 32
    cfg.encoder.cnn_channels, cfg.encoder.projector_hidden = (8, 8), 32
    cfg.encoder.latent_dim = cfg.predictor.latent_dim = 16
    cfg.predictor.width, cfg.predictor.depth, cfg.predictor.heads = 32, 2, 2
    cfg.predictor.head_dim, cfg.predictor.mlp_dim, cfg.predictor.head_hidden = 16, 64, 64
    cfg.objective.sigreg_projections, cfg.train.batch_size = 32, 8
    cfg.plan.candidates, cfg.plan.elites = 32, 4
    return cfg


def sync(device: str) -> None:
    if device == "cuda":
        torch.cuda.synchronize()


def timed(fn, device: str, repeats: int, warmup: int) -> list[float]:
    for _ in range(warmup):
        fn()
    sync(device)
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        sync(device)
        out.append(time.perf_counter() - t0)
    return out


def training(cfg, device: str, steps: int, precision: str) -> dict:
    torch.manual_seed(0)
    model = WorldModel(cfg).to(device).train()
    opt = make_optimizer(model, cfg.train)
    B, S, T = cfg.train.batch_size, cfg.encoder.image_size, cfg.num_frames
    g = torch.Generator(device="cpu").manual_seed(0)
    batch = {
        "pixels": torch.randint(0, 256, (B, T, S, S, 3), dtype=torch.uint8, generator=g).to(device),
        "action": torch.randn(B, T - 1, cfg.predictor.action_dim, generator=g).to(device),
    }
    autocast = training_autocast(precision, device)
    losses = []

    def step():
        with autocast:
            g_step = torch.Generator().manual_seed(len(losses))
            terms = compute_losses(model, batch, cfg, g_step, B, 0, 1)
        opt.zero_grad(set_to_none=True)
        terms["loss"].backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.train.grad_clip)
        opt.step()
        losses.append(terms["loss"].detach())

    if device == "cuda":
        torch.cuda.reset_peak_memory_stats()
    warm = min(5, max(1, steps // 10))
    times = timed(step, device, max(1, steps - warm), warm)
    first, last = float(losses[0]), float(losses[-1])
    return {
        "precision": precision,
        "batch_clips": B,
        "rows_per_step": B * len(cfg.objective.modes),
        "steps": len(losses),
        "step_ms_median": 1e3 * statistics.median(times),
        "peak_memory_gib": torch.cuda.max_memory_allocated() / 2**30 if device == "cuda" else None,
        "loss_first": first,
        "loss_last": last,
        "finite": math.isfinite(first) and math.isfinite(last),
        "parameters": sum(p.numel() for p in model.parameters()),
    }


VARIANTS = ("eager", "compiled", "plan_compile")  # the last two only with --compile


def planning(cfg, device: str, compile_: bool, repeats: int, out: dict, save, deadline) -> dict:
    """Fills `out` variant by variant, calling save() after each."""
    torch.manual_seed(0)
    model = WorldModel(cfg).to(device).eval()
    with torch.no_grad():  # zero-initialised layers would make the predictor trivial
        for p in model.parameters():
            if p.abs().sum() == 0:
                p.normal_(0, 0.02)
    plan = cfg.plan
    plan.iterations = 1
    D, A, h = cfg.predictor.latent_dim, cfg.predictor.action_dim, plan.history
    z1, a1 = torch.randn(1, 1, D, device=device), torch.zeros(1, 0, A, device=device)
    z3, a3 = torch.randn(1, h, D, device=device), torch.randn(1, h - 1, A, device=device)
    goal = torch.randn(1, D, device=device)
    out.update(candidates=plan.candidates, horizon=plan.horizon, state_steps=plan.state_steps)
    for label in VARIANTS if compile_ else VARIANTS[:1]:
        if label != "eager" and time.perf_counter() > deadline:
            out.setdefault("skipped_past_budget", []).append(label)
            save()
            continue
        compiled = label != "eager"
        # a copy of its own: compiling its forward leaves the model's predictor alone
        pred = copy.deepcopy(predictor_in(model, inference_dtype("auto", device)))
        t0 = time.perf_counter()
        if label == "compiled":  # instance-level forward: the paradigm's calls go through it
            pred.forward = torch.compile(pred.forward, mode="reduce-overhead", dynamic=False)
        elif label == "plan_compile":
            pred = compiled_blocks(pred)
        for name, (z, a) in (("cem_iteration", (z1, a1)), ("bc_call", (z3, a3))):
            para = PARADIGMS["cem" if name == "cem_iteration" else "bc"](model, plan, True, pred)

            def call(para=para, z=z, a=a):
                with torch.inference_mode():
                    para.tokens(z, a, goal, torch.Generator().manual_seed(0))

            times = timed(call, device, repeats, 3 if compiled else 1)
            out[f"{name}_{label}_ms"] = 1e3 * statistics.median(times)
        if compiled:
            out[f"{label}_compile_and_warmup_s"] = time.perf_counter() - t0
        out["predictor_dtype"] = str(next(pred.parameters()).dtype)
        save()
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--toy", action="store_true", help="tiny model (CPU tests)")
    ap.add_argument("--train-steps", type=int, default=200)
    ap.add_argument("--repeats", type=int, default=10)
    ap.add_argument("--compile", action="store_true", help="also time torch.compile")
    ap.add_argument(
        "--budget-s", type=float, default=400, help="skip planning variants started later"
    )
    ap.add_argument("--out", default="results/speed/gpu.json")
    args = ap.parse_args()
    device = "cuda" if torch.cuda.is_available() else "cpu"
    name = "toy" if args.toy else "paper"
    t0 = time.perf_counter()

    def cfg():
        c = preset("paper").with_action_dim(2)
        return (toy(c) if args.toy else c).with_action_dim(2).validate()

    doc = {
        "command": "python benchmarks/speed/gpu.py " + shlex.join(sys.argv[1:]),
        "device": torch.cuda.get_device_name(0) if device == "cuda" else "cpu",
        "torch": torch.__version__,
        "preset": name,
        "complete": False,
        "training": [],
        "planning_batch_1": {},
    }

    def save():
        doc["seconds"] = round(time.perf_counter() - t0, 1)
        write_result(args.out, doc)

    for precision in ("bf16", "fp32"):
        doc["training"].append(training(cfg(), device, args.train_steps, precision))
        save()
    deadline = t0 + args.budget_s
    planning(cfg(), device, args.compile, args.repeats, doc["planning_batch_1"], save, deadline)
    doc["complete"] = True
    save()


if __name__ == "__main__":
    main()

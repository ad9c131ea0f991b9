"""Training-step speed: the cpu preset's full step and the paper predictor's training step,
fp32 and bf16, this code against an earlier commit's, measured in one run.

    python benchmarks/speed/train_throughput.py [--baseline 86e8a84] [--rounds 3] [--repeats 5]
        [--out results/speed/train-throughput.json] [--bf16]

bf16 is timed only on a CPU with bf16 matrix units (`--bf16` forces it): elsewhere it
is emulated two orders of magnitude slower than fp32 and the run takes hours.

The earlier commit is checked out in a temporary git worktree and timed by this same
file in `--worker` mode with that commit's package on the path, one process after the
other (never in parallel); with `--rounds R` the two alternate R times and each row
is the median round's (this host's speed drifts by tens of percent over minutes). A
worker times only what both versions define the same way: the preset, WorldModel,
compute_losses / predictor_loss and the optimiser of that version's training loop.
Also times, for this code only: the paper predictor with each attention kernel
(`kernels`, one after the other; `attention_kernels.py` alternates them), the same step's matrix
products alone (`paper_predictor_matmuls`: this host's ceiling for that work), and the
encoder candidates considered for the cpu preset (forward + backward of 256 frames),
which is how its encoder was chosen.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import resource
import shlex
import subprocess
import sys
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: _timing
from _timing import cpu_flags, median_seconds, precisions, worktree  # noqa: E402

from qantara.timing import median_rows  # noqa: E402


def _optimizer(model, cfg):
    """The optimiser of the version under test (the fused AdamW since it was added)."""
    try:
        from qantara.train.optim import make_optimizer
    except ImportError:  # versions before train/optim.py: AdamW's default loop
        return torch.optim.AdamW(model.parameters(), lr=cfg.train.lr)
    return make_optimizer(model, cfg.train)


def _autocast(precision: str):
    return torch.autocast("cpu", dtype=torch.bfloat16, enabled=precision == "bf16")


def _cpu_preset_step(precision: str, decoder: bool = True, kernel: str | None = None):
    """One cpu-preset training step as a callable: encode 64 clips x 4 frames, all losses,
    AdamW (decoder=False: without the visualisation decoder's share; kernel None: the
    version's own attention kernel). Returns (step, model, batch size)."""
    from qantara.config import preset
    from qantara.model.world_model import WorldModel
    from qantara.train.loop import step_generator
    from qantara.train.objective import compute_losses

    torch.manual_seed(0)
    cfg = preset("cpu").with_action_dim(2)
    if not decoder:
        cfg.objective.w_decoder = 0.0
    if kernel:
        cfg.train.attention_kernel = kernel
    B, S = cfg.train.batch_size, cfg.encoder.image_size
    model = WorldModel(cfg)
    opt = _optimizer(model, cfg)
    batch = {
        "pixels": torch.randint(0, 255, (B, cfg.num_frames, S, S, 3), dtype=torch.uint8),
        "action": torch.randn(B, cfg.num_frames - 1, cfg.predictor.action_dim),
    }
    step = [0]

    def one():
        with _autocast(precision):
            loss = compute_losses(model, batch, cfg, step_generator(0, step[0]), B, 0, 1)["loss"]
        opt.zero_grad()
        loss.backward()
        opt.step()
        step[0] += 1

    return one, model, B


def full_step(precision: str, repeats: int, decoder: bool = True) -> dict:
    """The cpu preset's training step, timed."""
    one, model, B = _cpu_preset_step(precision, decoder)
    sec = median_seconds(one, repeats=repeats, warmup=2)
    return {
        "precision": precision,
        "seconds_per_step": sec,
        "samples_per_s": B / sec,
        "batch_size": B,
        "decoder": model.decoder is not None,
        "parameters": model.num_parameters(),
    }


def _paper_predictor_step(precision: str, kernel: str | None):
    """One forward + backward of the paper predictor at B = 128 clips x 5 modes (640 rows
    of 8 tokens), from latents, as a callable; kernel None: the version's own default."""
    from qantara.config import preset
    from qantara.model.world_model import WorldModel
    from qantara.train.loop import step_generator
    from qantara.train.objective import predictor_loss

    torch.manual_seed(0)
    cfg = preset("paper").with_action_dim(2)
    B, D = cfg.train.batch_size, cfg.predictor.latent_dim
    pred = WorldModel(cfg).predictor
    z0 = torch.randn(B, cfg.num_frames, D)
    act = torch.randn(B, cfg.num_frames - 1, cfg.predictor.action_dim)
    kernel = kernel or getattr(cfg.train, "attention_kernel", None)
    kw = {"kernel": kernel} if kernel else {}

    def one():
        z = z0.clone().requires_grad_()
        with _autocast(precision):
            out = predictor_loss(pred, z, act, cfg.objective, step_generator(0, 0), **kw)
        (out["loss_z"] + out["loss_a"]).backward()

    return one, kernel, B * len(cfg.objective.modes)


def paper_predictor(precision: str, repeats: int, kernel: str | None = None) -> dict:
    """The paper predictor's training step (the predictor's share of a paper-preset step)."""
    from torch.utils.flop_counter import FlopCounterMode

    one, kernel, rows = _paper_predictor_step(precision, kernel)
    with FlopCounterMode(display=False) as counter:
        one()
    gflop = counter.get_total_flops() / 1e9
    sec = median_seconds(one, repeats=repeats, warmup=1)
    return {
        "precision": precision,
        "kernel": kernel,
        "fwd_bwd_ms": sec * 1e3,
        "gflop": gflop,
        "gflop_per_s": gflop / sec,
        "rows": rows,
    }


def paper_predictor_matmuls(repeats: int) -> dict:
    """The same step's matrix products alone: every mm / bmm / addmm / baddbmm of one fp32
    forward + backward, replayed on fresh tensors of their shapes. The rate this host's
    BLAS reaches on exactly this work bounds `paper_predictor`'s."""
    from torch.utils._python_dispatch import TorchDispatchMode

    aten = torch.ops.aten
    products = {aten.mm.default, aten.bmm.default, aten.addmm.default, aten.baddbmm.default}
    calls = []

    class Record(TorchDispatchMode):
        def __torch_dispatch__(self, func, types, args=(), kwargs=None):
            if func in products:
                shapes = [tuple(a.shape) for a in args if isinstance(a, torch.Tensor)]
                calls.append((func, shapes, kwargs or {}))
            return func(*args, **(kwargs or {}))

    one, _, _ = _paper_predictor_step("fp32", None)
    with Record():
        one()
    replay = [(f, [torch.randn(s) for s in shapes], kw) for f, shapes, kw in calls]
    flop = 0
    for _, shapes, _ in calls:
        a, b = shapes[-2], shapes[-1]  # the two matrices (after addmm's / baddbmm's input)
        flop += 2 * (a[0] if len(a) == 3 else 1) * a[-2] * a[-1] * b[-1]

    def products_only():
        for f, xs, kw in replay:
            f(*xs, **kw)

    sec = median_seconds(products_only, repeats=repeats, warmup=1)
    return {
        "products": len(replay),
        "ms": sec * 1e3,
        "gflop": flop / 1e9,
        "gflop_per_s": flop / 1e9 / sec,
    }


def measure(repeats: int, labels: list[str]) -> dict:
    import qantara
    from qantara.config import preset

    doc = {
        "package": str(Path(qantara.__file__).parent),
        "cpu_preset_step": [full_step(p, repeats) for p in labels],
        "paper_predictor": [paper_predictor(p, max(3, repeats // 2)) for p in labels],
    }
    if preset("cpu").objective.w_decoder > 0:
        doc["cpu_preset_step_without_decoder"] = full_step("fp32", repeats, decoder=False)
    return doc


@contextlib.contextmanager
def baseline_worker(rev: str, repeats: int, labels: list[str]):
    """A callable that runs `measure` of commit `rev` (checked out once in a temporary
    worktree) by this file in worker mode, in its own process, and returns its doc."""
    with worktree(rev) as (sha, tree):
        out = tree.parent / "out.json"

        def run() -> dict:
            env = {**os.environ, "PYTHONPATH": str(tree / "src")}
            cmd = [sys.executable, __file__, "--worker", str(out), "--repeats", str(repeats)]
            cmd += ["--precisions", *labels]
            subprocess.run(cmd, check=True, env=env, cwd=tree.parent)
            return {"commit": sha, **json.loads(out.read_text())}

        yield run


# the timed rows of `measure`'s document, each with the key it is ranked by across rounds
TIMED_ROWS = {
    "cpu_preset_step": "seconds_per_step",
    "paper_predictor": "fwd_bwd_ms",
    "cpu_preset_step_without_decoder": "seconds_per_step",
}


def encoder_candidates(repeats: int) -> list[dict]:
    from qantara.model.encoder import Encoder, EncoderConfig

    px = torch.randint(0, 255, (256, 64, 64, 3), dtype=torch.uint8)  # 64 clips x 4 frames
    common = {"kind": "cnn", "image_size": 64, "latent_dim": 64, "projector_hidden": 512}
    vit = {"kind": "vit", "image_size": 64, "patch": 8, "latent_dim": 64, "projector_hidden": 512}
    cands = {
        "cnn stem 4, 32-64-128 (chosen)": EncoderConfig(
            **common, cnn_channels=(32, 64, 128), cnn_stem=4
        ),
        "cnn stem 2, 16-32-64-128 (the earlier choice)": EncoderConfig(
            **common, cnn_channels=(16, 32, 64, 128)
        ),
        "cnn stem 4, 32-64-128-256": EncoderConfig(
            **common, cnn_channels=(32, 64, 128, 256), cnn_stem=4
        ),
        "cnn stem 2, 32-64-96-128": EncoderConfig(**common, cnn_channels=(32, 64, 96, 128)),
        "vit patch 8, width 96, depth 3": EncoderConfig(
            **vit, width=96, depth=3, heads=3, mlp_dim=384
        ),
    }
    rows = []
    for name, cfg in cands.items():
        enc = Encoder(cfg)
        rows.append(
            {
                "encoder": name,
                "parameters": sum(p.numel() for p in enc.parameters()),
                "fwd_bwd_seconds_256_frames": median_seconds(
                    lambda enc=enc: enc(px).sum().backward(), repeats=repeats
                ),
            }
        )
    return rows


def decoder_candidates(repeats: int) -> list[dict]:
    """The visualisation decoder's forward + backward on 32 latents at 64 px: SPEC's
    (bilinear upsampling) against the transposed-conv mirror of the cpu encoder."""
    from qantara.model.encoder import Decoder, DecoderConfig

    z = torch.randn(32, 64)
    cands = {
        "upsample 128-64-32-16-16-16 (SPEC, the paper preset)": DecoderConfig(),
        "transpose 128-64-32 (the cpu preset)": DecoderConfig("transpose", (128, 64, 32)),
    }
    rows = []
    for name, cfg in cands.items():
        dec = Decoder(64, 64, cfg)
        rows.append(
            {
                "decoder": name,
                "parameters": sum(p.numel() for p in dec.parameters()),
                "fwd_bwd_ms_32_frames": 1000
                * median_seconds(lambda dec=dec: dec(z).square().mean().backward(), repeats),
            }
        )
    return rows


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--baseline", default=None, help="a commit to time beside this code")
    ap.add_argument("--rounds", type=int, default=1, help="before/after pairs, alternating")
    ap.add_argument(
        "--after", default=None, help="the later commit (default: this checkout's code)"
    )
    ap.add_argument("--out", default="results/speed/train-throughput.json")
    ap.add_argument("--bf16", action="store_true", help="time bf16 even without bf16 units")
    ap.add_argument("--worker", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--precisions", nargs="+", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:  # inside baseline(): this version's numbers only
        Path(args.worker).write_text(json.dumps(measure(args.repeats, args.precisions)))
        return
    flags = cpu_flags()
    labels = precisions(flags, args.bf16)
    sys.path.insert(0, str(ROOT / "src"))
    from _timing import write_result

    doc = {
        "command": "python benchmarks/speed/train_throughput.py " + shlex.join(sys.argv[1:]),
        "torch_threads": torch.get_num_threads(),
        "cpu_count": os.cpu_count(),
        "cpu_flags": flags,
        "precisions": labels,
    }
    before, after = [], []
    with contextlib.ExitStack() as stack:
        worker = None
        if args.baseline:
            worker = stack.enter_context(baseline_worker(args.baseline, args.repeats, labels))
        # a recorded comparison is remade with the code it recorded (its own worktree)
        later = None
        if args.after:
            later = stack.enter_context(baseline_worker(args.after, args.repeats, labels))
        for _ in range(args.rounds):  # alternating, so a drift of the host hits both
            if worker:
                before.append(worker())
            after.append(later() if later else measure(args.repeats, labels))
    if before:
        doc["before"] = median_rows(before, TIMED_ROWS)
        doc["before_rounds"] = before
    doc["after"] = median_rows(after, TIMED_ROWS)
    doc["after_rounds"] = after
    # the attention kernels side by side, and the same work's matrix products alone
    doc["kernels"] = [paper_predictor("fp32", args.repeats, k) for k in ("explicit", "fused")]
    doc["paper_predictor_matmuls"] = paper_predictor_matmuls(args.repeats)
    doc["peak_rss_mib"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    if args.baseline:
        b, a = doc["before"], doc["after"]
        doc["speedup"] = {
            f"cpu_preset_step_{x['precision']}": x["seconds_per_step"] / y["seconds_per_step"]
            for x, y in zip(b["cpu_preset_step"], a["cpu_preset_step"])
        } | {
            f"paper_predictor_{x['precision']}": x["fwd_bwd_ms"] / y["fwd_bwd_ms"]
            for x, y in zip(b["paper_predictor"], a["paper_predictor"])
        }
    doc["encoder_candidates_cpu"] = encoder_candidates(args.repeats)
    doc["decoder_candidates_cpu"] = decoder_candidates(args.repeats)
    from qantara.config import preset
    from qantara.model.world_model import WorldModel

    doc["parameters"] = {  # Qantara and the baselines on the same encoder, per preset
        f"{scale}/{model}": WorldModel(preset(scale, model).with_action_dim(2)).num_parameters()
        for scale in ("cpu", "paper")
        for model in ("qantara", "lewm", "gcbc")
    }
    write_result(args.out, doc)


if __name__ == "__main__":
    main()

"""Planning cost: ms per CEM iteration and per BC / video-inverse call, cached vs full recompute.

All variants run in the same process on the same random weights and inputs:
full recompute in fp32 (the reference), the cached-context rollout in fp32 (the
cache alone), and both with the predictor in bf16 (what `plan.precision=auto`
picks on CUDA and on CPUs with AMX). Horizon 5, 300 candidates, the preset's K;
`--episodes` sets how many episodes are planned in lockstep. The CEM rows also count
the floating-point work of one iteration (counted in fp32, full and cached: `*_gflop`), so
each precision's rate and, with this host's matmul ceiling, the bound on its time can be
read. The bf16 rows are left out on a CPU without bf16 matrix units (`--bf16` forces them),
where bf16 is emulated two orders of magnitude slower and `auto` never picks it.

    python benchmarks/speed/planning.py [--presets cpu paper] [--episodes 1 10] [--out ...] [--bf16]
"""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

import torch
from torch.utils.flop_counter import FlopCounterMode

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: _timing
from _timing import (  # noqa: E402
    configured,
    cpu_flags,
    median_seconds,
    parse_args,
    precisions,
    write_result,
)

from qantara.config import preset  # noqa: E402
from qantara.infer.policy import PARADIGMS, inference_dtype, paradigm_class, predictor_in  # noqa: E402
from qantara.model.world_model import WorldModel  # noqa: E402


def random_model(name: str, model: str = "qantara") -> WorldModel:
    torch.manual_seed(0)
    cfg = configured(name) if model == "qantara" else preset(name, model)
    model = WorldModel(cfg.with_action_dim(2)).eval()
    with torch.no_grad():  # zero-initialised layers would make the predictor trivial
        for p in model.parameters():
            if p.abs().sum() == 0:
                p.normal_(0, 0.02)
    return model


def cem_iteration(name: str, episodes: int, precision: str, wrap=None):
    """One cached CEM iteration on random weights (the same for every call of `name`),
    from one frame per episode: returns (call -> the plan's tokens, the predictor it
    runs, the plan config). `wrap` (e.g. `infer.compiled.compiled`) turns the predictor
    into the one that runs."""
    model = random_model(name)
    plan = model.cfg.plan
    plan.iterations = 1
    D, A = model.cfg.predictor.latent_dim, model.cfg.predictor.action_dim
    z, a, goal = torch.randn(episodes, 1, D), torch.zeros(episodes, 0, A), torch.randn(episodes, D)
    pred = predictor_in(model, inference_dtype(precision))
    pred = wrap(pred) if wrap else pred
    p = PARADIGMS["cem"](model, plan, True, pred)

    def call():
        with torch.inference_mode():
            return p.tokens(z, a, goal, torch.Generator().manual_seed(0))

    return call, pred, plan


def bench_preset(name: str, repeats: int, episodes: int, labels: list[str]) -> dict:
    model = random_model(name)
    cfg = model.cfg
    plan = cfg.plan
    plan.iterations = 1  # time one CEM iteration
    D, A = cfg.predictor.latent_dim, cfg.predictor.action_dim
    z1 = torch.randn(episodes, 1, D)
    a1 = torch.zeros(episodes, 0, A)
    h = plan.history  # BC and video-inverse read the training window's 3 clean latents
    z2 = torch.randn(episodes, h, D)
    a2 = torch.randn(episodes, h - 1, A)
    goal = torch.randn(episodes, D)
    out = {
        "preset": name,
        "episodes": episodes,
        "candidates": plan.candidates,
        "horizon": plan.horizon,
        "state_steps": plan.state_steps,
        "action_steps": plan.action_steps,
    }
    predictors = {p: predictor_in(model, inference_dtype(p)) for p in labels}
    variants = [(path, p) for p in labels for path in ("full", "cached")]
    for paradigm, (z, a) in (("cem", (z1, a1)), ("bc", (z2, a2)), ("video_inverse", (z2, a2))):
        row = {}
        for path, precision in variants:
            p = PARADIGMS[paradigm](model, plan, path == "cached", predictors[precision])
            g = torch.Generator().manual_seed(0)

            def call(p=p, g=g, z=z, a=a):
                with torch.inference_mode():
                    p.tokens(z, a, goal, g)

            slow = paradigm == "cem" and path == "full" and name != "cpu"
            reps = max(2, repeats // 2) if slow else repeats
            row[f"{path}_{precision}_ms"] = 1000 * median_seconds(call, reps)
            if paradigm == "cem":  # the work (counted once, in fp32), so a rate and a bound
                if precision == "fp32":  # labels list fp32 first
                    with FlopCounterMode(display=False) as counter:
                        call()
                    row[f"{path}_gflop"] = counter.get_total_flops() / 1e9
                row[f"{path}_{precision}_gflop_per_s"] = (
                    row[f"{path}_gflop"] / row[f"{path}_{precision}_ms"] * 1e3
                )
        ref = row["full_fp32_ms"]
        row["speedup_cache_fp32"] = ref / row["cached_fp32_ms"]
        if "bf16" in labels:
            row["speedup_cache_bf16"] = row["full_bf16_ms"] / row["cached_bf16_ms"]
            row["speedup_bf16_cached_over_fp32_full"] = ref / row["cached_bf16_ms"]
        key = "cem_iteration" if paradigm == "cem" else f"{paradigm}_call"
        out[key] = row
    # the LeWM baseline's CEM iteration (its own rollout: one call per horizon step, no K
    # steps, no cache), same candidates and horizon, beside Qantara's in this process
    lewm = random_model(name, "lewm")
    row = {}
    for precision in labels:
        p = paradigm_class("lewm", "cem")(
            lewm, plan, False, predictor_in(lewm, inference_dtype(precision))
        )
        g = torch.Generator().manual_seed(0)

        def call(p=p, g=g):
            with torch.inference_mode():
                p.tokens(z1, a1, goal, g)

        row[f"{precision}_ms"] = 1000 * median_seconds(call, repeats)
    last = labels[-1]  # bf16 where it is timed: what `auto` runs on such a machine
    row[f"qantara_cached_{last}_over_lewm_{last}"] = (
        out["cem_iteration"][f"cached_{last}_ms"] / row[f"{last}_ms"]
    )
    out["lewm_cem_iteration"] = row
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--presets", nargs="+", default=["cpu", "paper"])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--episodes", type=int, nargs="+", default=[1])
    ap.add_argument("--out", default="results/speed/planning.json")
    ap.add_argument("--bf16", action="store_true", help="time bf16 even without bf16 units")
    args = parse_args(ap)
    flags = cpu_flags()
    labels = precisions(flags, args.bf16)
    doc = {
        "command": "python benchmarks/speed/planning.py " + shlex.join(sys.argv[1:]),
        "torch_threads": torch.get_num_threads(),
        "device": "cpu",
        "amx": bool(getattr(torch.cpu, "_is_amx_tile_supported", lambda: False)()),
        "cpu_flags": flags,
        "precisions": labels,
        "results": [
            bench_preset(n, args.repeats, e, labels) for n in args.presets for e in args.episodes
        ],
    }
    write_result(args.out, doc)


if __name__ == "__main__":
    main()

"""Why a real training run steps slower than the throughput benchmark.

`train_throughput.py` times the cpu preset from random weights on random pixels (0.26 s
a step); the suite's Qantara runs log 0.30-0.82 s a step over steps 1000-5000 on the same
machine, while LeWM runs hold 0.17-0.20 s. This times training steps resumed from a run's
checkpoint (its weights, optimiser state and data) against the same steps from random
weights, and each with the CPU's denormal floats flushed to zero, in one process,
alternating the variants so that machine drift hits them alike; it also records the
logged step time of every run in `--logged` with the host CPU its results name.

    python benchmarks/speed/trained_step.py --run runs/reacher-cpu-s22 --data data/reacher-cpu.h5 \
        --out results/speed/trained-step.json
"""

from __future__ import annotations

import argparse
import copy
import csv
import json
import shlex
import statistics
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: _timing
from _timing import write_result  # noqa: E402

from qantara import checkpoint  # noqa: E402
from qantara.data.clips import ClipDataset  # noqa: E402
from qantara.model.world_model import WorldModel  # noqa: E402
from qantara.train.batches import BatchPlan  # noqa: E402
from qantara.train.loop import step_generator  # noqa: E402
from qantara.train.objective import compute_losses  # noqa: E402
from qantara.train.optim import make_optimizer  # noqa: E402


def denormal_share(tensors) -> float:
    tiny = torch.finfo(torch.float32).tiny
    n = d = 0
    for t in tensors:
        t = t.detach().float()
        n += t.numel()
        d += int(((t != 0) & (t.abs() < tiny)).sum())
    return d / max(n, 1)


def logged_step_seconds(files: list[Path], lo: int = 1000, hi: int = 5000) -> dict:
    """Seconds per step over steps lo..hi from each run's logged metrics (the `seconds`
    column), with the host CPU its evaluation JSON beside it names."""
    out = {}
    for f in sorted(files):
        with open(f, newline="") as fh:
            sec = {int(r["step"]): float(r["seconds"]) for r in csv.DictReader(fh)}
        if lo not in sec or hi not in sec:
            continue
        ev = f.with_name(f.name.replace("-metrics.csv", ".json"))
        cpu = json.loads(ev.read_text()).get("provenance", {}).get("cpu") if ev.exists() else None
        out[f.name.removesuffix("-metrics.csv")] = {
            "seconds_per_step": (sec[hi] - sec[lo]) / (hi - lo),
            "cpu": cpu,
        }
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--run", required=True, help="a training run directory (its latest step)")
    ap.add_argument("--data", required=True, help="the run's training data")
    ap.add_argument("--steps", type=int, default=6, help="steps per timed block")
    ap.add_argument("--rounds", type=int, default=3, help="blocks per variant, alternating")
    ap.add_argument(
        "--logged",
        default="results/suite",
        help="a folder of runs' *-metrics.csv whose logged step times to record beside",
    )
    ap.add_argument("--out", required=True)
    args = ap.parse_args()
    doc = checkpoint.read_doc(Path(args.run))
    cfg = checkpoint.config_of(doc)
    ds = ClipDataset(args.data, cfg.num_frames, cfg.frameskip)
    cfg.with_action_dim(ds.action_dim)
    plan = BatchPlan(len(ds), cfg.train.batch_size, cfg.train.seed)
    start = int(doc["step"])

    def fresh(trained: bool):
        torch.manual_seed(0)
        model = WorldModel(cfg)
        opt = make_optimizer(model, cfg.train)
        if trained:
            checkpoint.load_weights(Path(args.run), model)
            checkpoint.load_optimizer(Path(args.run), opt)
        for g in opt.param_groups:  # a small constant lr: the timing, not the schedule
            g["lr"] = cfg.train.lr * 0.1
        return model, opt

    states = {"trained": fresh(True), "random_init": fresh(False)}
    pristine = {
        k: (copy.deepcopy(m.state_dict()), copy.deepcopy(o.state_dict()))
        for k, (m, o) in states.items()
    }
    batches = [ds.batch(plan.indices(start + i)) for i in range(args.steps)]

    def block(name: str) -> float:
        model, opt = states[name]
        model.load_state_dict(pristine[name][0])
        opt.load_state_dict(pristine[name][1])
        model.train()
        t0 = time.perf_counter()
        for i, batch in enumerate(batches):
            terms = compute_losses(
                model, batch, cfg, step_generator(0, start + i), cfg.train.batch_size, 0, 1
            )
            opt.zero_grad(set_to_none=True)
            terms["loss"].backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.train.grad_clip)
            opt.step()
        return (time.perf_counter() - t0) / len(batches)

    variants = [(n, f) for n in states for f in (False, True)]
    times = {f"{n}{'_flush' if f else ''}": [] for n, f in variants}
    for n, f in variants:  # warm-up of every variant
        torch.set_flush_denormal(f)
        block(n)
    for _ in range(args.rounds):
        for n, f in variants:
            torch.set_flush_denormal(f)
            times[f"{n}{'_flush' if f else ''}"].append(block(n))
    torch.set_flush_denormal(False)
    med = {k: statistics.median(v) for k, v in times.items()}
    model, opt = states["trained"]
    model.load_state_dict(pristine["trained"][0])
    opt.load_state_dict(pristine["trained"][1])
    write_result(
        Path(args.out),
        {
            "command": "python benchmarks/speed/trained_step.py " + shlex.join(sys.argv[1:]),
            "run": args.run,
            "step": start,
            "torch_threads": torch.get_num_threads(),
            "seconds_per_step": med,
            "seconds_per_step_all": times,
            "trained_over_random_init": med["trained"] / med["random_init"],
            "flush_speedup_trained": med["trained"] / med["trained_flush"],
            "flush_speedup_random_init": med["random_init"] / med["random_init_flush"],
            "logged_seconds_per_step_1000_5000": logged_step_seconds(
                list(Path(args.logged).glob("*-metrics.csv"))
            ),
            "denormal_share": {
                "weights": denormal_share(model.parameters()),
                "optimiser_state": denormal_share(
                    t for s in opt.state.values() for t in s.values() if torch.is_tensor(t)
                ),
            },
        },
    )


if __name__ == "__main__":
    main()

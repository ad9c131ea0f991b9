"""Goal-aware control near BC's cost: success rate against batch-1 latency for CEM at a few
iteration counts, goal-blind BC, and the two extensions from the same weights (bc_rank at
N proposals, bc_cem at I refining iterations), per environment over the suite's checkpoints.

    python benchmarks/experiments/goal_aware.py [--envs tworoom pusht cube reacher] \
        [--seeds 11 22 33] [--episodes 50] [--eval-seeds 3] \
        [--out results/experiments/goal-aware.json] [--plot results/experiments/goal-aware.png]
        [--reuse results/suite/{env}-cpu-s{seed}.json]

Each variant of each checkpoint is one evaluation (the suite's starts: the checkpoint's
ENV-eval.h5, collector seed 777) with its latency measured on 5 episodes after a warm-up.
The JSON and the plot are rewritten after each evaluation and finished ones are skipped
when run again, so a killed run goes on where it stopped. CEM at its default iterations and
BC are what the suite's cell of that checkpoint already measured: they are taken from its
JSON (`--reuse`, "from" in the cell) when it measured exactly what this run would
(`saved_result`: the same weights, starts, episodes, eval seeds, plan, latency episodes and
CPU), and evaluated otherwise. Per environment the summary says whether bc_rank or bc_cem
reaches CEM's success rate (within CEM's std over training seeds) at a fifth of its
latency or less.
"""

from __future__ import annotations

import argparse
import io
import shlex
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: _timing
from _timing import write_result  # noqa: E402

from qantara import atomic  # noqa: E402


def variants(default_iterations: int) -> list[tuple[str, str, dict]]:
    """(label, paradigm, plan overrides) of the comparison; a CEM count equal to the default
    (10 on every env but Push-T) is the default's row, not evaluated twice."""
    out = [(f"cem i{i}", "cem", {"iterations": i}) for i in (1, 3, 10) if i != default_iterations]
    out.append((f"cem i{default_iterations} (default)", "cem", {}))
    out.append(("bc", "bc", {}))
    out += [(f"bc_rank n{n}", "bc_rank", {"proposals": n}) for n in (16, 64, 300)]
    out += [(f"bc_cem i{i}", "bc_cem", {"refine_iterations": i}) for i in (1, 3, 5)]
    return out


def summarise(cells: dict) -> dict:
    """Per environment and variant: the mean and std over checkpoints of the success rate,
    the mean latency; and the target's verdict."""
    out = {}
    for env, by_variant in cells.items():
        rows = {}
        for label, runs in by_variant.items():
            rates = [r["success_rate"] for r in runs.values()]
            lat = [r["latency_ms_per_step"] for r in runs.values() if r["latency_ms_per_step"]]
            rows[label] = {
                "paradigm": next(iter(runs.values()))["paradigm"],
                "success_rate": float(np.mean(rates)),
                "success_rate_std": float(np.std(rates)),
                "latency_ms_per_step": float(np.mean(lat)) if lat else None,
                "checkpoints": len(runs),
            }
        cem = next((r for k, r in rows.items() if k.endswith("(default)")), None)
        verdict = None
        if cem and cem["latency_ms_per_step"]:
            fast = [
                (k, r)
                for k, r in rows.items()
                if r["paradigm"] in ("bc_rank", "bc_cem")
                and r["latency_ms_per_step"]
                and r["latency_ms_per_step"] <= cem["latency_ms_per_step"] / 5
            ]
            reach = [
                k
                for k, r in fast
                if r["success_rate"] >= cem["success_rate"] - cem["success_rate_std"]
            ]
            verdict = {
                "cem_success_rate": cem["success_rate"],
                "cem_success_rate_std": cem["success_rate_std"],
                "cem_latency_ms_per_step": cem["latency_ms_per_step"],
                "at_a_fifth_of_cem_latency": [k for k, _ in fast],
                "reaching_cem_within_its_std": reach,
                "met": bool(reach),
            }
        out[env] = {"variants": rows, "target": verdict}
    return out


def record(paradigm: str, plan: dict, ckpt: str, p: dict) -> dict:
    """What the comparison keeps of one evaluation's paradigm entry."""
    keep = ("success_rate", "success_rate_per_seed", "success_rate_unsolved_start")
    keep += ("latency_ms_per_step", "predictor_precision")
    from qantara.provenance import cpu_model  # a reused cell was measured on this CPU too

    cell = {"paradigm": paradigm, "plan": plan, "checkpoint": ckpt, "cpu": cpu_model()}
    return {**cell, **{k: p[k] for k in keep}}


def earlier_runs(previous: dict) -> list[dict]:
    """The commands (with their provenance) that made a file's cells before this run, so that
    cells added env by env keep naming what made each of them."""
    runs = list(previous.get("earlier_runs", []))
    if "command" in previous:
        last = {"command": previous["command"], "provenance": previous.get("provenance")}
        if not runs or runs[-1] != last:
            runs.append(last)
    return runs


def plot(summary: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    envs = list(summary)
    fig, axes = plt.subplots(1, len(envs), figsize=(4.2 * len(envs), 3.6), squeeze=False)
    marks = {"cem": "o-", "bc": "s", "bc_rank": "^-", "bc_cem": "D-"}
    for ax, env in zip(axes[0], envs):
        rows = summary[env]["variants"]
        for paradigm, mark in marks.items():
            pts = sorted(
                (r["latency_ms_per_step"], r["success_rate"], r["success_rate_std"])
                for r in rows.values()
                if r["paradigm"] == paradigm and r["latency_ms_per_step"]
            )
            if pts:
                x, y, e = zip(*pts)
                ax.errorbar(x, y, yerr=e, fmt=mark, label=paradigm, capsize=2)
        ax.set_xscale("log")
        ax.set_xlabel("latency, ms per env step (batch 1)")
        ax.set_ylabel("success rate (%)")
        ax.set_title(env)
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=8)
    fig.tight_layout()
    buf = io.BytesIO()  # written whole, so a kill mid-run never leaves half a png
    fig.savefig(buf, format="png", dpi=120)
    plt.close(fig)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic.write_bytes(path, buf.getvalue())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--envs", nargs="+", default=["tworoom", "pusht", "cube", "reacher"])
    ap.add_argument("--seeds", nargs="+", type=int, default=[11, 22, 33])
    ap.add_argument("--checkpoint", default="checkpoints/{env}-cpu-s{seed}", help="pattern")
    ap.add_argument("--data", default="data/{env}-eval.h5", help="pattern")
    ap.add_argument("--episodes", type=int, default=50)
    ap.add_argument("--eval-seeds", type=int, default=3)
    ap.add_argument("--latency-episodes", type=int, default=5)
    ap.add_argument("--out", type=Path, default=Path("results/experiments/goal-aware.json"))
    ap.add_argument(
        "--reuse",
        default="results/suite/{env}-cpu-s{seed}.json",
        help="pattern of the evaluation whose default CEM and BC rates are reused ('' for none)",
    )
    ap.add_argument("--plot", type=Path, default=Path("results/experiments/goal-aware.png"))
    args = ap.parse_args()
    import json

    from qantara import checkpoint
    from qantara.eval.evaluate import evaluate, saved_result

    cells: dict = {}
    before: list[dict] = []
    if args.out.exists():  # a killed run's (or another env's) finished evaluations
        previous = json.loads(args.out.read_text())
        cells, before = previous.get("cells", {}), earlier_runs(previous)
    command = "python benchmarks/experiments/goal_aware.py " + shlex.join(sys.argv[1:])

    def document() -> dict:  # what the file holds after each evaluation
        return {
            "command": command,
            "earlier_runs": before,
            "cells": cells,
            "summary": summarise(cells),
        }

    for env in args.envs:
        for seed in args.seeds:
            ckpt = args.checkpoint.format(env=env, seed=seed)
            data = args.data.format(env=env, seed=seed)
            default = checkpoint.config_of(checkpoint.read_doc(ckpt))
            iterations = default.plan.iterations or 10
            for label, paradigm, plan in variants(iterations):
                runs = cells.setdefault(env, {}).setdefault(label, {})
                if str(seed) in runs:
                    continue
                seeds = tuple(range(args.eval_seeds))
                if args.reuse and not plan:  # the checkpoint's own plan: the suite measured it
                    src = args.reuse.format(env=env, seed=seed)
                    p, why = saved_result(
                        src, ckpt, data, paradigm, args.episodes, seeds, args.latency_episodes
                    )
                    if p is not None:
                        runs[str(seed)] = {**record(paradigm, plan, ckpt, p), "from": src}
                        continue
                    print(f"{label}: evaluating ({why})", file=sys.stderr)
                res = evaluate(
                    ckpt,
                    data,
                    [paradigm],
                    episodes=args.episodes,
                    seeds=seeds,
                    plan_overrides=plan,
                    latency_episodes=args.latency_episodes,
                )
                runs[str(seed)] = record(paradigm, plan, ckpt, res["paradigms"][paradigm])
                doc = document()
                write_result(args.out, doc)
                plot(doc["summary"], args.plot)  # a run cut off still leaves its figure
    doc = document()
    write_result(args.out, doc)
    plot(doc["summary"], args.plot)


if __name__ == "__main__":
    main()

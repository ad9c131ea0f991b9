"""Success rate against training steps and against dataset size.

    # SR at the kept checkpoints of one run (train with --train.keep_every N)
    python benchmarks/experiments/learning_curve.py steps --run runs/tworoom-cpu-s11 \
        --data data/tworoom-eval.h5 --episodes 50 --out results/experiments/curve-tworoom-steps.json
    # SR of runs trained on datasets of several sizes (same collector seed, same steps)
    python benchmarks/experiments/learning_curve.py data --env tworoom --sizes 250 500 1000 \
        --steps 5000 --data data/tworoom-eval.h5 --out results/experiments/curve-tworoom-data.json
    # a finished run stands in for its size (same steps and loss weights, checked), and
    # the collector's policy can be named (e.g. Reacher's expert+random `mixed`)
    python benchmarks/experiments/learning_curve.py data --env reacher --sizes 250 500 \
        --existing 1000=runs/reacher-cpu-s11 --data data/reacher-eval.h5 --paradigms cem \
        --out results/experiments/curve-reacher-data.json

The data mode trains the env's `cpu` recipe (`preset("cpu", env=...)`, as `qantara train`
picks from the data); any other argument is a config flag over it (`--objective.w_state 3`).

Evaluation starts come from the evaluation dataset (another collector seed), never from
the training data, and nothing here is tuned on them. A PNG is written beside the JSON.
"""

from __future__ import annotations

import argparse
import shlex
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: _timing
from _timing import write_result  # noqa: E402

from qantara.eval.evaluate import evaluate  # noqa: E402

PARADIGMS = ["cem", "bc", "video_inverse"]


# the start-kind rates an env's targets may be set on (Cube: unsolved starts; Push-T: goals
# that need the block moved), kept per paradigm where the evaluation reports them
KINDS = {"success_rate_unsolved_start": "unsolved", "success_rate_block_must_move": "must_move"}


def rates(ckpt, data, episodes: int, seeds: tuple[int, ...], paradigms) -> dict:
    t0 = time.perf_counter()
    res = evaluate(ckpt, data, paradigms, episodes=episodes, seeds=seeds, latency_episodes=0)
    out = {}
    for p in paradigms:
        r = res["paradigms"][p]
        out[p] = r["success_rate"]
        for key, tag in KINDS.items():  # with no start solved, "unsolved" is the headline
            if r.get(key) is not None and (tag != "unsolved" or r["started_solved"]):
                out[f"{p}_{tag}"] = r[key]
    first = res["paradigms"][paradigms[0]]
    counts = {k: first[k] for k in ("started_solved", "episodes_block_must_move") if k in first}
    return {**out, **counts, "eval_seconds": time.perf_counter() - t0, "checkpoint": str(ckpt)}


def _existing(spec: str, steps: int, objective: dict) -> tuple[int, Path]:
    """`N=RUN` -> (N, RUN), refusing a run trained for another number of steps or with other
    loss weights than the curve's own runs."""
    from qantara import checkpoint
    from qantara.errors import CheckpointError

    n, _, run = spec.partition("=")
    if not n.isdigit() or not run:
        raise SystemExit(f"--existing takes N=RUN, got {spec!r}")
    try:
        checkpoint.require_trained(run, steps, objective)
    except CheckpointError as e:
        raise SystemExit(str(e)) from None
    return int(n), Path(run)


def plot(points: list[dict], x: str, paradigms, out_png: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 3.4))
    for i, p in enumerate(paradigms):
        ax.plot([r[x] for r in points], [r[p] for r in points], "o-", color=f"C{i}", label=p)
        for tag, style in (("unsolved", "s--"), ("must_move", "^:")):
            if all(f"{p}_{tag}" in r for r in points):
                ys = [r[f"{p}_{tag}"] for r in points]
                ax.plot([r[x] for r in points], ys, style, color=f"C{i}", label=f"{p}, {tag}")
    ax.set_xlabel(x.replace("_", " "))
    ax.set_ylabel("success rate (%)")
    ax.set_ylim(-3, 103)
    ax.grid(alpha=0.3)
    ax.legend()
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(out_png, dpi=110)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("mode", choices=["steps", "data"])
    ap.add_argument("--run", help="steps: the run directory with kept checkpoints")
    ap.add_argument("--at", type=int, nargs="*", help="steps: only these kept steps (default all)")
    ap.add_argument("--env", help="data: the environment to collect and train on")
    ap.add_argument("--sizes", type=int, nargs="*", default=[250, 500, 1000])
    ap.add_argument("--steps", type=int, default=5000, help="data: training steps per run")
    ap.add_argument("--seed", type=int, default=11, help="data: training seed")
    ap.add_argument("--policy", help="data: the collector's policy (default: the env's)")
    ap.add_argument(
        "--existing",
        nargs="*",
        default=[],
        metavar="N=RUN",
        help="data: a finished run on N episodes of the same collector, used as that point",
    )
    ap.add_argument("--data", required=True, help="the evaluation dataset")
    ap.add_argument("--episodes", type=int, default=50)
    ap.add_argument("--eval-seeds", type=int, default=1)
    ap.add_argument("--paradigms", nargs="*", default=PARADIGMS)
    ap.add_argument("--workdir", default="runs/curves")
    ap.add_argument("--out", required=True)
    args, flags = ap.parse_known_args()
    if flags and args.mode != "data":
        ap.error(f"unrecognized arguments: {' '.join(flags)} (config flags are for data mode)")
    seeds = tuple(range(args.eval_seeds))
    points = []
    if args.mode == "steps":
        run = Path(args.run)
        kept = sorted(run.glob("step_*"))
        if args.at:
            kept = [c for c in kept if int(c.name[5:]) in args.at]
            if len(kept) != len(set(args.at)):
                raise SystemExit(f"{run}: kept steps are {[c.name for c in run.glob('step_*')]}")
        for ckpt in kept:
            points.append({"training_steps": int(ckpt.name[5:])})
            points[-1] |= rates(ckpt, args.data, args.episodes, seeds, args.paradigms)
            print(points[-1], flush=True)
        x, title = "training_steps", f"{run.name}: SR against training steps"
    else:
        from qantara.config import Config, preset
        from qantara.config.flags import parse_flags
        from qantara.data.collect import collect
        from qantara.train.loop import train

        recipe = parse_flags(preset("cpu", env=args.env), flags, "learning_curve.py data").to_json()
        work = Path(args.workdir)
        existing = dict(_existing(e, args.steps, recipe["objective"]) for e in args.existing)
        kw = {"policy": args.policy} if args.policy else {}
        tag = f"-{args.policy}" if args.policy else ""
        for n in sorted(set(args.sizes) | set(existing)):
            if n in existing:
                run, seconds = existing[n], None
            else:
                data = work / f"{args.env}{tag}-{n}.h5"
                if not data.exists():
                    collect(args.env, n, data, seed=1, workers=2, collector_kwargs=kw)
                cfg = Config.from_json(recipe)
                cfg.train.steps, cfg.train.seed = args.steps, args.seed
                run = work / f"{args.env}{tag}-{n}-s{args.seed}"
                t0 = time.perf_counter()
                train(data, cfg, run, resume=True)
                seconds = time.perf_counter() - t0
            points.append({"dataset_episodes": n, "run": str(run), "train_seconds": seconds})
            points[-1] |= rates(run, args.data, args.episodes, seeds, args.paradigms)
            print(points[-1], flush=True)
        x, title = "dataset_episodes", f"{args.env}: SR against dataset size ({args.steps} steps)"
    out = Path(args.out)
    write_result(
        out,
        {
            "command": "python benchmarks/experiments/learning_curve.py "
            + shlex.join(sys.argv[1:]),
            "mode": args.mode,
            "eval_data": args.data,
            "episodes_per_seed": args.episodes,
            "eval_seeds": list(seeds),
            "points": points,
        },
    )
    plot(points, x, args.paradigms, out.with_suffix(".png"), title)


if __name__ == "__main__":
    main()

"""A whole training run's wall time, this code against an earlier commit's, on one host.

    python benchmarks/speed/train_wall.py --baseline 52caa8e --data data/tworoom-cpu.h5 \
        [--after REV] [--after-args="--train.precision bf16"] [--steps 5000] [--chunk 500] \
        [--seed 11] [--out results/speed/tworoom-train-wall.json]
    python benchmarks/speed/train_wall.py --continue [--after REV]   # a stopped one, from --out

Both runs are `qantara train --preset cpu --steps STEPS --seed SEED --resume` of their
version (the earlier one from a temporary git worktree), trained in alternating chunks of
CHUNK steps, each chunk its own process that resumes from the last checkpoint (exact:
tests/test_kill_resume.py): this host's speed drifts by tens of percent over minutes,
and alternating makes the drift fall on both runs alike. The wall time of a run is the
sum of its chunks' training time (`seconds_this_process` of each chunk's summary, which
excludes start-up). Both loss curves go into one plot beside the JSON.

`--after REV` runs the later version from a worktree too (default: this checkout), so
the checkout can change while a run goes on. `--after-args` adds `qantara train` flags to
the later version's run only (a training option such as bf16 autocast, timed against the
earlier commit's default recipe). `--continue` goes on with a stopped run
from its JSON's chunks, in the same alternation, each version from the commit it ran.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import json
import os
import shlex
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: _timing


def worker(args) -> None:
    """One chunk of one version's run (this process has that version on its path)."""
    import functools

    import qantara
    import qantara.train.loop as loop
    from qantara.cli import main

    summary = Path(args.worker)
    train = loop.train

    def chunk(*a, **kw):
        out = train(*a, **kw, stop_after=args.chunk)
        summary.write_text(json.dumps({**out, "package": str(Path(qantara.__file__).parent)}))
        return out

    loop.train = functools.update_wrapper(chunk, train)
    argv = ["train", "--data", args.data, "--preset", "cpu", "--steps", str(args.steps)]
    argv += ["--seed", str(args.seed), "--out", args.run, "--resume"]
    argv += shlex.split(args.train_args or "")
    with open(os.devnull, "w") as devnull:  # the summary goes to the file, not stdout
        sys.stdout = devnull
        main(argv)


def run_chunk(src: Path, run: Path, args, tmp: Path, train_args: str = "") -> dict:
    out = tmp / "chunk.json"
    cmd = [sys.executable, __file__, "--worker", str(out), "--run", str(run), "--data", args.data]
    cmd += ["--steps", str(args.steps), "--chunk", str(args.chunk), "--seed", str(args.seed)]
    cmd += [f"--train-args={train_args}"]  # "=": a lone "--flag" value would read as an option
    env = {**os.environ, "PYTHONPATH": str(src)}
    subprocess.run(cmd, check=True, env=env, cwd=tmp)
    return json.loads(out.read_text())


def losses(run: Path) -> dict:
    rows = list(csv.DictReader((run / "metrics.csv").open()))
    return {k: [float(r[k]) for r in rows] for k in ("step", *TERMS)}


# the logged terms compared; `loss` is their weighted sum plus the decoder's term where the
# version trains the decoder (86e8a84's cpu preset did not), so totals differ between such
# versions while the world model's own terms can be compared
TERMS = ("loss", "loss_z", "loss_a", "sigreg")


def plot(curves: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(TERMS), figsize=(4.3 * len(TERMS), 3.6))
    for ax, key in zip(axes, TERMS):
        for name, c in curves.items():
            ax.plot(c["step"], c[key], label=name, lw=1)
        ax.set_yscale("log")
        ax.set_title(key)
        ax.set_xlabel("step")
    axes[0].legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--baseline", required=False, help="the earlier commit")
    ap.add_argument("--after", default=None, help="the later commit (default: this checkout)")
    ap.add_argument(
        "--continue", dest="resume", action="store_true", help="go on with --out's stopped run"
    )
    ap.add_argument(
        "--after-args", default="", help="qantara train flags for the later version's run only"
    )
    ap.add_argument("--data")
    ap.add_argument("--steps", type=int, default=5000)
    ap.add_argument("--chunk", type=int, default=500)
    ap.add_argument("--seed", type=int, default=11)
    ap.add_argument("--runs", default="runs/train-wall", help="where both runs are kept")
    ap.add_argument("--out", default="results/speed/tworoom-train-wall.json")
    ap.add_argument("--worker", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--run", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--train-args", default="", help=argparse.SUPPRESS)
    ap.add_argument(
        "--report-only", action="store_true", help="rewrite --out from its chunks and the runs"
    )
    args = ap.parse_args()
    if args.worker:
        return worker(args)
    old = json.loads(Path(args.out).read_text()) if args.report_only or args.resume else None
    if old:  # the stopped run's settings win; its chunk times so far are kept
        for key in ("baseline", "steps", "chunk", "seed", "data"):
            setattr(args, key, old[key])
        args.after_args = old.get("after_args", "")
        from _timing import rev_sha

        if old.get("after") and args.after and old["after"] != rev_sha(args.after):
            ap.error(f"{args.out} ran after = {old['after'][:7]}, not {args.after}")
        args.after = args.after or old.get("after")
    if args.report_only:  # e.g. after a stop: the chunk times so far, both runs' curves
        names = {"before": Path(args.runs) / f"before-{old['baseline'][:7]}"}
        names["after"] = Path(args.runs) / "after"
        chunks = args.steps // args.chunk
        return report(
            args, old["baseline"], names, old["chunk_seconds"], chunks, old["command"], old
        )
    if not args.baseline or not args.data:
        ap.error("--baseline and --data are required")
    if args.steps % args.chunk:  # a chunk ends on a checkpoint: training saves its last step
        ap.error("--chunk must divide --steps")
    runs = Path(args.runs).resolve()
    args.data = str(Path(args.data).resolve())
    from _timing import worktree  # here, not at the top: a worker runs an older package
    from tqdm import tqdm

    with contextlib.ExitStack() as stack:
        sha, tree = stack.enter_context(worktree(args.baseline))
        names = {"before": runs / f"before-{sha[:7]}", "after": runs / "after"}
        srcs = {"before": tree / "src", "after": ROOT / "src"}
        if args.after:
            args.after, after_tree = stack.enter_context(worktree(args.after))
            srcs["after"] = after_tree / "src"
        if old:
            seconds = {k: list(v) for k, v in old["chunk_seconds"].items()}
            if not all(p.exists() for p in names.values()):
                ap.error(f"--continue needs both runs in {runs}")
        else:
            seconds = {k: [] for k in names}
            if any(p.exists() for p in names.values()):
                ap.error(f"{runs} holds runs already: both runs start here from nothing")
        first = min(len(v) for v in seconds.values())
        chunks = args.steps // args.chunk
        for c in tqdm(range(first, chunks), desc="chunks", initial=first, total=chunks):
            order = ["before", "after"] if c % 2 == 0 else ["after", "before"]
            for k in order:
                if len(seconds[k]) > c:  # this version finished chunk c before the stop
                    continue
                extra = args.after_args if k == "after" else ""
                done = run_chunk(srcs[k], names[k], args, tree.parent, extra)
                if Path(done["package"]) != srcs[k] / "qantara":
                    raise RuntimeError(f"{k}: ran {done['package']}, not {srcs[k]}")
                # older versions report this process's time as `seconds`
                seconds[k].append(done.get("seconds_this_process", done["seconds"]))
            command = old["command"] if old else None
            report(args, sha, names, seconds, chunks, command, old)


def report(args, sha, names, seconds, chunks, command=None, old=None) -> None:
    """Write what the chunks so far show (a stopped run still leaves its numbers); `old`,
    a stopped run's JSON, keeps its first command and lists the ones that continued it."""
    from _timing import write_result

    n = min(len(v) for v in seconds.values())
    curves = {}
    for k, p in names.items():  # both up to the last step both have finished
        c = losses(p)
        keep = [i for i, s in enumerate(c["step"]) if s <= n * args.chunk]
        curves[k] = {key: [v[i] for i in keep] for key, v in c.items()}
    figure = Path(args.out).with_suffix(".png")
    plot({f"before ({sha[:7]})": curves["before"], "after": curves["after"]}, figure)
    doc = {
        "command": command or "python benchmarks/speed/train_wall.py " + shlex.join(sys.argv[1:]),
        "baseline": sha,
        "after": args.after,
        "after_args": args.after_args,
        "steps": args.steps,
        "steps_done": n * args.chunk,
        "complete": n == chunks,
        "chunk": args.chunk,
        "seed": args.seed,
        "data": args.data,
        "train_seconds": {k: sum(v[:n]) for k, v in seconds.items()},
        "chunk_seconds": seconds,
        "speedup": sum(seconds["before"][:n]) / sum(seconds["after"][:n]),
        "loss_mean_last_500_steps": {
            k: {key: sum(c[key][-50:]) / len(c[key][-50:]) for key in TERMS}
            for k, c in curves.items()
        },
        "figure": str(figure),
    }
    continued = list((old or {}).get("continued_by", []))
    if args.resume:
        continued.append("python benchmarks/speed/train_wall.py " + shlex.join(sys.argv[1:]))
    if continued:
        doc["continued_by"] = continued
    write_result(args.out, doc)


if __name__ == "__main__":
    main()

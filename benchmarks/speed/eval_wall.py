"""A suite cell's whole evaluation, two variants on one host, in alternating chunks.

    python benchmarks/speed/eval_wall.py --checkpoint checkpoints/pusht-cpu-s11 \
        --data data/pusht-eval.h5 --before-flags "--plan.precision fp32" \
        [--baseline REV] [--after REV] [--after-flags "..."] \
        [--out results/speed/eval-wall-pusht.json]

Each variant is `qantara eval` of one version (this checkout's code, or a commit's from a
temporary git worktree) with extra flags, run exactly as suite_run.sh evaluates a cell:
every paradigm, 50 episodes per eval seed, eval seeds 0..SEEDS-1, latency measured on the
first seed's 5 episodes. An eval seed's episodes depend on that seed alone
(`load_eval_data(starts_seed=seed)`, env resets seeded by it), so the cell is run one eval
seed per process, `--seed s --eval-seeds 1`, the two variants alternating which goes first
(this host's speed drifts by tens of percent over minutes): a variant's wall time is the
sum of its chunks' `wall_seconds_total` (load, every paradigm, latency). Success is
compared episode by episode on the same starts, per paradigm: the rates, and how many
episodes' outcomes differ.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import shlex
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: _timing
from _timing import write_result  # noqa: E402


def run_chunk(src: Path, flags: list[str], seed: int, args, out: Path) -> dict:
    """One eval seed of one variant, in its own process with that version on the path."""
    cmd = [sys.executable, "-m", "qantara.cli", "eval", "--checkpoint", args.checkpoint]
    cmd += ["--data", args.data, "--paradigm", "all", "--episodes", str(args.episodes)]
    cmd += ["--seed", str(seed), "--eval-seeds", "1", "--out", str(out)]
    cmd += ["--latency-episodes", str(args.latency_episodes if seed == 0 else 0), *flags]
    env = {**os.environ, "PYTHONPATH": str(src)}
    subprocess.run(cmd, check=True, env=env, cwd=ROOT)
    return json.loads(out.read_text())


def summarise(chunks: dict[str, list[dict]]) -> dict:
    """Wall times, per-paradigm rates and episode-by-episode agreement of both variants."""
    walls = {k: sum(c["wall_seconds_total"] for c in v) for k, v in chunks.items()}
    paradigms = list(chunks["before"][0]["paradigms"])
    rates, differ = {}, {}
    for name in paradigms:
        outcome = {}
        for k, v in chunks.items():
            eps = [e for c in v for e in c["paradigms"][name]["per_episode"]]
            solved = {(e["seed"], e["start_row"]): e["first_success_step"] is not None for e in eps}
            outcome[k] = solved
            rates[f"{name}_{k}"] = 100.0 * sum(outcome[k].values()) / len(outcome[k])
        if outcome["before"].keys() != outcome["after"].keys():
            raise RuntimeError(f"{name}: the two variants ran different episodes")
        differ[name] = sum(outcome["before"][e] != outcome["after"][e] for e in outcome["before"])
        rates[f"{name}_after_minus_before"] = rates[f"{name}_after"] - rates[f"{name}_before"]
    paradigm_walls = {
        f"{name}_{k}_s": sum(c["paradigms"][name]["wall_seconds"] for c in v)
        for name in paradigms
        for k, v in chunks.items()
    }
    precisions = {
        k: {name: v[0]["paradigms"][name]["predictor_precision"] for name in paradigms}
        for k, v in chunks.items()
    }
    return {
        "wall_seconds": walls,
        "after_over_before": walls["after"] / walls["before"],
        "paradigm_wall_seconds": paradigm_walls,
        "success_rate": rates,
        "episodes_whose_outcome_differs": differ,
        "episodes_per_paradigm": len(outcome["before"]),
        "predictor_precision": precisions,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--checkpoint", required=True)
    ap.add_argument("--data", required=True)
    here = "(default: this checkout)"
    ap.add_argument("--baseline", default=None, help=f"the before variant's commit {here}")
    ap.add_argument("--after", default=None, help=f"the after variant's commit {here}")
    ap.add_argument("--before-flags", default="", help="extra `qantara eval` flags, before")
    ap.add_argument("--after-flags", default="", help="extra `qantara eval` flags, after")
    ap.add_argument("--seeds", type=int, default=3, help="eval seeds 0..SEEDS-1, as the suite")
    ap.add_argument("--episodes", type=int, default=50)
    ap.add_argument("--latency-episodes", type=int, default=5)
    ap.add_argument("--out", default="results/speed/eval-wall-pusht.json")
    args = ap.parse_args()
    from _timing import worktree
    from tqdm import tqdm

    from qantara.provenance import provenance

    flags = {"before": shlex.split(args.before_flags), "after": shlex.split(args.after_flags)}
    with contextlib.ExitStack() as stack:
        srcs, commits = {}, {}
        for k, rev in (("before", args.baseline), ("after", args.after)):
            if rev is None:
                srcs[k], commits[k] = ROOT / "src", provenance()["git_commit"]
            else:
                sha, tree = stack.enter_context(worktree(rev))
                srcs[k], commits[k] = tree / "src", sha  # worktree yields the full sha
        tmp = Path(stack.enter_context(tempfile.TemporaryDirectory()))
        chunks: dict[str, list[dict]] = {"before": [], "after": []}
        for s in tqdm(range(args.seeds), desc="eval seeds"):
            for k in ("before", "after") if s % 2 == 0 else ("after", "before"):
                chunk = run_chunk(srcs[k], flags[k], s, args, tmp / f"{k}-s{s}.json")
                ran = chunk["provenance"].get("git_commit")  # the package's own checkout
                if ran != commits[k]:
                    raise RuntimeError(f"{k}: ran commit {ran}, not {commits[k]}")
                chunks[k].append(chunk)
    doc = {
        "command": "python benchmarks/speed/eval_wall.py " + shlex.join(sys.argv[1:]),
        "checkpoint": args.checkpoint,
        "data": args.data,
        "commits": commits,
        "flags": {k: shlex.join(v) for k, v in flags.items()},
        "eval_seeds": list(range(args.seeds)),
        "episodes_per_seed": args.episodes,
        "latency_episodes": args.latency_episodes,
        **summarise(chunks),
        "chunk_wall_seconds": {k: [c["wall_seconds_total"] for c in v] for k, v in chunks.items()},
        "note": "each chunk one eval seed of one variant, alternating; machine otherwise idle",
    }
    write_result(args.out, doc)


if __name__ == "__main__":
    main()

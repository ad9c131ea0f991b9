"""Run a sweep of recipes x environments x train seeds, one cell at a time, resumable.

A sweep file (benchmarks/experiments/ablations.yaml) names recipes (name -> config flags), the
cells (recipes x envs x seeds), the training steps and the evaluation size. Each cell
is one `benchmarks/suite/suite_run.sh ENV SEED STEPS` with VARIANT = the recipe and
TRAIN_ARGS = its flags: the suite's data, training (resumed after a kill), export and
evaluation, its result in RESULTS/suite/ENV-RECIPE-cpu-sSEED.json. A cell whose result
exists is skipped, so running the sweep again after a kill goes on where it stopped.

    python benchmarks/experiments/sweep.py benchmarks/experiments/ablations.yaml \
        [--dry-run] [--only RECIPE ...]
"""

from __future__ import annotations

import argparse
import os
import shlex
import subprocess
import sys
from pathlib import Path

from qantara.errors import ConfigError
from qantara.report.ablations import cells, load, result_path

ROOT = Path(__file__).resolve().parents[2]


def run_cell(doc: dict, recipe: str, env: str, seed: int) -> int:
    """One cell through suite_run.sh; its return code."""
    results = doc.get("results", "results/experiments/ablations")
    environ = {
        **os.environ,
        "VARIANT": recipe,
        "TRAIN_ARGS": shlex.join(doc["recipes"][recipe]),
        "RESULTS": results,
        # ablation weights are not shipped: they stay beside the runs
        "CHECKPOINTS": os.environ.get("CHECKPOINTS", "runs/ablations/checkpoints"),
        "EPISODES": str(doc.get("episodes", 50)),
        "SEEDS": str(doc.get("eval_seeds", 2)),
    }
    script = ROOT / "benchmarks" / "suite" / "suite_run.sh"
    cmd = ["bash", str(script), env, str(seed), str(doc.get("steps", 5000))]
    return subprocess.run(cmd, env=environ).returncode


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sweep", type=Path)
    ap.add_argument("--dry-run", action="store_true", help="list the cells and which are done")
    ap.add_argument("--only", nargs="+", help="these recipes only")
    args = ap.parse_args()
    try:
        doc = load(args.sweep)
    except ConfigError as e:
        sys.exit(str(e))
    todo = cells(doc, args.only)
    done = [c for c in todo if result_path(doc, *c).exists()]
    print(f"{len(todo)} cells, {len(done)} done", flush=True)
    for recipe, env, seed in todo:
        if result_path(doc, recipe, env, seed).exists():
            print(f"done     {env} {recipe} s{seed}", flush=True)
            continue
        print(f"{'todo' if args.dry_run else 'running'}  {env} {recipe} s{seed}", flush=True)
        if not args.dry_run:
            rc = run_cell(doc, recipe, env, seed)
            if rc != 0:
                sys.exit(f"sweep: {env} {recipe} s{seed} failed (exit {rc}); run again to resume")


if __name__ == "__main__":
    main()

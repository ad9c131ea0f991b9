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

import yaml

ROOT = Path(__file__).resolve().parents[2]


def load(path: Path) -> dict:
    """The sweep file, checked: every cell names known recipes; flags are strings."""
    doc = yaml.safe_load(Path(path).read_text())
    recipes = doc.get("recipes") or {}
    for name, flags in recipes.items():
        if not isinstance(flags, list) or not all(isinstance(f, str) for f in flags):
            raise SystemExit(f"{path}: recipe {name!r} must be a list of strings (flags)")
    for cell in doc.get("cells") or []:
        unknown = [r for r in cell["recipes"] if r not in recipes]
        if unknown:
            raise SystemExit(f"{path}: unknown recipe(s) {unknown}; known: {sorted(recipes)}")
    return doc


def cells(doc: dict, only: list[str] | None = None) -> list[tuple[str, str, int]]:
    """(recipe, env, seed) in the file's order, each once."""
    out: list[tuple[str, str, int]] = []
    for cell in doc.get("cells") or []:
        for recipe in cell["recipes"]:
            if only and recipe not in only:
                continue
            for env in cell["envs"]:
                for seed in cell["seeds"]:
                    if (recipe, env, int(seed)) not in out:
                        out.append((recipe, env, int(seed)))
    return out


def result_path(doc: dict, recipe: str, env: str, seed: int) -> Path:
    return (
        Path(doc.get("results", "results/experiments/ablations"))
        / "suite"
        / f"{env}-{recipe}-cpu-s{seed}.json"
    )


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
    doc = load(args.sweep)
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

"""Run a sweep of recipes x environments x train seeds, one cell at a time, resumable.

A sweep file (benchmarks/experiments/ablations.yaml) names recipes (name -> config flags), the
cells (recipes x envs x seeds), the training steps and the evaluation size. Each cell
is one `benchmarks/suite/suite_run.sh ENV SEED STEPS` with VARIANT = the recipe and
TRAIN_ARGS = its flags: the suite's data, training (resumed after a kill), export and
evaluation, its result in RESULTS/suite/ENV-RECIPE-cpu-sSEED.json. A cell whose result
exists is skipped, so running the sweep again after a kill goes on where it stopped.

Then the inference sweeps: `qantara eval` of the suite's own checkpoint
(SUITE_CHECKPOINTS/ENV-cpu-sSEED, default checkpoints/; its weights checked by sha256
against the suite cell SUITE/ENV-cpu-sSEED.json, default results/suite/) on the suite's
evaluation set (DATA/ENV-eval.h5) with one plan flag set, at the predictor precision the
suite cell's paradigm ran in, into
RESULTS/inference/ENV-SWEEPVALUE-cpu-sSEED.json. The value the suite cell planned with is
not run (its row is the suite cell's); a cell whose suite cell, checkpoint or data is not
there yet waits.

    python benchmarks/experiments/sweep.py benchmarks/experiments/ablations.yaml \
        [--dry-run] [--only RECIPE_OR_SWEEP ...]

To stop after the cell now running (a session's end near), create the file STOP_FILE
(default runs/sweep.stop): the sweep checks it before each cell, removes it and exits 0,
so no cell is cut off half-way.
"""

from __future__ import annotations

import argparse
import os
import shlex
import subprocess
import sys
from pathlib import Path

from qantara.errors import ConfigError
from qantara.report.ablations import (
    cells,
    checkpoint_is_suite_cells,
    inference_cells,
    inference_path,
    load,
    result_path,
    suite_value,
)

ROOT = Path(__file__).resolve().parents[2]


# a saved evaluation's `predictor_precision` -> the `plan.precision` value that runs it
PRECISION_FLAGS = {"float32": "fp32", "bfloat16": "bf16"}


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


def inference_cell(doc: dict, name: str, env: str, seed: int, value: str, dry: bool) -> str:
    """One inference cell: what happened to it (done, suite, waits: ..., ran, failed)."""
    import json

    out = inference_path(doc, name, env, seed, value)
    if out.exists():
        return "done"
    sweep = doc["inference"][name]
    suite = Path(os.environ.get("SUITE", "results/suite")) / f"{env}-cpu-s{seed}.json"
    if not suite.exists():
        return f"waits: no suite cell {suite}"
    cell = json.loads(suite.read_text())
    if suite_value(cell, sweep["flag"]) == value:
        return "suite"  # the suite cell's own row
    ckpt = Path(os.environ.get("SUITE_CHECKPOINTS", "checkpoints")) / f"{env}-cpu-s{seed}"
    if not checkpoint_is_suite_cells(cell, suite, ckpt):
        return f"waits: {ckpt} does not hold the weights {suite.name} measured"
    data = Path(os.environ.get("DATA", "data")) / f"{env}-eval.h5"
    if not data.exists():
        return f"waits: no evaluation set {data} (suite_run.sh collects it)"
    if dry:
        return "todo"
    out.parent.mkdir(parents=True, exist_ok=True)
    q = shlex.split(os.environ.get("QANTARA", str(ROOT / ".venv" / "bin" / "qantara")))
    cmd = [*q, "eval", "--checkpoint", str(ckpt), "--data", str(data)]
    cmd += ["--paradigm", sweep["paradigm"], "--episodes", str(doc.get("episodes", 50))]
    cmd += ["--seed", "0", "--eval-seeds", str(doc.get("eval_seeds", 2))]
    cmd += ["--latency-episodes", "0", f"--{sweep['flag']}", value, "--out", str(out)]
    # at the precision the suite cell's paradigm ran in, so that the row compares with the
    # cell's own value whatever `auto` picks on this host (bf16 CEM on AMX CPUs)
    ran = cell["paradigms"].get(sweep["paradigm"], {}).get("predictor_precision")
    if ran in PRECISION_FLAGS:
        cmd += ["--plan.precision", PRECISION_FLAGS[ran]]
    return "ran" if subprocess.run(cmd).returncode == 0 else "failed"


def stop_requested() -> bool:
    """Whether STOP_FILE exists; it is removed, so the next run goes on."""
    stop = Path(os.environ.get("STOP_FILE", "runs/sweep.stop"))
    if not stop.exists():
        return False
    stop.unlink()
    print(f"stop: {stop} was present (removed it)", flush=True)
    return True


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sweep", type=Path)
    ap.add_argument("--dry-run", action="store_true", help="list the cells and which are done")
    ap.add_argument("--only", nargs="+", help="these recipes or inference sweeps only")
    # the file's sizes, replaced (benchmarks/reproduce.sh's toy run)
    ap.add_argument("--results", help="the folder of the cells' results")
    ap.add_argument("--steps", type=int, help="training steps per cell")
    ap.add_argument("--episodes", type=int, help="evaluation episodes per eval seed")
    ap.add_argument("--eval-seeds", type=int, help="eval seeds per cell")
    args = ap.parse_args()
    try:
        doc = load(args.sweep)
    except ConfigError as e:
        sys.exit(str(e))
    for key in ("results", "steps", "episodes", "eval_seeds"):
        if getattr(args, key) is not None:
            doc[key] = getattr(args, key)
    todo = cells(doc, args.only)
    done = [c for c in todo if result_path(doc, *c).exists()]
    print(f"{len(todo)} cells, {len(done)} done", flush=True)
    inference = inference_cells(doc, args.only)
    for recipe, env, seed in todo:
        if result_path(doc, recipe, env, seed).exists():
            print(f"done     {env} {recipe} s{seed}", flush=True)
            continue
        if not args.dry_run and stop_requested():
            return
        print(f"{'todo' if args.dry_run else 'running'}  {env} {recipe} s{seed}", flush=True)
        if not args.dry_run:
            rc = run_cell(doc, recipe, env, seed)
            if rc != 0:
                sys.exit(f"sweep: {env} {recipe} s{seed} failed (exit {rc}); run again to resume")
    print(f"{len(inference)} inference cells", flush=True)
    for name, env, seed, value in inference:
        if not args.dry_run and not inference_path(doc, name, env, seed, value).exists():
            if stop_requested():
                return
        what, _, why = inference_cell(doc, name, env, seed, value, args.dry_run).partition(": ")
        print(f"{what:8} {env} {name}{value} s{seed}" + (f" ({why})" if why else ""), flush=True)
        if what == "failed":
            sys.exit(f"sweep: {env} {name}{value} s{seed} failed; run again to resume")


if __name__ == "__main__":
    main()

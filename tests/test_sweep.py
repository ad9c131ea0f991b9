"""The sweep runner: recipes x envs x seeds, each cell through suite_run.sh, resumable."""

import json
import subprocess
import sys

import yaml

from qantara.report import ablations

from .test_suite_table import ROOT, _fake_qantara

SWEEP = ROOT / "benchmarks" / "experiments" / "sweep.py"


def _sweep_file(tmp_path, results):
    doc = {
        "steps": 20,
        "episodes": 3,
        "eval_seeds": 1,
        "results": str(results),
        "recipes": {
            "fwd-policy": ["--objective.modes", "forward", "policy", "--objective.replicas", "5"],
            "uniform5": ["--objective.modes", "uniform", "--objective.replicas", "5"],
        },
        "cells": [{"recipes": ["fwd-policy", "uniform5"], "envs": ["pusht"], "seeds": [11, 22]}],
    }
    path = tmp_path / "sweep.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


def test_each_cell_trains_its_recipe_and_a_second_run_skips_what_is_done(tmp_path):
    log, env = _fake_qantara(tmp_path)
    env["CHECKPOINTS"] = str(tmp_path / "ckpt")
    results = tmp_path / "results" / "ablations"
    sweep = _sweep_file(tmp_path, results)
    cmd = [sys.executable, str(SWEEP), str(sweep)]
    out = subprocess.run(cmd, env=env, check=True, capture_output=True, text=True).stdout
    assert "4 cells, 0 done" in out
    trains = [c for c in log.read_text().splitlines() if c.startswith("train")]
    assert len(trains) == 4 and all("--steps 20" in c for c in trains)
    fp = [c for c in trains if "--objective.modes forward policy --objective.replicas 5" in c]
    assert len(fp) == 2 and all("pusht-fwd-policy-cpu-s" in c for c in fp)
    evals = [c for c in log.read_text().splitlines() if c.startswith("eval")]
    assert all("--episodes 3" in c and "--eval-seeds 1" in c for c in evals)
    for recipe in ("fwd-policy", "uniform5"):
        for seed in (11, 22):
            assert (results / "suite" / f"pusht-{recipe}-cpu-s{seed}.json").exists()
    # killed after the first cell: only that result is kept; the sweep resumes with the rest
    (results / "suite" / "pusht-uniform5-cpu-s22.json").unlink()
    log.write_text("")
    out = subprocess.run(cmd, env=env, check=True, capture_output=True, text=True).stdout
    assert "4 cells, 3 done" in out
    trains = [c for c in log.read_text().splitlines() if c.startswith("train")]
    assert len(trains) == 1 and "pusht-uniform5-cpu-s22" in trains[0]


def test_an_unknown_recipe_in_a_cell_is_refused_by_name(tmp_path):
    sweep = _sweep_file(tmp_path, tmp_path / "r")
    doc = yaml.safe_load(sweep.read_text())
    doc["cells"][0]["recipes"].append("drop-everything")
    sweep.write_text(yaml.safe_dump(doc))
    r = subprocess.run(
        [sys.executable, str(SWEEP), str(sweep), "--dry-run"], capture_output=True, text=True
    )
    assert r.returncode != 0 and "drop-everything" in r.stderr


def test_the_shipped_sweep_file_names_the_issues_cells():
    doc = ablations.load(ROOT / "benchmarks" / "experiments" / "ablations.yaml")
    todo = ablations.cells(doc)
    assert len(todo) == 8 * 3 + 2 * 2 * 3  # Push-T: 8 recipes; Cube and Reacher: 2
    assert all("--objective.replicas" in doc["recipes"][r] for r, _, _ in todo)


def test_the_ablation_table_puts_each_recipe_beside_the_papers_row(tmp_path):
    results = tmp_path / "abl"
    (results / "suite").mkdir(parents=True)
    suite = tmp_path / "suite"
    suite.mkdir()
    for seed, rate in ((11, 10.0), (22, 50.0)):
        cell = {"paradigms": {"cem": {"success_rate": rate}, "bc": {"success_rate": 5.0}}}
        (results / "suite" / f"pusht-drop-policy-cpu-s{seed}.json").write_text(json.dumps(cell))
        ref = {"paradigms": {"cem": {"success_rate": 80.0}}}
        (suite / f"pusht-cpu-s{seed}.json").write_text(json.dumps(ref))
    (suite / "pusht-lewm-cpu-s11.json").write_text(json.dumps({"paradigms": {"cem": {}}}))
    doc = {"results": str(results), "recipes": {"drop-policy": []}}
    rows = ablations.table(doc, suite)
    assert rows["reference"][0] == {"mean": 80.0, "std": 0.0, "seeds": 2}  # LeWM's cell left out
    assert rows["drop-policy"][0] == {"mean": 30.0, "std": 20.0, "seeds": 2}
    assert rows["drop-policy"][1] is None  # Cube not run
    md = ablations.markdown(rows)
    assert "30.0 +- 20.0+ (2) / paper 27.2 +- 32.5" in md  # a collapse mark, as the paper's

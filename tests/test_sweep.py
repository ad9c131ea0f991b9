"""The sweep runner: recipes x envs x seeds, each cell through suite_run.sh, resumable."""

import json
import subprocess
import sys

import pytest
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


def test_a_stop_file_ends_the_sweep_before_its_next_cell(tmp_path):
    log, env = _fake_qantara(tmp_path)
    env["CHECKPOINTS"] = str(tmp_path / "ckpt")
    env["STOP_FILE"] = str(tmp_path / "stop")
    results = tmp_path / "results" / "ablations"
    cmd = [sys.executable, str(SWEEP), str(_sweep_file(tmp_path, results))]
    (tmp_path / "stop").touch()
    out = subprocess.run(cmd, env=env, check=True, capture_output=True, text=True).stdout
    assert "stop:" in out and not log.exists() and not (tmp_path / "stop").exists()
    out = subprocess.run(cmd, env=env, check=True, capture_output=True, text=True).stdout
    assert "stop:" not in out and len(log.read_text().splitlines()) > 0  # removed: it goes on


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
    # Push-T: 8 mode-set recipes and 4 appendix ones; Cube and Reacher: 2
    assert len(todo) == 8 * 3 + 4 * 3 + 2 * 2 * 3
    for recipe, _, _ in todo:  # compute per step at 5 replicas: set, or the five modes' own
        flags = doc["recipes"][recipe]
        assert ("--objective.replicas" in flags) == ("--objective.modes" in flags)
    appendix = {r for r, _, _ in todo if r in ablations.PAPER_APPENDIX}
    assert appendix == {"residual-off", "gamma0", "gamma2", "dropout0.1"}
    sweeps = ablations.inference_cells(doc)
    assert len(sweeps) == 3 * 4 * 3 * 4  # CEM, BC, video-inverse K x 4 envs x 3 seeds x 4 K
    assert {doc["inference"][n]["flag"] for n, *_ in sweeps} == {
        "plan.state_steps",
        "plan.action_steps",
    }


def _suite_cell(suite, ckpts, env, seed, weights: bytes, rates, plan=None):
    import hashlib

    (ckpts / f"{env}-cpu-s{seed}").mkdir(parents=True)
    (ckpts / f"{env}-cpu-s{seed}" / "model.safetensors").write_bytes(weights)
    (ckpts / f"{env}-cpu-s{seed}" / "config.json").write_text("{}")
    cell = {
        "plan": plan or {"state_steps": 2, "action_steps": 2},
        "checkpoint_sha256": hashlib.sha256(weights).hexdigest(),
        "paradigms": {
            "cem": {
                "success_rate": float(sum(rates) / 3),
                "success_rate_per_seed": rates,
                "predictor_precision": "float32",
            }
        },
    }
    (suite / f"{env}-cpu-s{seed}.json").write_text(json.dumps(cell))


def test_inference_sweeps_evaluate_the_suite_checkpoint_at_every_other_value(tmp_path):
    log, env = _fake_qantara(tmp_path)
    suite, ckpts = tmp_path / "suite", tmp_path / "ckpt"
    suite.mkdir()
    env.update(SUITE=str(suite), SUITE_CHECKPOINTS=str(ckpts))
    _suite_cell(suite, ckpts, "pusht", 11, b"weights", [40.0, 60.0, 80.0])
    # seed 22's shipped checkpoint is a former cell's, not the weights its suite cell measured
    _suite_cell(suite, ckpts, "pusht", 22, b"former", [20.0, 40.0, 0.0])
    (ckpts / "pusht-cpu-s22" / "model.safetensors").write_bytes(b"other")
    (tmp_path / "data").mkdir()
    (tmp_path / "data" / "pusht-eval.h5").write_bytes(b"")
    results = tmp_path / "abl"
    doc = {
        "episodes": 3,
        "eval_seeds": 2,
        "results": str(results),
        "recipes": {},
        "inference": {
            "cem-K": {
                "flag": "plan.state_steps",
                "values": [1, 2, 4],
                "paradigm": "cem",
                "envs": ["pusht"],
                "seeds": [11, 22, 33],
            }
        },
    }
    sweep = tmp_path / "sweep.yaml"
    sweep.write_text(yaml.safe_dump(doc))
    cmd = [sys.executable, str(SWEEP), str(sweep)]
    out = subprocess.run(cmd, env=env, check=True, capture_output=True, text=True).stdout
    evals = [c for c in log.read_text().splitlines() if c.startswith("eval")]
    assert len(evals) == 2  # K 1 and 4 of seed 11; K 2 is the suite cell's own
    assert all("pusht-cpu-s11 " in c and "--paradigm cem" in c for c in evals)
    assert all("--eval-seeds 2" in c and "--latency-episodes 0" in c for c in evals)
    assert {c.split("--plan.state_steps ")[1].split()[0] for c in evals} == {"1", "4"}
    assert all("--plan.precision fp32" in c for c in evals)  # the suite cell's own precision
    assert "suite    pusht cem-K2 s11" in out
    assert "does not hold the weights" in out and "no suite cell" in out  # s22, s33 wait
    again = subprocess.run(cmd, env=env, check=True, capture_output=True, text=True).stdout
    assert len([c for c in log.read_text().splitlines() if c.startswith("eval")]) == 2
    assert "done     pusht cem-K1 s11" in again
    # the table: K 2 from the suite cells' first two eval seeds (seed 22's too: it measured
    # its own weights), K 4 from its own file
    path = ablations.inference_path(doc, "cem-K", "pusht", 11, "4")
    path.write_text(json.dumps({"paradigms": {"cem": {"success_rate": 30.0}}}))
    rows = ablations.inference_table(doc, suite)["cem-K"]
    assert rows["2"]["pusht"] == {"mean": 40.0, "std": 10.0, "seeds": 2, "suite": True}
    assert rows["4"]["pusht"]["mean"] == 30.0 and not rows["4"]["pusht"]["suite"]
    assert rows["1"]["pusht"] is None  # the fake eval's empty file is not a result
    md = ablations.appendix_markdown({}, {"cem-K": rows})
    assert "40.0 +- 10.0 (2)* / paper 88.0 +- 0.9" in md and "| 1 | not run" in md


def test_the_ablation_table_puts_each_recipe_beside_the_papers_row(tmp_path):
    results = tmp_path / "abl"
    (results / "suite").mkdir(parents=True)
    suite = tmp_path / "suite"
    suite.mkdir()
    for seed, rate in ((11, 10.0), (22, 50.0)):
        cell = {"paradigms": {"cem": {"success_rate": rate}, "bc": {"success_rate": 5.0}}}
        (results / "suite" / f"pusht-drop-policy-cpu-s{seed}.json").write_text(json.dumps(cell))
        # a suite cell ran 3 eval seeds; the reference keeps the 2 the ablation cells ran
        per_seed = [80.0, 80.0 + seed, 20.0]
        ref = {"paradigms": {"cem": {"success_rate": 60.0, "success_rate_per_seed": per_seed}}}
        (suite / f"pusht-cpu-s{seed}.json").write_text(json.dumps(ref))
    (suite / "pusht-lewm-cpu-s11.json").write_text(json.dumps({"paradigms": {"cem": {}}}))
    doc = {"results": str(results), "recipes": {"drop-policy": []}, "eval_seeds": 2}
    rows = ablations.table(doc, suite)
    # (80 + 91) / 2 and (80 + 102) / 2, over seeds 11 and 22 only: LeWM's cell left out
    assert rows["reference"][0] == {"mean": 88.25, "std": 2.75, "seeds": 2}
    assert rows["drop-policy"][0] == {"mean": 30.0, "std": 20.0, "seeds": 2}
    assert rows["drop-policy"][1] is None  # Cube not run
    md = ablations.markdown(rows)
    assert "30.0 +- 20.0+ (2) / paper 27.2 +- 32.5" in md  # a collapse mark, as the paper's
    # the appendix recipes leave Table 3 for their own Push-T table beside the paper's
    doc["recipes"]["gamma0"] = []
    gamma0 = {"paradigms": {"cem": {"success_rate": 10.0}, "bc": {"success_rate": 5.0}}}
    (results / "suite" / "pusht-gamma0-cpu-s11.json").write_text(json.dumps(gamma0))
    assert "gamma0" not in ablations.table(doc, suite)
    extra = ablations.appendix(doc, suite)
    assert list(extra) == ["reference", "gamma0"] and extra["gamma0"][0]["mean"] == 10.0
    md = ablations.appendix_markdown(extra, {})
    assert "| gamma0 | 10.0 +- 0.0 (1) | 5.0 +- 0.0 (1) | not run | 31.5 +- 43.4 |" in md
    assert md.endswith("|\n\n")  # the next section starts after a blank line, not in the table


def test_the_ablation_table_names_an_env_whose_cells_saw_different_data(tmp_path):
    """eval_data: the reference, trained and inference cells of an env must share the
    evaluation data's digest; training summaries (their training data) are not cells."""
    results, suite = tmp_path / "abl", tmp_path / "suite"
    for d in (results / "suite", results / "inference", suite):
        d.mkdir(parents=True)

    def put(path, digest):
        path.write_text(json.dumps({"paradigms": {}, "data_sha256": digest}))

    put(suite / "pusht-cpu-s11.json", "aa")
    put(suite / "pusht-lewm-cpu-s11.json", "zz")  # a baseline: not Table 3's reference
    put(results / "suite" / "pusht-drop-policy-cpu-s11.json", "aa")
    put(results / "suite" / "pusht-drop-policy-cpu-s11-train.json", "train-data")
    put(results / "inference" / "reacher-cem-K4-cpu-s11.json", "rr")
    doc = {"results": str(results), "recipes": {}, "inference": {}}
    assert ablations.eval_data(doc, suite) == {}
    put(results / "inference" / "pusht-cem-K4-cpu-s22.json", "bb")
    assert ablations.eval_data(doc, suite) == {
        "pusht": {
            "aa": [
                str(suite / "pusht-cpu-s11.json"),
                str(results / "suite" / "pusht-drop-policy-cpu-s11.json"),
            ],
            "bb": [str(results / "inference" / "pusht-cem-K4-cpu-s22.json")],
        }
    }


def test_final_state_losses_are_the_last_window_and_marked_at_ten_times_the_reference(tmp_path):
    results, suite = tmp_path / "abl", tmp_path / "suite"
    (results / "suite").mkdir(parents=True)
    suite.mkdir()

    def metrics(path, early, late):  # 1000 steps logged every 10; the last 500 at `late`
        rows = ["step,loss,loss_z"] + [
            f"{s},1.0,{early if s <= 500 else late}" for s in range(10, 1001, 10)
        ]
        path.write_text("\n".join(rows) + "\n")

    metrics(suite / "pusht-cpu-s11-metrics.csv", 0.5, 0.02)
    metrics(suite / "pusht-cpu-s22-metrics.csv", 0.5, 0.04)
    metrics(results / "suite" / "pusht-drop-policy-cpu-s11-metrics.csv", 0.5, 0.03)
    metrics(results / "suite" / "pusht-drop-policy-cpu-s22-metrics.csv", 0.5, 0.6)
    doc = {
        "results": str(results),
        "recipes": {"drop-policy": []},
        "cells": [{"recipes": ["drop-policy"], "envs": ["pusht", "cube"], "seeds": [11, 22]}],
    }
    losses = ablations.state_losses(doc, suite)
    assert list(losses) == ["pusht"]  # Cube: no run of either kind
    ref, drop = losses["pusht"]["reference"], losses["pusht"]["drop-policy"]
    assert ref["seeds"] == pytest.approx({"11": 0.02, "22": 0.04})
    assert drop["ratio"] == pytest.approx({"11": 1.0, "22": 20.0})
    md = ablations.state_loss_markdown(losses)
    assert "| pusht | drop-policy | s11 0.0300 (1.00x), s22 0.6000 (20.00x!) |" in md

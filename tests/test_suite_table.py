"""The suite table (qantara.report.tables, which benchmarks/suite/suite_table.py writes): cells
over training seeds, baselines beside, wall times; and the suite scripts that make its cells."""

import json
import os
import subprocess
from pathlib import Path

import pytest

from qantara.report import tables

ROOT = Path(__file__).parents[1]
SUITE = ROOT / "benchmarks" / "suite"


def _cell(rate, wall):
    return {
        "wall_seconds_total": wall,
        "paradigms": {
            p: {
                "success_rate": rate,
                "success_rate_unsolved_start": rate,
                "started_solved": 1,
                "episodes": 150,
                "latency_ms_per_step": 2.0,
            }
            for p in ("cem", "bc", "video_inverse", "gcbc")
        },
    }


def test_seeds_are_averaged_baselines_kept_apart_and_experiments_left_out(tmp_path):
    t = tables
    suite = tmp_path / "suite"
    suite.mkdir()
    for seed, rate, wall in ((11, 40.0, 600.0), (22, 60.0, 660.0)):
        cell = {**_cell(rate, wall), "provenance": {"cpu": f"CPU {seed}"}}
        (suite / f"pusht-cpu-s{seed}.json").write_text(json.dumps(cell))
        (suite / f"pusht-cpu-s{seed}-train.json").write_text(json.dumps({"seconds": 1800.0 + seed}))
    (suite / "pusht-lewm-cpu-s11.json").write_text(json.dumps(_cell(90.0, 60.0)))
    (suite / "pusht-mixed-cpu-s11.json").write_text(json.dumps(_cell(99.0, 1.0)))  # experiment
    envs = t.collect(suite)
    row = envs["pusht"]
    assert row["train_seeds"] == [11, 22]
    cem = row["paradigms"]["cem"]
    assert cem["success_rate"] == pytest.approx(50.0) and cem["success_rate_std"] == pytest.approx(
        10.0
    )
    assert cem["per_seed"] == [40.0, 60.0] and cem["started_solved"] == 2
    assert row["train_wall_seconds"] == [1811.0, 1822.0] and row["eval_wall_seconds"] == [
        600.0,
        660.0,
    ]
    lewm = row["baselines"]["lewm"]
    assert lewm["cem"]["success_rate"] == 90.0 and lewm["train_wall_seconds"] == [None]
    md = t.markdown(envs)
    assert "| pusht | 50.0 +- 10.0 (2 seeds) | 90.0 (1 seed) |" in md
    # each wall time names the host that made it (hosts differ between sessions)
    assert "| pusht | qantara | 11, 22 | 30.2 / 30.4 | 10.0 / 11.0 | CPU 11 / CPU 22 |" in md
    assert "| pusht | lewm | 11 | - | 1.0 | unrecorded |" in md
    assert "99.0" not in md and "| cube | not run | not run |" in md


def test_a_row_whose_runs_were_evaluated_on_different_data_is_marked(tmp_path):
    """Runs record their evaluation data's content digest; a row mixing two digests (data
    collected again and changed) says so, one digest or none recorded (older files) does not."""
    suite = tmp_path / "suite"
    suite.mkdir()
    for name, digest in (
        ("pusht-cpu-s11", "aa"),
        ("pusht-lewm-cpu-s11", "aa"),
        ("cube-cpu-s11", None),
    ):
        (suite / f"{name}.json").write_text(json.dumps({**_cell(10.0, 1.0), "data_sha256": digest}))
    envs = tables.collect(suite)
    assert "eval_data_sha256" not in envs["pusht"] and "eval_data_sha256" not in envs["cube"]
    assert "Not comparable" not in tables.markdown(envs)
    (suite / "pusht-gcbc-cpu-s22.json").write_text(
        json.dumps({**_cell(5.0, 1.0), "data_sha256": "bb"})
    )
    envs = tables.collect(suite)
    assert envs["pusht"]["eval_data_sha256"] == {
        "aa": [str(suite / "pusht-cpu-s11.json"), str(suite / "pusht-lewm-cpu-s11.json")],
        "bb": [str(suite / "pusht-gcbc-cpu-s22.json")],
    }
    assert "**Not comparable**: the runs of pusht were evaluated" in tables.markdown(envs)


def test_a_host_is_named_with_its_bf16_units_where_its_flags_are_recorded():
    def host(**prov):
        return tables._host({"provenance": prov})

    assert host(cpu="AMD EPYC") == "AMD EPYC"  # cells made before flags were recorded
    assert host(cpu="AMD EPYC", cpu_flags=["avx2", "avx512_bf16"]) == "AMD EPYC (avx512_bf16)"
    assert host(cpu="Xeon", cpu_flags=["avx512_bf16", "amx_bf16"]) == "Xeon (amx)"
    assert host(cpu="AMD EPYC", cpu_flags=["avx2", "fma"]) == "AMD EPYC (no bf16)"
    assert tables._host({}) == "unrecorded"


def test_readme_copy_is_replaced_between_its_markers_only():
    t = tables
    text = f"intro\n{t.README_BEGIN}\nold table\n{t.README_END}\nafter\n"
    out = t.splice(text, "| new |\n")
    assert out == f"intro\n{t.README_BEGIN}\n| new |\n{t.README_END}\nafter\n"
    assert t.splice(out, "| new |\n") == out  # running it again changes nothing
    with pytest.raises(SystemExit, match="needs exactly one"):
        t.splice("no markers here", "| new |\n")


def test_queue_runs_unfinished_cells_in_order_and_skips_finished_ones(tmp_path):
    (tmp_path / "suite").mkdir()
    (tmp_path / "suite" / "tworoom-cpu-s11.json").write_text("{}")
    (tmp_path / "suite" / "cube-lewm-cpu-s11.json").write_text("{}")
    log, record = tmp_path / "ran.txt", tmp_path / "record.sh"
    record.write_text(f'echo "$*" >> {log}\n')
    env = {**os.environ, "RESULTS": str(tmp_path), "RUN_CELL": f"bash {record}"}
    cells = ["tworoom:11", "tworoom:22", "cube:11:lewm", "cube:11:gcbc", "reacher:33"]
    subprocess.run(
        ["bash", str(ROOT / "benchmarks" / "suite" / "suite_queue.sh"), *cells], env=env, check=True
    )
    assert log.read_text().splitlines() == [
        "tworoom 22 5000 qantara",
        "cube 11 5000 gcbc",
        "reacher 33 5000 qantara",
    ]


def test_queue_skips_a_variants_cells_by_the_variants_own_names(tmp_path):
    """With VARIANT set the suite's own cell is not the variant's: the queue asks
    suite_run.sh for each cell's name rather than making it a second time."""
    (tmp_path / "suite").mkdir()
    (tmp_path / "suite" / "pusht-cpu-s11.json").write_text("{}")  # the suite's, not the variant's
    (tmp_path / "suite" / "pusht-drop-policy-cpu-s22.json").write_text("{}")
    log, record = tmp_path / "ran.txt", tmp_path / "record.sh"
    record.write_text(f'echo "$*" >> {log}\n')
    env = {
        **os.environ,
        "RESULTS": str(tmp_path),
        "RUN_CELL": f"bash {record}",
        "VARIANT": "drop-policy",
        "TRAIN_ARGS": "--objective.modes forward inverse video joint",
    }
    subprocess.run(
        ["bash", str(SUITE / "suite_queue.sh"), "pusht:11", "pusht:22"], env=env, check=True
    )
    assert log.read_text().splitlines() == ["pusht 11 5000 qantara"]


def test_queue_stops_before_the_next_cell_when_the_stop_file_appears(tmp_path):
    (tmp_path / "suite").mkdir()
    log, record, stop = tmp_path / "ran.txt", tmp_path / "record.sh", tmp_path / "stop"
    record.write_text(f'echo "$*" >> {log}\ntouch {stop}\n')  # asked to stop during cell 1
    env = {
        **os.environ,
        "RESULTS": str(tmp_path),
        "RUN_CELL": f"bash {record}",
        "STOP_FILE": str(stop),
    }
    subprocess.run(
        ["bash", str(SUITE / "suite_queue.sh"), "tworoom:22", "cube:11:lewm"],
        env=env,
        check=True,
    )
    assert log.read_text().splitlines() == ["tworoom 22 5000 qantara"]
    assert not stop.exists()  # removed, so the next queue runs


def _fake_qantara(tmp_path):
    """A `qantara` that records its arguments and makes the files the script reads, and
    the environment that points a script at it and at folders under tmp_path."""
    log, fake = tmp_path / "calls.txt", tmp_path / "qantara"
    fake.write_text(
        "#!/usr/bin/env bash\n"
        f'echo "$*" >> {log}\n'
        'cmd=$1; shift; out=""; prev=""\n'
        'for a in "$@"; do [ "$prev" = --out ] && out=$a; prev=$a; done\n'
        "case $cmd in\n"
        '  collect|eval) touch "$out" ;;\n'
        '  train) mkdir -p "$out"; echo step > "$out/metrics.csv"; echo "{}" ;;\n'
        "esac\n"
    )
    fake.chmod(0o755)
    env = {
        **os.environ,
        "QANTARA": str(fake),
        "DATA": str(tmp_path / "data"),
        "RESULTS": str(tmp_path / "results"),
        "RUNS": str(tmp_path / "runs"),
        # the checkout under test may have uncommitted changes; the refusal is tested below
        "ALLOW_DIRTY": "1",
    }
    return log, env


def test_a_suite_cell_is_refused_from_uncommitted_code_unless_allowed(tmp_path):
    import shutil
    import sys

    # a checkout of its own holding the script and the real provenance check
    repo = tmp_path / "repo"
    (repo / "benchmarks" / "suite").mkdir(parents=True)
    (repo / "src" / "qantara").mkdir(parents=True)
    shutil.copy(SUITE / "suite_run.sh", repo / "benchmarks" / "suite")
    shutil.copy(ROOT / "src" / "qantara" / "provenance.py", repo / "src" / "qantara")
    (repo / "src" / "qantara" / "__init__.py").write_text("")
    git = ["git", "-C", str(repo), "-c", "user.name=t", "-c", "user.email=t@t"]
    subprocess.run([*git, "init", "-q"], check=True)
    subprocess.run([*git, "add", "."], check=True)
    subprocess.run([*git, "commit", "-qm", "x"], check=True)
    (repo / "src" / "qantara" / "__init__.py").write_text("x = 2\n")  # uncommitted code
    log, env = _fake_qantara(tmp_path)
    del env["ALLOW_DIRTY"]
    env["PYTHON"] = sys.executable
    env["PYTHONPATH"] = str(repo / "src")
    cell = ["bash", str(repo / "benchmarks" / "suite" / "suite_run.sh"), "tworoom", "11", "2"]
    run = subprocess.run(cell, env=env, capture_output=True, text=True)
    assert run.returncode == 2, run.stderr
    assert "src/qantara/__init__.py" in run.stderr and "ALLOW_DIRTY=1" in run.stderr
    assert not log.exists()  # nothing collected, trained or evaluated
    env["ALLOW_DIRTY"] = "1"
    ok = subprocess.run(cell, env=env, capture_output=True, text=True)
    assert ok.returncode == 0, ok.stderr
    assert any(c.startswith("train") for c in log.read_text().splitlines())


def test_provenance_names_uncommitted_source_files(monkeypatch):
    from qantara import provenance

    monkeypatch.setattr(provenance, "_git", lambda *a: "M src/qantara/x.py\n M Makefile")
    assert provenance.source_changes() == ["src/qantara/x.py", "Makefile"]
    monkeypatch.delenv("ALLOW_DIRTY", raising=False)
    assert provenance.require_clean_source() == 2
    monkeypatch.setenv("ALLOW_DIRTY", "1")
    assert provenance.require_clean_source() == 0
    monkeypatch.setattr(provenance, "_git", lambda *a: "")
    monkeypatch.delenv("ALLOW_DIRTY")
    assert provenance.require_clean_source() == 0


def test_a_validation_run_trains_its_recipe_and_scores_on_validation_starts(tmp_path):
    log, env = _fake_qantara(tmp_path)
    env |= {"MODEL": "lewm", "PREFIX": "lr-", "TRAIN_ARGS": "--train.lr 1e-4", "SEED": "22"}
    script = ROOT / "benchmarks" / "experiments" / "validation_run.sh"
    subprocess.run(["bash", str(script), "reacher", "lewm-lr1e-4"], env=env, check=True)
    calls = log.read_text().splitlines()
    collects = [c for c in calls if c.startswith("collect")]
    assert len(collects) == 2  # the suite's training set, then the validation starts
    assert "--seed 1 " in collects[0] + " " and "reacher-cpu.h5" in collects[0]
    assert "--policy" not in collects[0]  # Reacher trains on its default collector, the expert
    assert "--seed 778" in collects[1] and "--policy random" in collects[1]
    (train,) = [c for c in calls if c.startswith("train")]
    assert "--model lewm" in train and "--train.lr 1e-4" in train and "--seed 22" in train
    (score,) = [c for c in calls if c.startswith("eval")]
    assert "reacher-val778.h5" in score and "--paradigm all" in score
    validation = tmp_path / "results" / "experiments" / "validation"
    assert (validation / "lr-reacher-lewm-lr1e-4-cpu-s22-train.json").exists()
    # the score exists (the fake touched it): run again, nothing is trained or scored
    log.write_text("")
    subprocess.run(["bash", str(script), "reacher", "lewm-lr1e-4"], env=env, check=True)
    assert log.read_text() == ""


def test_sigreg_and_lr_sweeps_name_their_arms(tmp_path):
    log, env = _fake_qantara(tmp_path)
    exp = ROOT / "benchmarks" / "experiments"
    subprocess.run(["bash", str(exp / "sigreg_validation.sh"), "pusht"], env=env, check=True)
    subprocess.run(
        ["bash", str(exp / "lr_sweep.sh"), "gcbc", "pusht", "3e-4", "1e-3"], env=env, check=True
    )
    trains = [c for c in log.read_text().splitlines() if c.startswith("train")]
    assert len(trains) == 4
    assert all("--objective.w_state 3" in c for c in trains[:2])
    assert "--objective.w_sigreg 0.09" in trains[0] and "--objective.w_sigreg 0.18" in trains[1]
    assert "runs/experiments/pusht-sigreg0.18-cpu-s11 " in trains[1]
    assert all("--model gcbc" in c for c in trains[2:]) and "--train.lr 1e-3" in trains[3]
    exports = [c for c in log.read_text().splitlines() if c.startswith("export")]
    assert all("--float16 predictor decoder" in c for c in exports[:2])
    assert all(c.endswith("--float16 predictor") for c in exports[2:])  # GCBC has no decoder
    validation = tmp_path / "results" / "experiments" / "validation"
    assert (validation / "sigreg-pusht-sigreg0.18-cpu-s11-val778.json").exists()
    assert (validation / "lr-pusht-gcbc-lr1e-3-cpu-s11-val778.json").exists()


def test_loss_windows_average_a_term_and_skip_runs_without_it(tmp_path):
    csv = tmp_path / "m.csv"
    csv.write_text("step,loss_z,loss_a\n10,1.0,\n20,3.0,\n30,5.0,\n")
    assert tables.window_means(csv, "loss_z", [(10, 30), (0, 10)]) == {"10:30": 4.0, "0:10": 1.0}
    assert tables.window_means(csv, "loss_a", [(0, 30)]) == {"0:30": None}


def test_a_suite_cell_with_a_changed_recipe_is_named_by_its_variant(tmp_path):
    log, env = _fake_qantara(tmp_path)
    env["CHECKPOINTS"] = str(tmp_path / "checkpoints")
    script = ROOT / "benchmarks" / "suite" / "suite_run.sh"
    run = [
        {**env, "VARIANT": "wstate3", "TRAIN_ARGS": "--objective.w_state 3"},
        env,
        {**env, "TRAIN_ARGS": "--objective.w_state 3"},  # a change without a name: refused
    ]
    for e in run[:2]:
        subprocess.run(["bash", str(script), "reacher", "11", "50"], env=e, check=True)
    trains = [c for c in log.read_text().splitlines() if c.startswith("train")]
    assert "--objective.w_state 3" in trains[0] and "runs/reacher-wstate3-cpu-s11" in trains[0]
    assert "--objective" not in trains[1] and "runs/reacher-cpu-s11 " in trains[1]
    assert all("reacher-cpu.h5" in c for c in trains)  # the same training data
    # the shipped checkpoint's card is written after its evaluation, from the eval JSON
    calls = [c.split()[0] for c in log.read_text().splitlines()]
    assert calls.index("card") > calls.index("eval")
    assert "card " + str(tmp_path / "checkpoints" / "reacher-wstate3-cpu-s11") in log.read_text()
    results = tmp_path / "results" / "suite"
    assert (results / "reacher-wstate3-cpu-s11-train.json").exists()
    bad = subprocess.run(["bash", str(script), "reacher", "22"], env=run[2], capture_output=True)
    assert bad.returncode == 2 and b"VARIANT" in bad.stderr


def test_a_comparison_refuses_a_run_of_another_recipe(monkeypatch):
    from qantara import checkpoint
    from qantara.config import preset
    from qantara.errors import CheckpointError

    reacher = preset("cpu", env="reacher").to_json()["objective"]
    shared = preset("cpu").to_json()["objective"]
    doc = {"step": 5000, "config": {"train": {"steps": 5000}, "objective": shared}}
    monkeypatch.setattr(checkpoint, "read_doc", lambda run: doc)
    checkpoint.require_trained("runs/x", 5000, shared)  # trained as the others: accepted
    with pytest.raises(CheckpointError, match="objective.w_state 3.0, the comparison uses 1.0"):
        checkpoint.require_trained("runs/x", 5000, reacher)
    with pytest.raises(
        CheckpointError, match="trained 5000 of 5000 steps, the comparison uses 10000"
    ):
        checkpoint.require_trained("runs/x", 10000, shared)
    doc["step"] = 4000  # stopped early
    with pytest.raises(CheckpointError, match="trained 4000 of 5000 steps"):
        checkpoint.require_trained("runs/x", 5000, shared)

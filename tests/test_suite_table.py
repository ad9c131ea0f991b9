"""benchmarks/suite_table.py: cells over training seeds, baselines beside, wall times."""

import importlib.util
import json
import os
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[1]


def _table():
    path = ROOT / "benchmarks" / "suite_table.py"
    spec = importlib.util.spec_from_file_location("suite_table", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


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
    t = _table()
    suite = tmp_path / "suite"
    suite.mkdir()
    for seed, rate, wall in ((11, 40.0, 600.0), (22, 60.0, 660.0)):
        (suite / f"pusht-cpu-s{seed}.json").write_text(json.dumps(_cell(rate, wall)))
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
    assert "| pusht | qantara | 11, 22 | 30.2 / 30.4 | 10.0 / 11.0 |" in md
    assert "99.0" not in md and "| cube | not run | not run |" in md


def test_readme_copy_is_replaced_between_its_markers_only():
    t = _table()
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
        ["bash", str(ROOT / "benchmarks" / "suite_queue.sh"), *cells], env=env, check=True
    )
    assert log.read_text().splitlines() == [
        "tworoom 22 5000 qantara",
        "cube 11 5000 gcbc",
        "reacher 33 5000 qantara",
    ]

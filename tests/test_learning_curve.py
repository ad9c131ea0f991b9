"""benchmarks/experiments/learning_curve.py: SR at a run's kept checkpoints, with the start-kind
rates an env's targets are set on (Cube: unsolved starts; Push-T: goals that move the block)."""

import json
import subprocess
import sys
from pathlib import Path

from .conftest import load_script

ROOT = Path(__file__).parents[1]
SCRIPT = ROOT / "benchmarks" / "experiments" / "learning_curve.py"


def _module():
    return load_script("benchmarks/experiments/learning_curve.py")


def _cell(sr, unsolved, started, must_move=None):
    return {
        "success_rate": sr,
        "success_rate_unsolved_start": unsolved,
        "started_solved": started,
        "success_rate_block_must_move": must_move,
        **({"episodes_block_must_move": 30} if must_move is not None else {}),
    }


def test_rates_keep_unsolved_starts_only_where_some_start_solved(monkeypatch):
    curve = _module()
    cube = {"cem": _cell(38.0, 21.8, 31), "bc": _cell(36.0, 19.0, 31)}
    monkeypatch.setattr(curve, "evaluate", lambda *a, **k: {"paradigms": cube})
    point = curve.rates("ckpt", "data", 50, (0,), ["cem", "bc"])
    assert point["cem"] == 38.0 and point["cem_unsolved"] == 21.8 and point["bc_unsolved"] == 19.0
    assert point["started_solved"] == 31 and "cem_must_move" not in point
    pusht = {"cem": _cell(8.0, 8.0, 0, must_move=5.0)}
    monkeypatch.setattr(curve, "evaluate", lambda *a, **k: {"paradigms": pusht})
    point = curve.rates("ckpt", "data", 50, (0,), ["cem"])
    assert "cem_unsolved" not in point  # no start solved: the same rate as the headline
    assert point["cem_must_move"] == 5.0 and point["episodes_block_must_move"] == 30


def test_steps_curve_evaluates_each_kept_checkpoint(tworoom_file, tmp_path):
    from qantara.train.loop import train

    from .conftest import tiny_config

    cfg = tiny_config()
    cfg.train.steps, cfg.train.ckpt_every, cfg.train.keep_every = 4, 2, 2
    run = tmp_path / "run"
    train(tworoom_file, cfg, run, progress=False)
    out = tmp_path / "curve.json"
    cmd = [sys.executable, str(SCRIPT), "steps", "--run", str(run), "--data", str(tworoom_file)]
    cmd += ["--episodes", "1", "--paradigms", "cem", "bc", "--out", str(out)]
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    doc = json.loads(out.read_text())
    assert [p["training_steps"] for p in doc["points"]] == [2, 4]
    for p in doc["points"]:
        assert 0 <= p["cem"] <= 100 and 0 <= p["bc"] <= 100 and "started_solved" in p
    assert out.with_suffix(".png").stat().st_size > 0 and doc["provenance"]["cpu"]
    bad = subprocess.run(
        [*cmd[:-2], "--at", "3", "--out", str(out)], capture_output=True, text=True
    )
    assert bad.returncode != 0 and "kept steps are" in bad.stderr

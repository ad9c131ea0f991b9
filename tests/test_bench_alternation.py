"""The speed benchmarks alternate what they compare (this host drifts by tens of percent
within minutes): the package's timing helpers pick medians across rounds and alternate the
order."""

from qantara import timing


def test_median_rows_takes_each_rows_median_round():
    rounds = [
        {
            "package": "p",
            "cpu_preset_step": [{"precision": "fp32", "seconds_per_step": s}],
            "paper_predictor": [{"precision": "fp32", "fwd_bwd_ms": ms}],
            "cpu_preset_step_without_decoder": {"seconds_per_step": s / 2},
        }
        for s, ms in ((0.5, 900.0), (0.3, 1100.0), (0.4, 1000.0))
    ]
    keys = {"cpu_preset_step": "seconds_per_step", "paper_predictor": "fwd_bwd_ms"}
    keys["cpu_preset_step_without_decoder"] = "seconds_per_step"
    doc = timing.median_rows(rounds, keys)
    assert doc["cpu_preset_step"][0]["seconds_per_step"] == 0.4
    assert doc["paper_predictor"][0]["fwd_bwd_ms"] == 1000.0  # per row, not the same round
    assert doc["cpu_preset_step_without_decoder"]["seconds_per_step"] == 0.2
    assert doc["package"] == "p"


def test_interleaved_alternates_the_order_and_reports_medians():
    calls = []
    steps = {"a": lambda: calls.append("a"), "b": lambda: calls.append("b")}
    out = timing.interleaved(steps, repeats=3)
    assert calls == ["a", "b", "a", "b", "b", "a", "a", "b"]  # warm-up, then alternating
    assert set(out) == {"a", "b"} and all(len(out[k]["runs_s"]) == 3 for k in out)
    assert all(out[k]["median_s"] == sorted(out[k]["runs_s"])[1] for k in out)


def test_median_leaves_reports_every_timing_leaf_by_preset_as_the_median_of_rounds():
    rounds = [
        {"results": [{"preset": "cpu", "cem": {"full_ms": t, "gflop": 3.0}}], "wall_s": 2 * t}
        for t in (3.0, 1.0, 2.0)
    ]
    assert timing.median_leaves(rounds) == {"results.cpu.cem.full_ms": 2.0, "wall_s": 4.0}


def test_median_seconds_warms_up_then_times_each_repeat():
    calls = []
    assert timing.median_seconds(lambda: calls.append(1), repeats=3, warmup=2) >= 0
    assert len(calls) == 5


def _eval_chunk(seed: int, wall: float, solved: list[bool], rows=None) -> dict:
    """One eval seed's `qantara eval` document, as much of it as eval_wall.py reads."""
    rows = rows or list(range(len(solved)))
    eps = [
        {"seed": seed, "start_row": r, "first_success_step": 3 if ok else None}
        for r, ok in zip(rows, solved)
    ]
    para = {"per_episode": eps, "wall_seconds": wall / 2, "predictor_precision": "float32"}
    return {"wall_seconds_total": wall, "paradigms": {"cem": para, "bc": dict(para)}}


def test_eval_wall_sums_chunk_walls_and_pairs_outcomes_episode_by_episode():
    import pytest

    from .conftest import load_script

    mod = load_script("benchmarks/speed/eval_wall.py")
    before = [_eval_chunk(0, 10.0, [True, False]), _eval_chunk(1, 30.0, [False, False])]
    after = [_eval_chunk(0, 6.0, [True, True]), _eval_chunk(1, 14.0, [False, False])]
    out = mod.summarise({"before": before, "after": after})
    assert out["wall_seconds"] == {"before": 40.0, "after": 20.0}
    assert out["after_over_before"] == 0.5
    assert out["success_rate"]["cem_before"] == 25.0 and out["success_rate"]["cem_after"] == 50.0
    assert out["episodes_whose_outcome_differs"]["cem"] == 1 and out["episodes_per_paradigm"] == 4
    assert out["paradigm_wall_seconds"]["bc_after_s"] == 10.0
    other = [_eval_chunk(0, 6.0, [True, True], rows=[5, 6]), after[1]]
    with pytest.raises(RuntimeError, match="different episodes"):
        mod.summarise({"before": before, "after": other})


def test_train_wall_gives_after_args_to_the_chunk_command_and_qantara_train(tmp_path, monkeypatch):
    """--after-args reach the later version's `qantara train` through the chunk's own
    command line (a value that starts with "--", even a lone flag)."""
    import argparse
    import sys

    import qantara.cli
    import qantara.train.loop as loop

    from .conftest import load_script

    train_wall = load_script("benchmarks/speed/train_wall.py")
    cmds = []
    monkeypatch.setattr(train_wall.subprocess, "run", lambda cmd, **kw: cmds.append(cmd))
    (tmp_path / "chunk.json").write_text("{}")
    args = argparse.Namespace(data="d.h5", steps=10, chunk=5, seed=11)
    train_wall.run_chunk(
        tmp_path / "src", tmp_path / "run", args, tmp_path, "--train.precision bf16"
    )
    real_worker, seen = train_wall.worker, {}
    monkeypatch.setattr(train_wall, "worker", lambda a: seen.update(vars(a)))
    monkeypatch.setattr(sys, "argv", cmds[0][1:])
    train_wall.main()  # the chunk process's parser reads them back
    assert seen["train_args"] == "--train.precision bf16"
    argv = []
    monkeypatch.setattr(qantara.cli, "main", lambda a: argv.extend(a))
    monkeypatch.setattr(loop, "train", loop.train)  # the worker wraps it; restored after
    monkeypatch.setattr(sys, "stdout", sys.stdout)  # the worker silences stdout
    real_worker(argparse.Namespace(**seen))
    assert argv[:2] == ["train", "--data"] and "--resume" in argv
    assert argv[-2:] == ["--train.precision", "bf16"]
    cmds.clear()  # a lone flag, which argparse would take for an option without the "="
    train_wall.run_chunk(tmp_path / "src", tmp_path / "run", args, tmp_path, "--train.compile")
    monkeypatch.setattr(sys, "argv", cmds[0][1:])
    train_wall.main()
    assert seen["train_args"] == "--train.compile"

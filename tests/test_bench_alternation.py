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

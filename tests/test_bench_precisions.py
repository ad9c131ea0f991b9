"""Benchmarks time bf16 only where the CPU has bf16 units: one rule, shared by all of them.

Without the units (an AVX2-only host) bf16 is emulated two orders of magnitude slower than
fp32, so a benchmark that timed it anyway would run for hours and say only that.
"""

import pytest

from .conftest import load_benchmark


def test_bf16_is_timed_only_where_the_cpu_has_bf16_units():
    timing = load_benchmark("_timing")
    assert timing.precisions(["avx2", "fma"]) == ["fp32"]
    assert timing.precisions(["avx2", "amx_bf16"]) == ["fp32", "bf16"]
    assert timing.precisions(["avx512f", "avx512_bf16"]) == ["fp32", "bf16"]
    assert timing.precisions([], force_bf16=True) == ["fp32", "bf16"]
    assert set(timing.cpu_flags()) <= set(timing.CPU_FLAGS)


def test_planning_without_bf16_times_the_fp32_paths_only():
    planning = load_benchmark("planning")
    row = planning.bench_preset("cpu", repeats=1, episodes=1, labels=["fp32"])
    timed = {"full_fp32_ms", "cached_fp32_ms", "speedup_cache_fp32"}
    work = {f"{p}_{k}" for p in ("full", "cached") for k in ("gflop", "fp32_gflop_per_s")}
    for key in ("cem_iteration", "bc_call", "video_inverse_call"):
        assert set(row[key]) == (timed | work if key == "cem_iteration" else timed)
        assert all(v > 0 for v in row[key].values())
    cem = row["cem_iteration"]
    assert cem["cached_gflop"] < cem["full_gflop"]  # the cache skips the context's tokens
    lewm = row["lewm_cem_iteration"]
    assert set(lewm) == {"fp32_ms", "qantara_cached_fp32_over_lewm_fp32"}
    ratio = row["cem_iteration"]["cached_fp32_ms"] / lewm["fp32_ms"]
    assert lewm["qantara_cached_fp32_over_lewm_fp32"] == ratio


def test_bf16_training_refuses_to_start_without_bf16_units(monkeypatch, capsys, tmp_path):
    bench = load_benchmark("bf16_training")
    monkeypatch.setattr(bench, "cpu_flags", lambda: ["avx2", "fma"])
    monkeypatch.setattr(bench, "run", lambda *a: pytest.fail("started training"))
    out = tmp_path / "bf16.json"
    monkeypatch.setattr("sys.argv", ["bf16_training.py", "--data", "x.h5", "--out", str(out)])
    with pytest.raises(SystemExit):
        bench.main()
    assert "no bf16 matrix units (flags: avx2 fma)" in capsys.readouterr().err
    assert not out.exists()
